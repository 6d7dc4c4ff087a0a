"""Issue 11, defect 6: the smaller input defects, one test each.

- `se3_to_frame` with finite inputs near 1e308 returned `-inf`/`nan` silently;
- `ProblemSpace(lam=np.float32(150))` (and `np.int64`) was refused as "not finite";
- `RustPushTVec(1.5)` silently made 1 env, `RustPushTVec("3")` and `reset(seed=np.int64(3))`
  raised unrelated `TypeError`s;
- stepping a `RustPushTVec` before `reset` stepped from a hidden default state;
- a format-1 checkpoint dict with missing keys raised `KeyError`.
"""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
import torch
from pst import transforms
from pst.envs import PushTExpert, RustPushTEnv, RustPushTVec, sample_initial_poses
from pst.train.checkpoint import CheckpointError, load_checkpoint
from pst.transforms import ProblemSpace

IDENTITY = np.array([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])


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


@pytest.mark.parametrize(
    ("num_envs", "error"),
    [(1.5, TypeError), ("3", TypeError), (True, TypeError), (None, TypeError), (0, ValueError), (-2, ValueError)],
)
def test_rust_pusht_vec_refuses_a_count_that_is_not_a_positive_integer(num_envs, error):
    with pytest.raises(error, match="num_envs"):
        RustPushTVec(num_envs)


def test_numpy_integers_are_taken_as_counts_and_seeds():
    vec = RustPushTVec(np.int64(2), horizon=np.int32(5), num_threads=np.int64(1))
    assert vec.num_envs == 2 and type(vec.num_envs) is int
    a, _ = vec.reset(seed=np.int64(3))
    b, _ = RustPushTVec(2).reset(seed=3)
    np.testing.assert_array_equal(a, b)
    c, _ = vec.reset(seed=np.array([3, 4]))
    np.testing.assert_array_equal(c, b)
    single = gymnasium.make("pst/RustPushT-v0")
    np.testing.assert_array_equal(single.reset(seed=np.int64(3))[0], single.reset(seed=3)[0])
    np.testing.assert_array_equal(
        sample_initial_poses("id", np.int64(2), np.uint64(7)), sample_initial_poses("id", 2, 7)
    )
    assert PushTExpert(np.int64(2), np.int64(5)).act(b).shape == (2, 2)


@pytest.mark.parametrize("seed", [-1, 2**64, 1.5, "3"])
def test_seeds_outside_u64_are_refused_naming_the_seed(seed):
    with pytest.raises((ValueError, TypeError), match="seed"):
        sample_initial_poses("id", 2, seed)
    with pytest.raises((ValueError, TypeError), match="seed"):
        PushTExpert(2, seed)


def test_stepping_before_reset_is_refused():
    with pytest.raises(gymnasium.error.ResetNeeded):
        RustPushTVec(2).step(np.full((2, 2), 750.0))
    with pytest.raises(gymnasium.error.ResetNeeded):
        RustPushTEnv().step(np.array([750.0, 750.0]))
    vec = RustPushTVec(2)
    with pytest.raises(ValueError):
        vec.reset(options={"split": "bad"})
    with pytest.raises(gymnasium.error.ResetNeeded):
        vec.step(np.full((2, 2), 750.0))  # a refused reset is not a reset


@pytest.mark.parametrize(
    "state",
    [{"format": 1}, {"format": 1, "train_config": {}, "space": {}}, {"format": 2, "payload": {}}],
)
def test_a_checkpoint_dict_with_missing_keys_is_a_checkpoint_error(tmp_path, state):
    path = tmp_path / "partial.pt"
    torch.save(state, path)
    with pytest.raises(CheckpointError, match=f"{path}.*missing") as err:
        load_checkpoint(path)
    assert not isinstance(err.value, KeyError)


def test_pusht_bindings_refuse_a_fortran_ordered_array_instead_of_reading_it_transposed():
    # `as_slice` accepted a Fortran-ordered (2, 3) array and read its buffer as rows:
    # poses [[700, 760, 0.5], [800, 700, 0.1]] loaded as [700, 800, 760], ...
    from pst import _native

    batch = _native.PushTBatch(2, "absolute", 1)
    poses = np.asfortranarray([[700.0, 760.0, 0.5], [800.0, 700.0, 0.1]])
    with pytest.raises(ValueError, match="poses: expected a C-contiguous float64 array"):
        batch.reset(np.array([0, 1]), poses)
    with pytest.raises(ValueError, match="obs: expected a C-contiguous"):
        _native.PushTExpert(2, 0).act(np.asfortranarray(np.zeros((2, 5))))
