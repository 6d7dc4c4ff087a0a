"""pst.transforms.point_clouds: the sensor's clouds, P/T1/T2 on clouds (project and crop), the
cloud problem space, and their refusals of bad input."""

from __future__ import annotations

import numpy as np
import pytest
from pst import _native
from pst.tasks import get_task
from pst.transforms.observation import Observation
from pst.transforms.point_clouds import (
    CLASS_GOAL,
    CLASS_T,
    PointCloudSpace,
    PushTSensor,
    cloud_to_space,
    space_from_dict,
)
from pst.transforms.problem_space import ProblemSpace

from tests import reference_numpy as R

TARGET = np.array(_native.PUSHT_TARGET)
KEYPOINT = np.array(_native.PUSHT_KEYPOINT)
BOXES = _native.PUSHT_T_BOXES
GOAL_RADIUS = _native.PUSHT_GOAL_RADIUS


def in_t(points: np.ndarray, pose: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Whether world points `(M, 2)` lie on the top face of the T at keypoint pose `pose`,
    written from the geometry's constants (the body origin, then the two rectangles)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rel = points - pose[:2]
    body = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], axis=1) + KEYPOINT
    inside = np.zeros(len(points), dtype=bool)
    for (cx, cy), (hx, hy) in BOXES:
        inside |= (np.abs(body[:, 0] - cx) <= hx + tol) & (np.abs(body[:, 1] - cy) <= hy + tol)
    return inside


def one_cloud(sensor: PushTSensor, ee, block, target=TARGET) -> np.ndarray:
    return sensor.clouds(np.array([ee], float), np.array([block], float), np.array([target], float))[0]


# ---- the sensor ----------------------------------------------------------------------


@pytest.mark.parametrize("block", [(600.0, 900.0, 0.7), (300.0, 250.0, -2.9), (1200.0, 700.0, np.pi)])
def test_noiseless_points_lie_on_the_t_and_on_the_goal_outline(block):
    sensor = PushTSensor(n_points=200, noise=0.0, dropout=0.0)
    cloud = one_cloud(sensor, (100.0, 100.0, 0.0), block)
    t, goal = cloud[cloud[:, 2] == CLASS_T], cloud[(cloud[:, 2] == CLASS_GOAL) & (cloud[:, 3] == 1)]
    assert len(t) == 150 and (t[:, 3] == 1).all()  # 3/4 of the slots sample the T; nothing lost
    assert in_t(t[:, :2], np.array(block)).all()
    # The T's points spread over its whole face: both rectangles, and ~their area shares.
    pose = np.array(block)
    bar = in_t(t[:, :2], pose) & ~_in_stem(t[:, :2], pose)
    assert 0.4 < bar.mean() < 0.75  # the bar is 3600 of the 6300 px²
    np.testing.assert_allclose(np.linalg.norm(goal[:, :2] - TARGET, axis=1), GOAL_RADIUS, atol=1e-9)
    assert len(goal) == 50  # far from the target, the T covers none of the outline


def _in_stem(points, pose):
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rel = points - pose[:2]
    body = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], axis=1) + KEYPOINT
    (cx, cy), (hx, hy) = BOXES[1]
    return (np.abs(body[:, 0] - cx) < hx) & (np.abs(body[:, 1] - cy) < hy)


def test_the_t_hides_the_outline_under_it_and_lost_points_are_empty_slots():
    sensor = PushTSensor(n_points=400, noise=0.0, dropout=0.0)
    cloud = one_cloud(sensor, (100.0, 100.0, 0.0), (*TARGET, 0.0))
    goal = cloud[300:]
    hidden = goal[:, 3] == 0
    assert 0 < hidden.sum() < len(goal)
    assert (goal[hidden] == 0).all()
    lossy = one_cloud(PushTSensor(n_points=4000, noise=0.0, dropout=0.25), (100.0, 100.0, 0.0), (500.0, 500.0, 0.0))
    assert abs((lossy[:, 3] == 0).mean() - 0.25) < 0.03
    assert (lossy[lossy[:, 3] == 0] == 0).all()


def test_noise_moves_the_same_samples_by_its_std():
    clean = one_cloud(PushTSensor(n_points=2000, noise=0.0, dropout=0.0), (1.0, 2.0, 0.0), (500.0, 600.0, 1.0))
    noisy = one_cloud(PushTSensor(n_points=2000, noise=3.0, dropout=0.0), (1.0, 2.0, 0.0), (500.0, 600.0, 1.0))
    both = (clean[:, 3] == 1) & (noisy[:, 3] == 1)
    offsets = (noisy[both, :2] - clean[both, :2]).ravel()
    assert abs(offsets.std() - 3.0) < 0.15 and abs(offsets.mean()) < 0.2


def test_clouds_are_a_function_of_the_scene_and_the_seed():
    sensor = PushTSensor(n_points=32)
    a = one_cloud(sensor, (10.0, 20.0, 0.0), (500.0, 600.0, 1.0))
    np.testing.assert_array_equal(a, one_cloud(sensor, (10.0, 20.0, 0.0), (500.0, 600.0, 1.0)))
    # Another EE position (not seen, but part of the scene) or another seed: another draw.
    assert not np.array_equal(a, one_cloud(sensor, (11.0, 20.0, 0.0), (500.0, 600.0, 1.0)))
    assert not np.array_equal(a, one_cloud(PushTSensor(n_points=32, seed=1), (10.0, 20.0, 0.0), (500.0, 600.0, 1.0)))


def test_for_one_seed_the_sensor_moves_with_the_scene():
    seeds = np.array([7], dtype=np.uint64)
    block, target, shift = np.array([[500.0, 600.0, 0.4]]), np.array([[750.0, 750.0]]), np.array([31.0, -17.0])
    a = _native.pusht_sensor_clouds(block, target, seeds, 64, 0.25, 0.0, 0.0)[0]
    moved = block.copy()
    moved[0, :2] += shift
    b = _native.pusht_sensor_clouds(moved, target + shift, seeds, 64, 0.25, 0.0, 0.0)[0]
    np.testing.assert_allclose(b[:, :2], a[:, :2] + shift, atol=1e-9)


# ---- the transforms on a handmade scene ------------------------------------------------


def handmade() -> tuple[np.ndarray, np.ndarray]:
    """The EE at (100, 200); a T point 30 px to its right, a far T point, an empty slot and a
    goal point 400 px below (world y down)."""
    cloud = np.array(
        [
            [
                [130.0, 200.0, CLASS_T, 1.0],
                [100.0, -100.0, CLASS_T, 1.0],
                [0.0, 0.0, 0.0, 0.0],
                [100.0, 600.0, CLASS_GOAL, 1.0],
            ]
        ]
    )
    return cloud, np.array([[100.0, 200.0, 0.0]])


def test_the_three_spaces_of_a_handmade_scene_by_hand():
    cloud, ee = handmade()
    np.testing.assert_array_equal(cloud_to_space(cloud), cloud)  # P: the world frame
    t1 = np.array([[[30.0, 0.0, 1.0, 1.0], [0.0, -300.0, 1.0, 1.0], [0.0] * 4, [0.0, 400.0, 0.0, 1.0]]])
    np.testing.assert_allclose(cloud_to_space(cloud, ee), t1, atol=1e-12)
    # T2 at λ = 100: beyond it, onto the sphere (direction kept) ...
    project = np.array([[[30.0, 0.0, 1.0, 1.0], [0.0, -100.0, 1.0, 1.0], [0.0] * 4, [0.0, 100.0, 0.0, 1.0]]])
    np.testing.assert_allclose(cloud_to_space(cloud, ee, 100.0, "project"), project, atol=1e-12)
    # ... or dropped, the kept point first, the other slots empty.
    crop = np.zeros((1, 4, 4))
    crop[0, 0] = (30.0, 0.0, 1.0, 1.0)
    np.testing.assert_allclose(cloud_to_space(cloud, ee, 100.0, "crop"), crop, atol=1e-12)
    # A turned frame (the full SE(2) frame): the T point right of the EE is ahead of it.
    turned = cloud_to_space(cloud, np.array([[100.0, 200.0, np.pi / 2]]))
    np.testing.assert_allclose(turned[0, 0], (0.0, -30.0, 1.0, 1.0), atol=1e-12)


@pytest.mark.parametrize("mode", ["project", "crop"])
@pytest.mark.parametrize("lam", [None, 40.0])
def test_rust_agrees_with_the_numpy_reference(mode, lam):
    rng = np.random.default_rng(3)
    b, n = 50, 33
    cloud = np.concatenate(
        [rng.normal(0, 50, (b, n, 2)), rng.integers(0, 2, (b, n, 1)), rng.random((b, n, 1)) < 0.8], axis=2
    ).astype(float)
    cloud[cloud[..., 3] == 0] = 0.0
    frame = np.concatenate([rng.normal(0, 20, (b, 2)), rng.uniform(-np.pi, np.pi, (b, 1))], axis=1)
    np.testing.assert_allclose(
        cloud_to_space(cloud, frame, lam, mode), R.cloud_to_space(cloud, frame, lam, mode), atol=1e-9
    )


@pytest.mark.parametrize("mode", ["project", "crop"])
def test_project_and_crop_are_deterministic_and_move_with_ee_and_scene(mode):
    rng = np.random.default_rng(5)
    b, n = 20, 40
    cloud = np.concatenate([rng.normal(500, 150, (b, n, 2)), rng.integers(0, 2, (b, n, 1)), np.ones((b, n, 1))], axis=2)
    ee = np.concatenate([rng.normal(500, 100, (b, 2)), rng.uniform(-np.pi, np.pi, (b, 1))], axis=1)
    first = cloud_to_space(cloud, ee, 120.0, mode)
    np.testing.assert_array_equal(first, cloud_to_space(cloud, ee, 120.0, mode))
    # A rigid motion g of the world, applied to the EE and every point alike.
    angle, shift = 0.9, np.array([-250.0, 130.0])
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    moved = cloud.copy()
    moved[..., :2] = cloud[..., :2] @ rot.T + shift
    moved_ee = np.concatenate([ee[:, :2] @ rot.T + shift, ee[:, 2:] + angle], axis=1)
    np.testing.assert_allclose(cloud_to_space(moved, moved_ee, 120.0, mode), first, atol=1e-9)
    # T1 too (no ball).
    np.testing.assert_allclose(cloud_to_space(moved, moved_ee), cloud_to_space(cloud, ee), atol=1e-9)


def test_a_crop_that_keeps_nothing_is_an_empty_cloud_of_the_same_size():
    cloud, ee = handmade()
    out = cloud_to_space(cloud, ee, 1.0, "crop")
    assert out.shape == cloud.shape and (out == 0).all()


# ---- bad input -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"cloud": np.zeros((2, 0, 4))}, r"cloud: expected shape \(B, N >= 1"),
        ({"cloud": np.zeros((2, 4))}, r"cloud: expected shape \(B, N, C\), got \(2, 4\)"),
        ({"cloud": np.zeros((2, 4, 2))}, r"cloud: expected shape \(B, N >= 1, C >= 3\)"),
        ({"frame": np.zeros((3, 3))}, r"frame: expected shape \(B=2, 3\), got \(3, 3\)"),
        ({"frame": np.zeros((2, 2))}, r"frame: expected shape \(B=2, 3\)"),
        ({"lam": 0.0}, r"lam: expected a finite value > 0, got 0"),
        ({"lam": float("nan")}, r"lam: expected a finite value > 0"),
        ({"mode": "squash", "lam": 1.0}, r"mode: expected one of"),
    ],
)
def test_bad_shapes_and_parameters_name_the_argument(kwargs, message):
    args = {"cloud": np.zeros((2, 4, 4)), "frame": np.zeros((2, 3)), "lam": None, "mode": "project", **kwargs}
    with pytest.raises(ValueError, match=message):
        cloud_to_space(**args)


def test_bad_values_name_the_cloud_and_the_slot():
    cloud = np.zeros((2, 4, 4))
    cloud[1, 2] = (np.nan, 0.0, 1.0, 1.0)
    with pytest.raises(ValueError, match=r"cloud: non-finite value at cloud\[1, 2\]"):
        cloud_to_space(cloud)
    cloud = np.zeros((2, 4, 4))
    cloud[0, 3, 3] = 0.5
    with pytest.raises(ValueError, match=r"cloud: mask 0.5 is not 0 or 1 at cloud\[0, 3\]"):
        cloud_to_space(cloud)
    with pytest.raises(ValueError, match=r"frame: non-finite value at frame\[1\]"):
        cloud_to_space(np.zeros((2, 4, 4)), np.array([[0.0, 0.0, 0.0], [np.inf, 0.0, 0.0]]))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"n_points": 0}, "n_points"),
        ({"n_points": 2.5}, "n_points"),
        ({"noise": -1.0}, "noise"),
        ({"noise": float("nan")}, "noise"),
        ({"dropout": 1.0}, "dropout"),
        ({"goal_fraction": 1.5}, "goal_fraction"),
        ({"seed": -1}, "seed"),
    ],
)
def test_bad_sensor_parameters_are_named(kwargs, name):
    with pytest.raises(ValueError, match=f"^{name}:"):
        PushTSensor(**kwargs)


def test_the_sensor_refuses_bad_scenes():
    sensor = PushTSensor(n_points=8)
    with pytest.raises(ValueError, match=r"blocks: non-finite value at index \(0, 1\)"):
        sensor.clouds(np.zeros((1, 3)), np.array([[0.0, np.nan, 0.0]]), np.zeros((1, 2)))
    with pytest.raises(ValueError, match=r"targets: expected shape \(B=2, 2\)"):
        sensor.clouds(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((1, 2)))
    with pytest.raises(ValueError, match=r"n_points: expected >= 1 points per cloud"):
        _native.pusht_sensor_clouds(np.zeros((1, 3)), np.zeros((1, 2)), np.zeros(1, np.uint64), 0, 0.25, 0.0, 0.0)


# ---- the cloud problem space -------------------------------------------------------------


def space(kind: str, **kwargs) -> PointCloudSpace:
    task = get_task("rust-pusht")
    return PointCloudSpace.of(task.problem_space(kind, 100.0 if kind == "T2" else None, 1, 1), PushTSensor(**kwargs))


def obs_of(rows) -> Observation:
    return get_task("rust-pusht").observation(np.asarray(rows, dtype=float)[:, None])


def test_the_space_input_is_proprioception_then_the_cloud_in_the_space():
    o = obs_of([[100.0, 200.0, 600.0, 900.0, 0.5], [700.0, 700.0, 750.0, 760.0, -1.0]])
    p, t1, t2 = space("P", n_points=16), space("T1", n_points=16), space("T2", n_points=16)
    world = p.world_clouds(o)[:, 0]
    assert p.input_dim == 2 + 16 * 4 and t1.input_dim == 16 * 4  # T1/T2 drop the EE: it is the origin
    x = p.transform_obs(o)
    np.testing.assert_array_equal(x[:, :2], [[100.0, 200.0], [700.0, 700.0]])
    np.testing.assert_array_equal(x[:, 2:].reshape(2, 16, 4), world)
    ee = o.ee[:, 0]
    np.testing.assert_allclose(t1.transform_obs(o).reshape(2, 16, 4), R.cloud_to_space(world, ee, None, "project"))
    np.testing.assert_allclose(t2.transform_obs(o).reshape(2, 16, 4), R.cloud_to_space(world, ee, 100.0, "project"))
    assert p.feature_names[:4] == ("ee.x", "ee.y", "cloud[0].x", "cloud[0].y")
    assert len(t2.feature_names) == t2.input_dim


def test_the_space_round_trips_through_its_dict_and_keeps_the_base_actions():
    s = space("T2", n_points=8, noise=1.0, dropout=0.1)
    back = space_from_dict(s.to_dict())
    assert back == s and isinstance(back, PointCloudSpace)
    assert isinstance(
        space_from_dict(
            ProblemSpace.from_dict(get_task("rust-pusht").problem_space("P", None, 1, 1).to_dict()).to_dict()
        ),
        ProblemSpace,
    )
    o = obs_of([[100.0, 200.0, 600.0, 900.0, 0.5]])
    a = np.array([[[130.0, 180.0]]])
    base = get_task("rust-pusht").problem_space("T2", 100.0, 1, 1)
    np.testing.assert_array_equal(s.transform_actions(o, a), base.transform_actions(o, a))


def test_the_space_pools_coordinates_and_keeps_class_and_mask():
    s = space("P", n_points=3)
    x_cols, y_cols, cls_cols, mask_cols = s.input_pools()
    assert x_cols.columns == (2, 6, 10) and x_cols.weights == (5, 9, 13)
    assert cls_cols.identity and mask_cols.identity and mask_cols.columns == (5, 9, 13)


def test_the_space_refuses_bad_observations_and_a_bad_ball():
    s = space("T1", n_points=8)
    bad = obs_of([[100.0, 200.0, 600.0, np.nan, 0.5]])
    with pytest.raises(ValueError, match=r"obs.entities: non-finite value"):
        s.transform_obs(bad)
    with pytest.raises(ValueError, match="ball: expected one of"):
        PointCloudSpace.of(get_task("rust-pusht").problem_space("T1", None, 1, 1), PushTSensor(), "squash")  # type: ignore[arg-type]


def test_cloud_distances_are_each_class_reach_from_the_ee():
    from types import SimpleNamespace

    from pst.transforms.point_clouds import cloud_distances

    o = get_task("rust-pusht").observation(
        np.array([[100.0, 750.0, 400.0, 750.0, 0.0], [750.0, 300.0, 750.0, 1000.0, 0.0]])
    )
    dist = cloud_distances(space("T1", n_points=400, noise=0.0, dropout=0.0), [SimpleNamespace(obs=o)])
    assert dist.names == ("block points", "goal points")
    # The goal outline's farthest point: the target's distance plus the outline's radius.
    np.testing.assert_allclose(dist.distances[:, 1], [650.0 + GOAL_RADIUS, 450.0 + GOAL_RADIUS], atol=0.5)
    reach = _native.PUSHT_T_REACH
    assert (dist.distances[:, 0] <= np.array([300.0, 700.0]) + reach).all()
    assert (dist.distances[:, 0] >= np.array([300.0, 700.0]) + 0.5 * reach).all()
    with pytest.raises(ValueError, match="episodes: the dataset has no episodes"):
        cloud_distances(space("T1"), [])
