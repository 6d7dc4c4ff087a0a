"""pst/RustPushT-v0, RustPushTVec and the scripted expert."""

import gymnasium as gym
import numpy as np
import pst.envs
import pytest
from gymnasium.utils.env_checker import check_env
from pst.envs import PushTExpert, RustPushTVec, sample_initial_poses

# gymnasium recommends a symmetric, normalised action space; ours is Chi et al.'s px.
_BOX_ADVICE = "ignore:.*recommend using a symmetric and normalized space:UserWarning"


@pytest.mark.filterwarnings(_BOX_ADVICE)
@pytest.mark.parametrize("action_mode", ["absolute", "delta"])
def test_check_env_passes(action_mode, monkeypatch):
    # check_env also draws the env in "human" mode. Without a display SDL falls back to its
    # offscreen driver, whose EGL teardown terminates the EGL display MuJoCo keeps for the whole
    # process: a MuJoCo render later in the session then fails with EGL_NOT_INITIALIZED.
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = gym.make("pst/RustPushT-v0", action_mode=action_mode, render_mode="rgb_array")
    check_env(env.unwrapped)


def test_reset_to_an_exact_pose_and_info():
    env = gym.make("pst/RustPushT-v0")
    pose = (812.3456789, 655.5, 2.0)
    obs, info = env.reset(options={"block_pose": pose})
    np.testing.assert_array_equal(obs, [750.0, 750.0, *pose])
    assert info["initial_distance"] == pytest.approx(np.hypot(62.3456789, 94.5))
    obs, reward, terminated, truncated, info = env.step(np.array([750.0, 750.0]))
    assert reward == -info["distance"] and not terminated and not truncated
    assert info["is_success"] is False


def test_splits_draw_from_their_torus():
    env = gym.make("pst/RustPushT-v0")
    for split, (r0, r1) in (("id", (32, 180)), ("ood", (180, 534))):
        for seed in range(20):
            _, info = env.reset(seed=seed, options={"split": split})
            assert r0 <= info["initial_distance"] <= r1
    a, _ = env.reset(seed=5)
    b, _ = env.reset(seed=5)
    np.testing.assert_array_equal(a, b)


def test_episode_truncates_at_the_horizon_and_success_does_not_terminate():
    env = gym.make("pst/RustPushT-v0", horizon=7)
    env.reset(seed=0)
    for t in range(7):
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (t == 6)


@pytest.mark.parametrize("bad", [np.array([np.nan, 1.0]), np.array([np.inf, 1.0]), np.zeros(3), np.zeros((1, 2))])
def test_bad_actions_raise_value_error(bad):
    env = gym.make("pst/RustPushT-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


def test_bad_reset_options_raise_value_error():
    env = gym.make("pst/RustPushT-v0")
    with pytest.raises(ValueError, match="block_pose"):
        env.reset(options={"block_pose": (750.0, 750.0, 0.0)})  # overlaps the agent
    with pytest.raises(ValueError, match="block_pose"):
        env.reset(options={"block_pose": (750.0, 750.0)})
    with pytest.raises(ValueError, match="split"):
        env.reset(options={"split": "test"})
    with pytest.raises(ValueError, match="action_mode"):
        gym.make("pst/RustPushT-v0", action_mode="relative")


def test_commands_outside_the_walls_are_clamped():
    env = gym.make("pst/RustPushT-v0", action_mode="delta")
    env.reset(seed=1)
    for _ in range(60):
        obs, *_ = env.step(np.array([1e6, -1e6]))
    assert obs[0] == pytest.approx(1485.0, abs=0.5) and obs[1] == pytest.approx(15.0, abs=0.5)


def test_vector_env_equals_single_envs_bit_for_bit():
    n, steps = 5, 40
    poses = sample_initial_poses("id", n, 3)
    rng = np.random.default_rng(0)
    actions = rng.uniform(500, 1000, (steps, n, 2))
    for threads in (1, 2):
        vec = RustPushTVec(n, num_threads=threads)
        obs, _ = vec.reset(options={"block_pose": poses})
        trace = [obs]
        for a in actions:
            obs, *_ = vec.step(a)
            trace.append(obs)
        trace = np.stack(trace)
        for i in range(n):
            env = gym.make("pst/RustPushT-v0")
            single = [env.reset(options={"block_pose": poses[i]})[0]]
            single += [env.step(a[i])[0] for a in actions]
            np.testing.assert_array_equal(np.stack(single), trace[:, i])


def test_vector_env_autoresets_on_the_next_step():
    vec = RustPushTVec(3, horizon=4)
    vec.reset(seed=10, options={"split": "ood"})
    hold = np.full((3, 2), 750.0)
    for _ in range(3):
        *_, truncated, _ = vec.step(hold)
        assert not truncated.any()
    *_, truncated, _ = vec.step(hold)
    assert truncated.all()
    obs, reward, terminated, truncated, info = vec.step(hold)
    np.testing.assert_array_equal(obs[:, :2], 750.0)  # agents back at the start
    np.testing.assert_array_equal(reward, 0.0)
    assert not truncated.any() and not terminated.any()
    assert ((info["initial_distance"] >= 180) & (info["initial_distance"] <= 534)).all()
    with pytest.raises(ValueError, match=r"actions: expected shape \(3, 2\)"):
        vec.step(np.zeros((2, 2)))


def test_expert_solves_at_least_19_of_20_seeded_id_starts():
    n = 20
    vec = RustPushTVec(n)
    obs, _ = vec.reset(options={"block_pose": sample_initial_poses("id", n, 42)})
    expert = PushTExpert(n, seed=42)
    for _ in range(pst.envs.pusht.HORIZON):
        obs, reward, *_, info = vec.step(expert.act(obs))
    assert info["is_success"].sum() >= 19, info["distance"]


def test_render_gives_an_rgb_frame_showing_agent_and_t():
    env = gym.make("pst/RustPushT-v0", render_mode="rgb_array")
    env.reset(options={"block_pose": (900.0, 750.0, 0.0)})
    frame = env.render()
    assert frame.shape == (512, 512, 3) and frame.dtype == np.uint8
    scale = 512 / 1500
    agent = frame[int(750 * scale), int(750 * scale)]
    block = frame[int(750 * scale), int(900 * scale)]
    assert tuple(agent) == (65, 105, 225)
    assert tuple(block) == (119, 136, 153)
