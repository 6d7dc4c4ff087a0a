"""The Meta-World tasks behind the pipeline's Task interface: start sets, OOD distance, the
process-parallel batch env, demonstrations, problem spaces; and the scripted experts."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pst.envs.metaworld import MetaWorldAssemblyEnv, MetaWorldPickPlaceEnv, assembly, pickplace
from pst.envs.metaworld.experts import assembly_expert, pickplace_expert
from pst.envs.process_pool import ProcessBatchEnv
from pst.tasks import get_task
from pst.transforms.observation import Observation

TASKS = ("metaworld-pickplace", "metaworld-assembly")


def _failing_env():
    raise RuntimeError("no simulator here")


@pytest.mark.parametrize("name", TASKS)
def test_start_sets_are_seeded_and_in_their_regions(name):
    task = get_task(name)
    ids, ood = task.sample_initial_states("id", 300, 7), task.sample_initial_states("ood", 300, 7)
    np.testing.assert_array_equal(ids, task.sample_initial_states("id", 300, 7))
    assert not np.array_equal(ids, task.sample_initial_states("id", 300, 8))
    assert ids.shape == ood.shape == (300, len(task.layout.init))
    assert np.all((ids[:, :2] >= task.id_low) & (ids[:, :2] <= task.id_high))
    assert np.all((ood[:, :2] >= task.ood_low) & (ood[:, :2] <= task.ood_high))
    np.testing.assert_array_equal(task.ood_distance(ids), 0.0)
    assert np.all(task.ood_distance(ood) > 0.0)
    both = np.concatenate((ids, ood))
    if name == "metaworld-assembly":
        assert np.all((both[:, 2] >= 0.0) & (both[:, 2] < 2 * math.pi))
        assert assembly.valid_start(both).all()
    else:
        assert pickplace.within_reach(both).all()


@pytest.mark.parametrize("name", TASKS)
def test_ood_distance_is_zero_inside_and_one_on_the_ood_edge(name):
    task = get_task(name)
    lo, hi, olo, ohi = task.id_low, task.id_high, task.ood_low, task.ood_high
    mid = (lo + hi) / 2
    pad = [0.0] * (len(task.layout.init) - 2)
    points = np.array(
        [
            [*mid, *pad],
            [*lo, *pad],
            [olo[0], mid[1], *pad],
            [ohi[0], mid[1], *pad],
            [mid[0], olo[1], *pad],
            [mid[0], ohi[1], *pad],
            [*ohi, *pad],
            [(hi[0] + ohi[0]) / 2, mid[1], *pad],
        ]
    )
    np.testing.assert_allclose(task.ood_distance(points), [0, 0, 1, 1, 1, 1, 1, 0.5], atol=1e-12)
    with pytest.raises(ValueError, match="inits"):
        task.ood_distance(np.zeros((3, 5)))


def test_batch_env_matches_single_envs_in_order():
    task = get_task("metaworld-assembly")
    inits = task.sample_initial_states("ood", 3, 0)
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (5, 3, 5))
    with ProcessBatchEnv(MetaWorldAssemblyEnv, [{"object_pose": tuple(p)} for p in inits], n_workers=2) as env:
        assert env.num_envs == 3
        batch = [env.reset()]
        infos = []
        for a in actions:
            obs, reward, info = env.step(a)
            batch.append(obs)
            infos.append((reward, info))
    single = MetaWorldAssemblyEnv()
    for i, pose in enumerate(inits):
        obs, _ = single.reset(options={"object_pose": tuple(pose)})
        np.testing.assert_array_equal(batch[0].entities[i], obs["entities"])
        for t, a in enumerate(actions):
            obs, reward, _, _, info = single.step(a[i])
            np.testing.assert_array_equal(batch[t + 1].ee[i], obs["ee"])
            np.testing.assert_array_equal(batch[t + 1].entities[i], obs["entities"])
            assert infos[t][0][i] == reward
            assert infos[t][1]["distance"][i] == info["distance"]
            assert infos[t][1]["initial_distance"][i] == info["initial_distance"]
            assert infos[t][1]["is_success"][i] == info["is_success"]
    single.close()


def test_batch_env_reports_worker_failures_and_bad_actions():
    with pytest.raises(RuntimeError, match="no simulator here"):
        ProcessBatchEnv(_failing_env, [{}])
    with ProcessBatchEnv(MetaWorldPickPlaceEnv, [{"object_pose": (0.0, 0.5)}]) as env:
        env.reset()
        with pytest.raises(ValueError, match=r"actions: expected shape \(N=1, D_a\)"):
            env.step(np.zeros((2, 4)))


def test_collect_demos_records_structured_episodes():
    task = get_task("metaworld-pickplace")
    episodes = task.collect_demos(3, seed=5)
    np.testing.assert_array_equal([e.init for e in episodes], task.sample_initial_states("id", 3, 5))
    for e in episodes:
        assert e.success
        first = e.meta["first_success_step"]
        assert len(e) == first + 1 + 20
        assert e.obs.ee.shape == (len(e), 7) and e.obs.entities.shape == (len(e), 1, 7)
        assert e.obs.targets.shape == (len(e), 1, 3) and e.obs.extras.shape == (len(e), 1)
        assert e.actions.shape == (len(e), len(task.layout.actions)) and e.rewards.shape == (len(e),)
        # The first observation is the start the episode was reset to, and actions are the expert's.
        np.testing.assert_allclose(e.obs.entities[0, 0, :2], e.init, atol=1e-12)
        np.testing.assert_array_equal(e.actions, pickplace_expert(e.obs))


@pytest.mark.parametrize(
    "name, frame, d_a", [("metaworld-pickplace", "translation", 4), ("metaworld-assembly", "yaw", 5)]
)
def test_problem_spaces(name, frame, d_a):
    task = get_task(name)
    t2 = task.problem_space("T2", None, 2, 10)
    lam = task.spec.default_lam
    assert (t2.dim, t2.frame, t2.action, t2.lam, t2.history, t2.chunk) == (3, frame, "delta", lam, 2, 10)
    assert t2.action_dim == d_a == len(task.layout.actions)
    assert task.problem_space("T2", 0.05, 1, 1).lam == 0.05
    assert task.problem_space("P", None, 1, 1).lam is None
    with pytest.raises(ValueError, match="kind"):
        task.problem_space("T3", None, 1, 1)


def test_assembly_problem_space_turns_with_the_gripper():
    task = get_task("metaworld-assembly")
    t1 = task.problem_space("T1", None, 1, 1)
    env = MetaWorldAssemblyEnv()
    o, _ = env.reset(options={"object_pose": (0.0, 0.5, 1.0)})
    for _ in range(80):
        o, *_ = env.step(np.array([0.0, 0.0, 0.0, 0.8, -1.0]))
    env.close()
    obs = Observation(o["ee"][None, None], o["entities"][None, None], o["targets"][None, None], o["extras"][None, None])
    world = np.array([[[1.0, 0.0, 0.0, 0.8, 0.5]]])
    target = t1.transform_actions(obs, world)
    yaw = math.atan2(o["ee"][6], o["ee"][3]) * 2
    # A world +x step is, in the gripper's frame, turned by minus its heading; α becomes relative.
    np.testing.assert_allclose(target[0, 0, :2], [math.cos(yaw), -math.sin(yaw)], atol=1e-9)
    assert target[0, 0, 3] == pytest.approx(0.8 - yaw)
    np.testing.assert_allclose(t1.inverse_action(obs, target), world, atol=1e-12)


def test_draw_id_region_outlines_the_id_rectangle_in_red():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    task = get_task("metaworld-assembly")
    fig, ax = plt.subplots()
    task.draw_id_region(ax)
    (patch,) = ax.patches
    np.testing.assert_allclose(patch.get_xy(), task.id_low)
    assert patch.get_width() == pytest.approx(0.3) and patch.get_height() == pytest.approx(0.24)
    assert patch.get_edgecolor()[:3] == (1.0, 0.0, 0.0)
    plt.close(fig)


def _run_expert(env, expert, pose) -> bool:
    o, _ = env.reset(options={"object_pose": tuple(pose)})
    for _ in range(env.horizon):
        obs = Observation(o["ee"][None], o["entities"][None], o["targets"][None], o["extras"][None])
        o, _, _, _, info = env.step(expert(obs)[0])
    return bool(info["is_success"])


@pytest.mark.parametrize(
    "name, env_cls, expert",
    [
        ("metaworld-pickplace", MetaWorldPickPlaceEnv, pickplace_expert),
        ("metaworld-assembly", MetaWorldAssemblyEnv, assembly_expert),
    ],
)
def test_experts_succeed_on_seeded_id_starts(name, env_cls, expert):
    env = env_cls()
    starts = get_task(name).sample_initial_states("id", 10, 123)
    successes = sum(_run_expert(env, expert, p) for p in starts)
    env.close()
    assert successes >= 9, f"{successes}/10"


@pytest.mark.slow
@pytest.mark.parametrize(
    "name, env_cls, expert",
    [
        ("metaworld-pickplace", MetaWorldPickPlaceEnv, pickplace_expert),
        ("metaworld-assembly", MetaWorldAssemblyEnv, assembly_expert),
    ],
)
@pytest.mark.parametrize("split", ["id", "ood"])
def test_experts_meet_their_rate_on_100_starts(name, env_cls, expert, split):
    env = env_cls()
    starts = get_task(name).sample_initial_states(split, 100, 0)
    successes = sum(_run_expert(env, expert, p) for p in starts)
    env.close()
    assert successes >= 95, f"{successes}/100"
