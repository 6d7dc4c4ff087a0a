"""pst.transforms (the Rust bindings) against the independent numpy implementation in
reference_numpy.py: every function, several leading batch shapes, strided and converted
input, round trips, and each kind of bad input with the message it must give."""

from __future__ import annotations

import ast
import inspect
import subprocess
import sys
import textwrap
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pst._native as native
import pst.transforms as T
import pytest
from scipy.spatial.transform import Rotation

from tests import reference_numpy as R

LEADING = [(), (5,), (2, 3), (2, 1, 4)]
KS = [0, 1, 3]

# name: (frame kind, entity kind, entity dim)
FUNCTIONS = {
    "se2_to_frame": ("se2", "pose", 3),
    "se2_from_frame": ("se2", "pose", 3),
    "se2_points_to_frame": ("se2", "point", 2),
    "se2_points_from_frame": ("se2", "point", 2),
    "se2_vectors_to_frame": ("se2", "point", 2),
    "se2_vectors_from_frame": ("se2", "point", 2),
    "se3_to_frame": ("se3", "pose", 7),
    "se3_from_frame": ("se3", "pose", 7),
    "se3_points_to_frame": ("se3", "point", 3),
    "se3_points_from_frame": ("se3", "point", 3),
    "se3_vectors_to_frame": ("se3", "point", 3),
    "se3_vectors_from_frame": ("se3", "point", 3),
}
INVERSES = [
    ("se2_to_frame", "se2_from_frame"),
    ("se2_points_to_frame", "se2_points_from_frame"),
    ("se2_vectors_to_frame", "se2_vectors_from_frame"),
    ("se3_to_frame", "se3_from_frame"),
    ("se3_points_to_frame", "se3_points_from_frame"),
    ("se3_vectors_to_frame", "se3_vectors_from_frame"),
]


def se2_poses(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """SE(2) poses with angles well outside (-π, π], so that wrapping is exercised."""
    return np.concatenate([rng.normal(scale=3.0, size=shape + (2,)), rng.uniform(-10, 10, shape + (1,))], axis=-1)


def se3_poses(rng: np.random.Generator, shape: tuple[int, ...], slack: float = 0.0) -> np.ndarray:
    """SE(3) poses with random-sign unit quaternions, their norms moved off 1 by up to `slack`."""
    q = rng.normal(size=shape + (4,))
    q *= rng.uniform(1 - slack, 1 + slack, shape + (1,)) / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.concatenate([rng.normal(scale=3.0, size=shape + (3,)), q], axis=-1)


def inputs(name: str, rng: np.random.Generator, leading: tuple[int, ...], k: int) -> tuple[np.ndarray, np.ndarray]:
    frame_kind, entity_kind, dim = FUNCTIONS[name]
    frame = se2_poses(rng, leading) if frame_kind == "se2" else se3_poses(rng, leading, slack=5e-4)
    shape = leading + (k,)
    if entity_kind == "point":
        entities = rng.normal(scale=3.0, size=shape + (dim,))
    elif frame_kind == "se2":
        entities = se2_poses(rng, shape)
    else:
        entities = se3_poses(rng, shape, slack=5e-4)
    return frame, entities


def assert_same(name: str, got: np.ndarray, want: np.ndarray, atol: float = 1e-11) -> None:
    """Equal entities; SE(2) angles compared modulo 2π, SE(3) quaternions up to sign."""
    assert got.shape == want.shape and got.dtype == np.float64
    frame_kind, entity_kind, _ = FUNCTIONS[name]
    if entity_kind == "point":
        np.testing.assert_allclose(got, want, rtol=0, atol=atol)
    elif frame_kind == "se2":
        np.testing.assert_allclose(got[..., :2], want[..., :2], rtol=0, atol=atol)
        np.testing.assert_allclose(R.wrap(got[..., 2] - want[..., 2]), 0.0, rtol=0, atol=atol)
    else:
        np.testing.assert_allclose(got[..., :3], want[..., :3], rtol=0, atol=atol)
        dot = np.sum(got[..., 3:] * want[..., 3:], axis=-1) / np.linalg.norm(want[..., 3:], axis=-1)
        np.testing.assert_allclose(np.abs(dot), 1.0, rtol=0, atol=atol)


def assert_canonical(name: str, out: np.ndarray) -> None:
    frame_kind, entity_kind, _ = FUNCTIONS[name]
    if entity_kind != "pose":
        return
    if frame_kind == "se2":
        assert np.all((out[..., 2] > -np.pi) & (out[..., 2] <= np.pi))
    else:
        assert np.all(out[..., 3] >= 0.0)
        np.testing.assert_allclose(np.linalg.norm(out[..., 3:], axis=-1), 1.0, rtol=0, atol=1e-14)


def test_the_reference_rotation_matrices_agree_with_scipy():
    q = se3_poses(np.random.default_rng(0), (50,))[:, 3:]
    scipy_matrix = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    np.testing.assert_allclose(R.quat_to_matrix(q), scipy_matrix, rtol=0, atol=1e-14)


@pytest.mark.parametrize("name", FUNCTIONS)
@pytest.mark.parametrize("leading", LEADING, ids=str)
@pytest.mark.parametrize("k", KS)
def test_bindings_agree_with_the_numpy_reference(name, leading, k):
    rng = np.random.default_rng(zlib.crc32(repr((name, leading, k)).encode()))
    frame, entities = inputs(name, rng, leading, k)
    out = getattr(T, name)(frame, entities)
    assert_same(name, out, getattr(R, name)(frame, entities))
    assert_canonical(name, out)


@pytest.mark.parametrize("to, back", INVERSES)
def test_from_frame_inverts_to_frame(to, back):
    rng = np.random.default_rng(1)
    frame, entities = inputs(to, rng, (4, 6), 3)
    there = getattr(T, to)(frame, entities)
    assert_same(to, getattr(T, back)(frame, there), entities, atol=1e-12)
    assert_same(to, getattr(T, to)(frame, getattr(T, back)(frame, entities)), entities, atol=1e-12)


@pytest.mark.parametrize("name", ["se2_to_frame", "se3_to_frame", "se3_points_to_frame"])
def test_to_frame_is_invariant_to_a_global_change_of_frame(name):
    rng = np.random.default_rng(2)
    frame, entities = inputs(name, rng, (20,), 3)
    kind = FUNCTIONS[name][0]
    g = se2_poses(rng, (20,)) if kind == "se2" else se3_poses(rng, (20,))
    compose = getattr(T, f"{kind}_from_frame")
    moved_frame = compose(g, frame[:, None])[:, 0]
    moved = (getattr(T, f"{kind}_points_from_frame") if "points" in name else compose)(g, entities)
    assert_same(name, getattr(T, name)(moved_frame, moved), getattr(T, name)(frame, entities))


def test_large_batches_take_the_parallel_path_and_still_agree():
    rng = np.random.default_rng(3)
    frame, poses = se3_poses(rng, (9000,)), se3_poses(rng, (9000, 2))
    assert_same("se3_to_frame", T.se3_to_frame(frame, poses), R.se3_to_frame(frame, poses))
    points = rng.normal(size=(30000, 3))
    np.testing.assert_allclose(T.project_to_ball(points, 1.2), R.project_to_ball(points, 1.2), rtol=0, atol=1e-15)


@pytest.mark.parametrize("leading", LEADING, ids=str)
@pytest.mark.parametrize("d", [1, 2, 3, 5])
def test_project_to_ball_agrees_with_the_numpy_reference(leading, d):
    rng = np.random.default_rng(d)
    points = rng.normal(scale=2.0, size=leading + (d,))
    out = T.project_to_ball(points, 1.5)
    np.testing.assert_allclose(out, R.project_to_ball(points, 1.5), rtol=0, atol=1e-15)
    assert np.all(np.linalg.norm(out, axis=-1) <= 1.5 * (1 + 1e-15))
    inside = np.linalg.norm(points, axis=-1) < 1.5
    np.testing.assert_array_equal(out[inside], points[inside])
    np.testing.assert_allclose(T.project_to_ball(out, 1.5), out, rtol=0, atol=1e-15)


def test_angles_and_quaternions_at_their_edges():
    out = T.se2_to_frame(np.array([0.0, 0.0, np.pi / 2]), np.array([[0.0, 0.0, -np.pi / 2], [0.0, 0.0, np.pi / 2]]))
    assert out[0, 2] == np.pi and out[1, 2] == 0.0
    identity = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    flipped = T.se3_to_frame(identity, np.array([[1.0, 2.0, 3.0, -1.0, 0.0, 0.0, 0.0], [0, 0, 0, -1e-9, 0, 0, 1.0]]))
    np.testing.assert_array_equal(flipped[0], [1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0])
    assert flipped[1, 3] > 0 and flipped[1, 6] < 0
    half_turn_z = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(
        T.se3_points_to_frame(half_turn_z, np.array([[1.0, 2.0, 3.0]])), [[-1.0, -2.0, 3.0]], atol=1e-15
    )


def test_strided_and_reordered_input_gives_the_contiguous_result():
    rng = np.random.default_rng(4)
    frame, poses = se3_poses(rng, (6,)), se3_poses(rng, (6, 3))
    expected = T.se3_to_frame(frame, poses)
    big = np.zeros((12, 3, 14))
    big[::2, :, ::2] = poses
    assert not big[::2, :, ::2].flags.c_contiguous
    np.testing.assert_array_equal(T.se3_to_frame(frame, big[::2, :, ::2]), expected)
    np.testing.assert_array_equal(T.se3_to_frame(np.asfortranarray(frame), np.asfortranarray(poses)), expected)
    np.testing.assert_array_equal(T.se3_to_frame(frame[::-1], poses[::-1]), expected[::-1])


def test_lists_ints_and_float32_are_converted_and_inputs_left_alone():
    np.testing.assert_array_equal(T.se2_points_to_frame([1, 2, 0], [[2, 2]]), [[1.0, 0.0]])
    frame32 = np.array([0.0, 0.0, 0.5], dtype=np.float32)
    points = np.array([[1.0, 0.0]])
    np.testing.assert_allclose(
        T.se2_points_to_frame(frame32, points), T.se2_points_to_frame(frame32.astype(float), points)
    )
    before = points.copy()
    out = T.se2_points_to_frame(np.zeros(3), points)
    np.testing.assert_array_equal(points, before)
    assert not np.shares_memory(out, points) and out.flags.c_contiguous and out.flags.writeable
    big_endian = np.array([[3.0, 4.0]], dtype=">f8")
    np.testing.assert_allclose(T.project_to_ball(big_endian, 1.0), [[0.6, 0.8]], rtol=0, atol=1e-15)
    readonly = points.copy()
    readonly.flags.writeable = False
    np.testing.assert_array_equal(T.project_to_ball(readonly, 10.0), points)


def test_concurrent_calls_from_threads_agree():
    rng = np.random.default_rng(5)
    frame, poses = se3_poses(rng, (5000,)), se3_poses(rng, (5000, 4))
    expected = T.se3_to_frame(frame, poses)
    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(lambda _: T.se3_to_frame(frame, poses), range(8)))
    for result in results:
        np.testing.assert_array_equal(result, expected)


SE3_IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])


def _with(array: np.ndarray, index: tuple, value: float) -> np.ndarray:
    out = array.copy()
    out[index] = value
    return out


SHAPE_ERRORS = [
    (
        "se3_to_frame",
        np.tile(SE3_IDENTITY, (1000, 1)),
        np.zeros((1000, 4, 6)),
        "poses: expected shape (..., K, 7) with the leading dims of frame (1000,), got (1000, 4, 6)",
    ),
    ("se3_to_frame", np.zeros((10, 6)), np.zeros((10, 4, 7)), "frame: expected shape (..., 7), got (10, 6)"),
    ("se2_to_frame", np.float64(1.0), np.zeros((4, 3)), "frame: expected shape (..., 3), got ()"),
    (
        "se2_points_to_frame",
        np.zeros((2, 3)),
        np.zeros((3, 4, 2)),
        "points: expected shape (..., K, 2) with the leading dims of frame (2,), got (3, 4, 2)",
    ),
    (
        "se3_vectors_to_frame",
        np.tile(SE3_IDENTITY, (2, 1)),
        np.zeros((2, 3)),
        "vectors: expected shape (..., K, 3) with the leading dims of frame (2,), got (2, 3)",
    ),
    (
        "se3_points_from_frame",
        SE3_IDENTITY,
        np.zeros((1, 1, 3)),
        "points: expected shape (..., K, 3) with the leading dims of frame (), got (1, 1, 3)",
    ),
]


@pytest.mark.parametrize("name, frame, entities, message", SHAPE_ERRORS)
def test_shape_mismatches_name_the_argument_and_the_expected_shape(name, frame, entities, message):
    with pytest.raises(ValueError) as error:
        getattr(T, name)(frame, entities)
    assert str(error.value) == message


FRAMES_2X3 = np.tile(SE3_IDENTITY, (2, 3, 1))
POSES_2X3X4 = np.tile(SE3_IDENTITY, (2, 3, 4, 1))
VALUE_ERRORS = [
    ("frame", _with(FRAMES_2X3, (1, 2, 0), np.nan), POSES_2X3X4, "frame: non-finite value at frame[1, 2]"),
    ("inf poses", FRAMES_2X3, _with(POSES_2X3X4, (0, 1, 3, 2), -np.inf), "poses: non-finite value at poses[0, 1, 3]"),
    ("frame norm", _with(FRAMES_2X3, (0, 1, 3), 1.0011), POSES_2X3X4, "frame: quaternion norm 1.0011"),
    ("poses norm", FRAMES_2X3, _with(POSES_2X3X4, (1, 0, 2, 3), 0.998), "poses: quaternion norm 0.998"),
]


@pytest.mark.parametrize("case, frame, poses, message", VALUE_ERRORS, ids=[c[0] for c in VALUE_ERRORS])
def test_bad_values_name_the_argument_and_the_first_bad_index(case, frame, poses, message):
    with pytest.raises(ValueError, match=r"^" + message.replace("[", r"\[").replace("]", r"\]")):
        T.se3_to_frame(frame, poses)


def test_the_first_bad_row_is_named_when_several_are_bad():
    poses = _with(_with(POSES_2X3X4, (1, 2, 0, 0), np.nan), (0, 2, 1, 4), np.nan)
    with pytest.raises(ValueError, match=r"at poses\[0, 2, 1\]$"):
        T.se3_to_frame(FRAMES_2X3, poses)
    points = np.zeros((20000, 3))
    points[15000, 1] = np.inf
    points[9000, 0] = np.nan
    with pytest.raises(ValueError, match=r"^points: non-finite value at points\[9000\]$"):
        T.project_to_ball(points, 1.0)


def test_quaternion_norms_within_one_thousandth_are_accepted_and_normalised():
    ok = T.se3_to_frame(_with(SE3_IDENTITY, (3,), 1.0009), np.array([[0, 0, 0, 0, 0.9991, 0, 0]]))
    np.testing.assert_allclose(ok[0, 3:], [0.0, 1.0, 0.0, 0.0], atol=1e-15)
    with pytest.raises(ValueError, match=r"^frame: quaternion norm 0 is off 1 by more than 1e-3 at frame$"):
        T.se3_points_to_frame(np.zeros(7), np.zeros((1, 3)))


@pytest.mark.parametrize("lam", [0.0, -1.0, np.nan, np.inf])
def test_bad_radius_is_refused(lam):
    with pytest.raises(ValueError, match=r"^lam: expected a finite value > 0"):
        T.project_to_ball(np.zeros((2, 3)), lam)


def test_project_to_ball_refuses_scalars_and_non_finite_points():
    with pytest.raises(ValueError, match=r"^points: expected shape \(\.\.\., D\), got \(\)$"):
        T.project_to_ball(np.float64(2.0), 1.0)
    with pytest.raises(ValueError, match=r"^points: non-finite value at points\[1, 0\]$"):
        T.project_to_ball(_with(np.zeros((2, 2, 3)), (1, 0, 2), np.nan), 1.0)


@pytest.mark.parametrize(
    "value, fragment",
    [
        (np.zeros((2, 3), dtype=complex), "dtype complex128"),
        (np.array([["a", "b", "c"]]), "dtype <U1"),
        ("xyz", "dtype <U3"),
    ],
)
def test_arrays_numpy_cannot_read_as_real_numbers_are_refused_by_name(value, fragment):
    with pytest.raises(TypeError, match=r"^frame: expected a float64 array, got " + fragment):
        T.se2_points_to_frame(value, np.zeros((2, 1, 2)))


def test_weird_input_never_aborts_the_process():
    """Run in a child process, so that an abort (a panic across FFI) fails this test instead of
    killing the test session; every call must either return or raise ValueError/TypeError."""
    script = textwrap.dedent(
        """
        import numpy as np
        import pst.transforms as T
        identity = np.array([0, 0, 0, 1, 0, 0, 0.0])
        calls = [
            lambda: T.se3_to_frame(np.zeros((0, 7)), np.zeros((0, 5, 7))),
            lambda: T.se3_to_frame(np.tile(identity, (5000, 1)), np.zeros((5000, 0, 7))),
            lambda: T.se2_to_frame(np.zeros((0, 0, 3)), np.zeros((0, 0, 0, 3))),
            lambda: T.se2_to_frame(np.zeros((1,) * 30 + (3,)), np.zeros((1,) * 31 + (3,))),
            lambda: T.se2_to_frame(np.full(3, 1e308), np.full((2, 3), -1e308)),
            lambda: T.se3_points_to_frame(np.array([1e308, 0, 0, 0.5, 0.5, 0.5, 0.5]), np.full((1, 3), -1e308)),
            lambda: T.project_to_ball(np.zeros((4, 0)), 1.0),
            lambda: T.project_to_ball(np.full((3, 2), 5e-324), 1e-320),
            lambda: T.project_to_ball(np.zeros((3, 2)), 1e308),
            lambda: T.project_to_ball([], 1.0),
            lambda: T.project_to_ball(np.zeros((2, 2)), -0.0),
            lambda: T.se3_to_frame(np.full((3, 7), np.nan), np.full((3, 2, 7), np.nan)),
            lambda: T.se3_to_frame(None, None),
            lambda: T.se3_to_frame(np.zeros((2, 7), dtype=object), np.zeros((2, 1, 7))),
            lambda: T.se3_to_frame([[1, 2], [3]], np.zeros((2, 1, 7))),
            lambda: T.se2_vectors_to_frame(np.zeros(3), np.broadcast_to(np.ones(2), (10, 2))),
        ]
        for call in calls:
            try:
                call()
            except (ValueError, TypeError):
                pass
        print("survived", len(calls))
        """
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "survived 16"


def test_the_stubs_match_the_native_signatures():
    """python/pst/_native.pyi declares each transform with the parameter names the extension has."""
    stub = ast.parse((Path(native.__file__).parent / "_native.pyi").read_text())
    declared = {node.name: [a.arg for a in node.args.args] for node in stub.body if isinstance(node, ast.FunctionDef)}
    for name in [*FUNCTIONS, "project_to_ball"]:
        assert name in T.__all__
        assert declared[name] == list(inspect.signature(getattr(native, name)).parameters), name
