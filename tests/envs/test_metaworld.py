"""pst's Meta-World envs: the cube, the commanded yaw, exact and seeded resets, observation
conventions, fidelity to stock Meta-World's physics and reward, gymnasium's checker."""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np
import pst.envs  # noqa: F401  (registers the ids)
import pytest
from gymnasium.utils.env_checker import check_env
from metaworld.envs.sawyer_assembly_peg_v3 import SawyerNutAssemblyEnvV3
from metaworld.envs.sawyer_pick_place_v3 import SawyerPickPlaceEnvV3
from pst.envs.metaworld import MetaWorldAssemblyEnv, MetaWorldPickPlaceEnv, assembly, pickplace
from pst.envs.metaworld.common import HAND_QUAT_DEFAULT
from pst.envs.metaworld.pickplace import _CubePickPlaceSim
from pst.transforms.rotations import quat_mul, quat_of_yaw, yaw_of_quat


@pytest.fixture(scope="module")
def pp() -> MetaWorldPickPlaceEnv:
    env = MetaWorldPickPlaceEnv()
    yield env
    env.close()


@pytest.fixture(scope="module")
def asm() -> MetaWorldAssemblyEnv:
    env = MetaWorldAssemblyEnv()
    yield env
    env.close()


def _stock(cls, rand_vec):
    """A stock Meta-World env with its start frozen at `rand_vec` (object xyz, goal xyz)."""
    env = cls()
    env._set_task_called = True
    env._freeze_rand_vec = True
    env._partially_observable = False
    env._last_rand_vec = np.asarray(rand_vec, dtype=np.float64)
    return env


# ---- the cube ------------------------------------------------------------------------------


def test_cube_replaces_the_cylinder_and_nothing_else():
    stock, cube = SawyerPickPlaceEnvV3().model, _CubePickPlaceSim().model
    obj = cube.geom("objGeom").id
    assert cube.geom_type[obj] == mujoco.mjtGeom.mjGEOM_BOX
    np.testing.assert_array_equal(cube.geom_size[obj], [0.02, 0.02, 0.02])
    assert stock.geom_type[obj] == mujoco.mjtGeom.mjGEOM_CYLINDER
    for name in ("nq", "nv", "nu", "nbody", "ngeom", "nsite", "neq"):
        assert getattr(cube, name) == getattr(stock, name), name
    others = np.arange(cube.ngeom) != obj
    np.testing.assert_array_equal(cube.geom_type[others], stock.geom_type[others])
    np.testing.assert_array_equal(cube.geom_size[others], stock.geom_size[others])
    np.testing.assert_array_equal(cube.body_mass, stock.body_mass)
    np.testing.assert_array_equal(cube.body_inertia, stock.body_inertia)
    np.testing.assert_array_equal(cube.geom_friction, stock.geom_friction)


def test_cube_rests_on_the_table(pp):
    obs, _ = pp.reset(options={"object_pose": (-0.1, 0.5)})
    np.testing.assert_allclose(obs["entities"][0, :3], [-0.1, 0.5, pickplace.CUBE_HALF_WIDTH], atol=1e-12)
    for _ in range(60):
        obs, *_ = pp.step(np.array([0.0, 0.0, 0.0, -1.0]))
    cube = obs["entities"][0]
    np.testing.assert_allclose(cube[:3], [-0.1, 0.5, 0.02], atol=1e-3)
    np.testing.assert_allclose(cube[3:], [1.0, 0.0, 0.0, 0.0], atol=1e-3)


def test_pickplace_steps_exactly_like_stock_meta_world(pp):
    x, y = 0.05, 0.55
    stock = _stock(_CubePickPlaceSim, [x, y, 0.02, *pickplace.GOAL])
    raw, _ = stock.reset()
    obs, _ = pp.reset(options={"object_pose": (x, y)})
    np.testing.assert_allclose(obs["ee"][:3], raw[:3], atol=1e-9)
    rng = np.random.default_rng(0)
    for _ in range(60):
        a = rng.uniform(-1, 1, 4).astype(np.float32)
        raw, *_ = stock.step(a)
        obs, *_ = pp.step(a.astype(np.float64))
        np.testing.assert_allclose(obs["ee"][:3], raw[:3], atol=1e-7)
        np.testing.assert_allclose(obs["entities"][0, :3], raw[4:7], atol=1e-7)
        assert obs["extras"][0] == pytest.approx(raw[3], abs=1e-7)


def test_pickplace_reward_is_minus_the_distance_to_the_goal(pp):
    pp.reset(options={"object_pose": (0.3, 0.45)})
    obs, reward, _, _, info = pp.step(np.zeros(4))
    distance = np.linalg.norm(obs["entities"][0, :3] - pickplace.GOAL)
    assert reward == pytest.approx(-distance)
    assert info["distance"] == pytest.approx(distance)
    assert info["is_success"] is False


# ---- Assembly: yaw, tool pose, reward ------------------------------------------------------


def test_alpha_turns_the_gripper_and_keeps_it_level(asm):
    asm.reset(options={"object_pose": (-0.3, 0.45, 0.0)})
    alpha = 1.0
    for t in range(120):
        obs, *_ = asm.step(np.array([0.0, 0.0, 0.0, alpha, -1.0]))
        rel = quat_mul(asm.data.xquat[asm._hand_body], HAND_QUAT_DEFAULT * np.array([1, -1, -1, -1]))
        w, x, y, z = rel
        tilt = math.acos(min(1.0, 1.0 - 2.0 * (x * x + y * y)))
        assert tilt < math.radians(2.0), f"step {t}: tilt {math.degrees(tilt):.2f} deg"
    assert asm.hand_yaw() == pytest.approx(alpha, abs=0.03)
    np.testing.assert_allclose(obs["ee"][3:], quat_of_yaw(asm.hand_yaw()), atol=1e-12)
    # The fingers close along the gripper's y axis: world y turned by alpha.
    pads = asm.data.body("leftpad").xpos - asm.data.body("rightpad").xpos
    heading = math.atan2(pads[1], pads[0])
    assert math.remainder(heading - (alpha + math.pi / 2), math.pi) == pytest.approx(0.0, abs=0.05)


def test_alpha_is_rate_limited(asm):
    asm.reset(options={"object_pose": (-0.3, 0.45, 0.0)})
    asm.step(np.array([0.0, 0.0, 0.0, 1.5, -1.0]))
    assert asm._mocap_yaw == pytest.approx(assembly.YAW_RATE)
    np.testing.assert_allclose(asm.data.mocap_quat[0], quat_mul(quat_of_yaw(assembly.YAW_RATE), HAND_QUAT_DEFAULT))


@pytest.mark.parametrize("pose", [(0.1, 0.5, 0.3), (-0.4, 0.7, 4.0), (0.45, 0.39, 2 * math.pi - 0.1)])
def test_assembly_reset_places_the_tool_exactly(asm, pose):
    obs, _ = asm.reset(options={"object_pose": pose})
    handle, q = obs["entities"][0, :3], obs["entities"][0, 3:]
    np.testing.assert_allclose(handle, [pose[0], pose[1], assembly.TOOL_Z], atol=1e-12)
    assert q[0] >= 0.0
    assert math.remainder(float(yaw_of_quat(q)) - pose[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    ring = asm.data.site("RoundNut").xpos
    np.testing.assert_allclose(ring[:2], assembly.ring_position(np.array(pose)), atol=1e-12)
    assert np.linalg.norm(ring[:2] - handle[:2]) == pytest.approx(assembly.HANDLE_TO_RING, abs=1e-9)


def test_assembly_steps_and_scores_like_stock_at_the_stock_tool_pose(asm):
    stock = _stock(SawyerNutAssemblyEnvV3, [0.0, 0.6, 0.02, *assembly.PEG_TOP])
    stock.reset()
    asm.reset(options={"object_pose": (0.13, 0.6, math.pi / 2)})
    # pst measures the grab term's progress from the handle's start, stock from the ring's;
    # at the stock yaw they differ in x only, which the comparison takes out.
    stock.obj_init_pos = asm._sim.obj_init_pos.copy()
    rng = np.random.default_rng(0)
    for _ in range(60):
        a = rng.uniform(-1, 1, 4).astype(np.float32)
        raw, r_stock, *_ = stock.step(a)
        obs, r, *_ = asm.step(np.r_[a[:3], 0.0, a[3]])
        np.testing.assert_allclose(obs["ee"][:3], raw[:3], atol=1e-6)
        # Stock keeps the tool's orientation from settling during the hand reset (~0.02° off
        # flat); pst sets it exactly, hence 0.05 mm at the handle.
        np.testing.assert_allclose(obs["entities"][0, :3], raw[4:7], atol=1e-4)
        # The stock orientation term reads ~0.9996 for a flat tool (its ideal quaternion is rounded).
        assert r == pytest.approx(r_stock, rel=2e-3)


def _tilted(asm, yaw, tilt, sign=1.0):
    asm.reset(options={"object_pose": (-0.3, 0.45, yaw)})
    q = quat_mul(quat_of_yaw(yaw), np.array([math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0]))
    asm.data.xquat[asm._tool_body] = sign * q
    return asm._orientation_term(), sign * q


def test_orientation_term_ignores_yaw_and_quaternion_sign(asm):
    flat = [_tilted(asm, yaw, 0.0, sign)[0] for yaw in (0.0, 1.0, math.pi, 5.0) for sign in (1.0, -1.0)]
    np.testing.assert_allclose(flat, 1.0, atol=1e-12)
    tilt = math.radians(20.0)
    ours, q = _tilted(asm, math.pi / 2, tilt)
    obs = np.zeros(39)
    obs[7:11] = q
    # At the stock yaw, a tilt scores as in Meta-World (up to its rounded ideal quaternion).
    assert ours == pytest.approx(SawyerNutAssemblyEnvV3._reward_quat(obs), abs=2e-3)
    assert ours == pytest.approx(1.0 - 2.0 * math.sin(tilt / 4) / 0.4)
    for yaw, sign in ((0.0, 1.0), (3.0, -1.0)):
        assert _tilted(asm, yaw, tilt, sign)[0] == pytest.approx(ours)


def test_assembly_refuses_unfair_starts(asm):
    ring_on_peg = (assembly.PEG_TOP[0], assembly.PEG_TOP[1] - assembly.HANDLE_TO_RING, 0.0)
    assert not assembly.clear_of_peg(np.array(ring_on_peg))
    with pytest.raises(ValueError, match="overlap the peg"):
        asm.reset(options={"object_pose": ring_on_peg})
    # The ring 13 cm in front of a handle at the OOD front edge hangs over the table's edge.
    with pytest.raises(ValueError, match="table's edge"):
        asm.reset(options={"object_pose": (-0.465, 0.38, math.pi)})
    # The OOD back corners are beyond reach: the hand stops ~7 cm above the table there.
    with pytest.raises(ValueError, match="reach"):
        asm.reset(options={"object_pose": (-0.465, 0.72, 0.0)})
    assert assembly.valid_start(np.array([(-0.465, 0.72, 4.0), (0.0, 0.5, 1.0)])).all()


def test_pickplace_refuses_the_back_corners_beyond_reach(pp):
    with pytest.raises(ValueError, match="reach"):
        pp.reset(options={"object_pose": (-0.465, 0.70)})
    assert pickplace.within_reach(np.array([(0.465, 0.70), (-0.455, 0.70), (-0.465, 0.69)])).all()


# ---- resets, seeding, conventions, bad input ------------------------------------------------


@pytest.mark.parametrize(
    "env_name, pose, other", [("pp", (0.2, 0.45), (-0.4, 0.69)), ("asm", (0.2, 0.45, 1.0), (-0.4, 0.69, 5.0))]
)
def test_reset_to_a_pose_is_bit_identical_whatever_ran_before(request, env_name, pose, other):
    env = request.getfixturevalue(env_name)
    first, _ = env.reset(options={"object_pose": pose})
    env.reset(options={"object_pose": other})
    for _ in range(30):
        env.step(env.action_space.sample())
    again, _ = env.reset(options={"object_pose": pose})
    for key in first:
        np.testing.assert_array_equal(first[key], again[key])
    a = np.linspace(-0.5, 0.5, env.action_space.shape[0])
    s1, *_ = env.step(a)
    env.reset(options={"object_pose": pose})
    s2, *_ = env.step(a)
    for key in s1:
        np.testing.assert_array_equal(s1[key], s2[key])


@pytest.mark.parametrize("env_name", ["pp", "asm"])
def test_reset_seed_seeds_the_start(request, env_name):
    env = request.getfixturevalue(env_name)
    starts = {}
    for seed in (0, 0, 1):
        obs, _ = env.reset(seed=seed)
        follow, _ = env.reset()
        starts.setdefault(seed, []).append((obs["entities"].copy(), follow["entities"].copy()))
    (a0, f0), (b0, g0) = starts[0]
    np.testing.assert_array_equal(a0, b0)
    np.testing.assert_array_equal(f0, g0)
    assert not np.array_equal(a0, starts[1][0][0])
    assert not np.array_equal(a0, f0)
    xy = a0[0, :2]
    low, high = (pickplace.ID_LOW, pickplace.ID_HIGH) if env_name == "pp" else (assembly.ID_LOW, assembly.ID_HIGH)
    assert np.all(xy >= low) and np.all(xy <= high)


def test_observation_conventions(pp, asm):
    obs, _ = pp.reset(options={"object_pose": (0.0, 0.5)})
    assert pp.observation_space.contains(obs)
    np.testing.assert_array_equal(obs["ee"][3:], [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(obs["entities"][0, 3:], [1.0, 0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(obs["targets"], [pickplace.GOAL])
    assert obs["extras"][0] == pytest.approx(1.0, abs=0.02)

    yaw = 2.5
    obs, _ = asm.reset(options={"object_pose": (0.0, 0.5, yaw)})
    assert asm.observation_space.contains(obs)
    # MuJoCo's w, x, y, z order, qw >= 0 (yaw 2.5 rad about z).
    np.testing.assert_allclose(obs["entities"][0, 3:], [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)], atol=1e-12)
    np.testing.assert_array_equal(obs["targets"], [assembly.PEG_TOP])
    w, x, y, z = obs["ee"][3:]
    assert w > 0.99 and x == 0.0 and y == 0.0
    obs, _ = asm.reset(options={"object_pose": (0.0, 0.5, yaw + math.pi)})
    assert obs["entities"][0, 3] >= 0.0


@pytest.mark.parametrize("env_name", ["pp", "asm"])
def test_bad_input_raises_value_error(request, env_name):
    env = request.getfixturevalue(env_name)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.zeros(7))
    with pytest.raises(ValueError, match="action"):
        env.step(np.full(env.action_space.shape, np.nan))
    with pytest.raises(ValueError, match="object_pose"):
        env.reset(options={"object_pose": (0.0,) * (env.pose_dim + 1)})
    with pytest.raises(ValueError, match="object_pose"):
        env.reset(options={"object_pose": (0.9, 0.5, 0.0)[: env.pose_dim]})
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"block_pose": (0.0, 0.5)})


def test_episode_truncates_at_the_horizon(pp):
    pp.reset(seed=0)
    for t in range(pp.horizon):
        *_, truncated, _ = pp.step(np.zeros(4))
        assert truncated == (t + 1 == pp.horizon)


# ---- gymnasium ------------------------------------------------------------------------------


def test_pickplace_passes_check_env():
    env = gym.make("pst/MetaWorldPickPlace-v0")
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_assembly_passes_check_env_with_its_radian_yaw():
    env = gym.make("pst/MetaWorldAssembly-v0")
    # The one warning: gymnasium recommends actions in [-1, 1]; α is in radians because the
    # yaw problem space rotates it by the EE heading. Any other warning fails the test.
    with pytest.warns(UserWarning, match="recommend using a symmetric and normalized space") as record:
        check_env(env.unwrapped, skip_render_check=True)
    assert all("recommend using a symmetric and normalized space" in str(w.message) for w in record)
    env.close()


def test_render_gives_frames(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "egl")
    env = gym.make("pst/MetaWorldAssembly-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    assert frame.std() > 10
    env.close()


@pytest.mark.parametrize("env_id", ["pst/MetaWorldPickPlace-v0", "pst/MetaWorldAssembly-v0"])
def test_textures_are_left_out_without_a_render_mode(env_id):
    """An evaluation holds one model copy per start; a model that is never drawn needs no
    textures (a third of its memory). A rendering env keeps them."""
    plain = gym.make(env_id).unwrapped
    drawn = gym.make(env_id, render_mode="rgb_array").unwrapped
    assert plain.model.ntex == 0 and plain.model.tex_data.size == 0
    assert drawn.model.ntex > 0 and drawn.model.tex_data.nbytes > 1_000_000
    # Everything the physics reads is the same model.
    for name in ("body_pos", "body_mass", "geom_size", "geom_friction", "mesh_vert", "dof_damping"):
        np.testing.assert_array_equal(getattr(plain.model, name), getattr(drawn.model, name), err_msg=name)
    plain.close()
    drawn.close()
