"""`pst/AlohaPushT-v0`: the gymnasium contract, refused and clamped actions, the tracker's noise
statistics, the differential-IK QP on the arm, the expert, and the top camera's table points
(the `aloha-pusht` task is tests/tasks/test_aloha_pusht.py)."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pst.envs import aloha_pusht as E
from pst.tasks import get_task
from pst.transforms.observation import Observation


@pytest.fixture(scope="module")
def env():
    e = E.AlohaPushTEnv()
    yield e
    e.close()


def _hold(env) -> np.ndarray:
    """The action that commands the EE's current pose, gripper closed."""
    return np.concatenate((env.ee_pose(), [0.0]))


# gymnasium recommends a symmetric, normalised action space; ours is the paper's EE pose in metres.
@pytest.mark.filterwarnings("ignore:.*recommend using a symmetric and normalized space:UserWarning")
def test_check_env_passes():
    env = gym.make("pst/AlohaPushT-v0").unwrapped
    check_env(env, skip_render_check=True)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda a: a[:7], r"expected shape \(8,\)"),
        (lambda a: np.concatenate((a, [0.0])), r"expected shape \(8,\)"),
        (lambda a: np.where(np.arange(8) == 2, np.nan, a), "non-finite value at index 2"),
        (lambda a: np.where(np.arange(8) == 3, 0.5 * a, a), "quaternion .* has norm"),
        (lambda a: np.where(np.arange(8) >= 3, 0.0, a), "quaternion .* has norm 0"),
    ],
)
def test_bad_actions_raise_naming_the_problem(env, change, message):
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(change(_hold(env)))


def test_out_of_workspace_commands_are_clamped(env):
    env.reset(options={"object_pose": (0.46, 0.2, 0.0), "noise_seed": 0})
    # A command below the table and far beyond reach: the EE stays above the floor of the box.
    action = _hold(env)
    action[:3] = (0.3, -0.1, -1.0)
    for _ in range(30):
        obs, *_ = env.step(action)
    assert obs["ee"][2] >= E.WORKSPACE_LOW[2] - 0.006
    assert abs(obs["ee"][0] - 0.3) < 0.01 and abs(obs["ee"][1] + 0.1) < 0.01


def test_reset_is_exact_and_ee_starts_at_home(env):
    obs, info = env.reset(options={"object_pose": (0.5, -0.1, 1.0), "noise_seed": 3})
    np.testing.assert_allclose(obs["ee"], E.EE_HOME, atol=2e-3)
    truth = env.data.qpos[env._t_qpos]
    np.testing.assert_allclose(truth[:2], (0.5, -0.1), atol=1e-12)
    assert info["initial_distance"] == pytest.approx(math.hypot(0.5 - E.TARGET[0], -0.1 - E.TARGET[1]))
    with pytest.raises(ValueError, match="outside x in"):
        env.reset(options={"object_pose": (0.9, 0.0, 0.0)})
    with pytest.raises(ValueError, match="unknown keys"):
        env.reset(options={"pose": (0.5, 0.0, 0.0)})


def test_tracker_noise_matches_its_configured_levels():
    realism = E.Realism(
        tracker_position_std=0.004,
        tracker_yaw_std=0.03,
        tracker_dropout=0.2,
        actuation_position_std=0.0,
        actuation_angle_std=0.0,
    )
    env = E.AlohaPushTEnv(realism=realism)
    env.reset(options={"object_pose": (0.55, 0.12, 0.4), "noise_seed": 1})
    # The T rests far from the EE, which holds still: every report is the same pose plus noise.
    truth = env._t_truth()
    hold = _hold(env)
    reports = []
    for _ in range(600):
        obs, *_ = env.step(hold)
        t = obs["entities"][0]
        reports.append((t[0], t[1], float(np.arctan2(2 * t[3] * t[6], 1 - 2 * t[6] ** 2))))
    reports = np.array(reports)
    repeated = np.all(reports[1:] == reports[:-1], axis=1)
    assert repeated.mean() == pytest.approx(0.2, abs=0.05)
    fresh = reports[1:][~repeated]
    err = fresh - truth
    err[:, 2] = np.remainder(err[:, 2] + np.pi, 2 * np.pi) - np.pi
    np.testing.assert_allclose(err.mean(axis=0), 0.0, atol=0.0015)
    np.testing.assert_allclose(err[:, :2].std(axis=0), 0.004, rtol=0.15)
    assert err[:, 2].std() == pytest.approx(0.03, rel=0.15)
    env.close()


def test_tracker_reports_one_step_late():
    env = E.AlohaPushTEnv(realism=dataclasses.replace(E.Realism.ideal(), tracker_latency=1))
    env.reset(options={"object_pose": (0.31, -0.05, 0.0), "noise_seed": 0})
    action = _hold(env)
    action[:3] = (0.2, -0.05, E.Z_PUSH)
    truths, reports = [], []
    for _ in range(60):
        truths.append(env._t_truth())
        obs, *_ = env.step(action)
        reports.append(obs["entities"][0, :2].copy())
    truths = np.array(truths)
    reports = np.array(reports)
    # The report after step k is the true pose before step k.
    np.testing.assert_allclose(reports, truths[:, :2], atol=1e-12)


def test_qp_respects_joint_limits_and_tracks_a_reachable_pose(env):
    env.reset(options={"object_pose": (0.6, 0.2, 0.0), "noise_seed": 0})
    ik = env.ik
    lo, hi = env.model.jnt_range[:6, 0], env.model.jnt_range[:6, 1]
    target = np.concatenate(([0.4, -0.15, 0.05], E.expert_orientation(np.array([[0.4, -0.15]]))[0]))
    largest = 0.0
    for _ in range(40):
        q = env.arm_q()
        dq = env.ik_step(target)
        largest = max(largest, float(np.abs(dq).max()))
        assert np.all(q + dq >= lo - 1e-9) and np.all(q + dq <= hi + 1e-9)
        env._set_arm(q + dq, 0.0)
        mujoco.mj_forward(env.model, env.data)
    assert largest <= E.JOINT_SPEED * E.CONTROL_DT + 1e-9
    pose = env.ee_pose()
    assert np.linalg.norm(pose[:3] - target[:3]) < 1e-3
    assert abs(abs(float(pose[3:] @ target[3:])) - 1.0) < 1e-5
    assert ik.dof == 6


def test_qp_stops_on_a_joint_limit(env):
    env.reset(options={"object_pose": (0.6, 0.2, 0.0), "noise_seed": 0})
    # The waist's range is ±π: a pose behind the base is out of reach without crossing it.
    q = env.arm_q()
    q[0] = env.model.jnt_range[0, 1] - 0.01
    env._set_arm(q, 0.0)
    mujoco.mj_forward(env.model, env.data)
    target = env.ee_pose()
    target[:3] += (0.0, -0.3, 0.0)
    for _ in range(10):
        q = env.arm_q() + env.ik_step(target)
        assert q[0] <= env.model.jnt_range[0, 1] + 1e-9
        env._set_arm(q, 0.0)
        mujoco.mj_forward(env.model, env.data)


def test_expert_succeeds_on_id_starts():
    task = get_task("aloha-pusht")
    inits = task.sample_initial_states("id", 4, seed=0)
    episodes = task.expert_episodes(inits, seed=0)
    assert sum(e.success for e in episodes) >= 3


def test_expert_refuses_a_malformed_observation():
    obs = Observation(
        ee=np.zeros((2, 3)), entities=np.zeros((2, 1, 7)), targets=np.zeros((2, 1, 3)), extras=np.zeros((2, 1))
    )
    with pytest.raises(ValueError, match=r"expected ee \(N, 7\)"):
        E.expert(obs)


def test_table_point_inverts_the_top_camera():
    env = E.AlohaPushTEnv(render_mode="rgb_array")
    m, d = env.model, env.data
    env.reset(options={"object_pose": (0.5, 0.1, 0.0), "noise_seed": 0})
    cam = m.camera("top").id
    # Project a table point through the camera and read it back from its pixel fractions.
    point = np.array([0.55, -0.12, 0.0])
    rel = d.cam_xmat[cam].reshape(3, 3).T @ (point - d.cam_xpos[cam])
    f = 0.5 * E.RENDER_SIZE[0] / math.tan(math.radians(E.TOP_FOVY) / 2)
    u = (E.RENDER_SIZE[1] / 2 + f * rel[0] / -rel[2]) / E.RENDER_SIZE[1]
    v = (E.RENDER_SIZE[0] / 2 - f * rel[1] / -rel[2]) / E.RENDER_SIZE[0]
    np.testing.assert_allclose(E.table_point(u, v), point[:2], atol=1e-9)
    env.close()
