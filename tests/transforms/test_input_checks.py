"""Numbers the transforms must refuse or take: a frame change of finite coordinates near
1e308 that overflows float64 is a `ValueError` at the entity (it returned `-inf`/`nan` silently),
large results that do not overflow still pass, and `ProblemSpace(lam=...)` takes numpy scalars
(`np.float32(150)` was refused as "not finite") but still refuses a string, a bool, NaN or a
negative λ."""

from __future__ import annotations

import numpy as np
import pytest
from pst import transforms
from pst.transforms import ProblemSpace


@pytest.mark.parametrize(
    ("name", "frame", "entities"),
    [
        ("se3_to_frame", [[1e308, 0, 0, 1, 0, 0, 0]], [[[-1e308, 0, 0, 1, 0, 0, 0]]]),
        ("se3_from_frame", [[1e308, 0, 0, 1, 0, 0, 0]], [[[1e308, 0, 0, 1, 0, 0, 0]]]),
        ("se3_points_to_frame", [[1e308, 0, 0, 1, 0, 0, 0]], [[[-1e308, 0, 0]]]),
        ("se3_points_from_frame", [[-1e308, 0, 0, 1, 0, 0, 0]], [[[-1e308, 0, 0]]]),
        ("se2_to_frame", [[0, 1e308, 0]], [[[0, -1e308, 0]]]),
        ("se2_points_from_frame", [[0, 1e308, 0]], [[[0, 1e308]]]),
        # 45° turns of (1.5e308, 1.5e308): no translation, the rotation alone overflows.
        ("se2_vectors_to_frame", [[0, 0, np.pi / 4]], [[[1.5e308, 1.5e308]]]),
        ("se3_vectors_from_frame", [[0, 0, 0, np.cos(np.pi / 8), 0, 0, np.sin(np.pi / 8)]], [[[1.5e308, 1.5e308, 0]]]),
    ],
)
def test_a_frame_change_that_overflows_is_refused_not_returned_as_inf(name, frame, entities):
    with pytest.raises(ValueError, match=r"overflows float64 .* at \w+\[0, 0\]"):
        getattr(transforms, name)(np.asarray(frame, dtype=np.float64), np.asarray(entities, dtype=np.float64))


def test_large_coordinates_that_do_not_overflow_still_pass():
    out = transforms.se3_to_frame(np.array([[1e307, 0, 0, 1, 0, 0, 0]]), np.array([[[-1e307, 0, 0, 1, 0, 0, 0]]]))
    np.testing.assert_array_equal(out, [[[-2e307, 0, 0, 1, 0, 0, 0]]])


@pytest.mark.parametrize("lam", [np.float32(150), np.float64(150), np.int64(150), np.int32(150), 150, 150.0])
def test_problem_space_takes_numpy_scalars_for_lam(lam):
    space = ProblemSpace("T2", 2, "full", "absolute", ("block",), lam=lam)
    assert space.to_dict()["lam"] == 150.0 and type(space.to_dict()["lam"]) is float
    projected = space.transform_obs(
        transforms.Observation(
            np.zeros((1, 1, 3)), np.array([[[[300.0, 0.0, 0.0]]]]), np.zeros((1, 1, 0, 2)), np.zeros((1, 1, 0))
        )
    )
    assert np.isclose(projected[0, 0], 150.0)


@pytest.mark.parametrize(
    ("lam", "message"), [("150", "real number"), (True, "real number"), (np.float32("nan"), "finite"), (-1, "> 0")]
)
def test_problem_space_still_refuses_a_bad_lam(lam, message):
    with pytest.raises(ValueError, match=message):
        ProblemSpace("T2", 2, "full", "absolute", ("block",), lam=lam)
