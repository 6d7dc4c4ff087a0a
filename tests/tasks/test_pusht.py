"""RustPushTTask: samplers (ranges, determinism, clear of the agent), OOD distance, the structured
observation, the problem spaces, the batch env and the expert's demonstrations."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from pst.tasks import get_task  # noqa: E402
from pst.tasks.base import Task  # noqa: E402
from pst.tasks.pusht import DEMO_TAIL, RustPushTTask  # noqa: E402

TARGET = np.array([750.0, 750.0])
KEYPOINT = np.array([0.0, (120 * 30 * 15 + 30 * 90 * 75) / (120 * 30 + 30 * 90)])
BOXES = [((0.0, 15.0), (60.0, 15.0)), ((0.0, 75.0), (15.0, 45.0))]


def _distance_to_t(p: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """`(n,)` distance from world point `p` to each T of keypoint poses `(n, 3)`, independent of pst."""
    rel = p - poses[:, :2]
    c, s = np.cos(-poses[:, 2]), np.sin(-poses[:, 2])
    body = np.stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]], 1) + KEYPOINT
    d = []
    for centre, half in BOXES:
        q = np.abs(body - centre) - half
        d.append(np.hypot(*np.maximum(q, 0).T) + np.minimum(q.max(1), 0))
    return np.min(d, axis=0)


@pytest.fixture(scope="module")
def task() -> RustPushTTask:
    return get_task("rust-pusht")


def test_registry_gives_the_task_with_the_papers_numbers(task):
    assert isinstance(task, RustPushTTask) and isinstance(task, Task)
    spec = task.spec
    assert (task.name, spec.default_lam, spec.n_demos, spec.n_eval_id, spec.n_eval_ood) == (
        "rust-pusht",
        150.0,
        200,
        100,
        400,
    )
    assert spec.horizon >= 300
    assert task.params()["id_radii"] == [32.0, 180.0] and task.params()["horizon"] == spec.horizon


@pytest.mark.parametrize(("split", "radii"), [("id", (32.0, 180.0)), ("ood", (180.0, 534.0))])
def test_samplers_lie_on_their_torus_clear_of_the_agent(task, split, radii):
    inits = task.sample_initial_states(split, 2000, seed=3)
    assert inits.shape == (2000, 3) and inits.dtype == np.float64
    r = np.hypot(*(inits[:, :2] - TARGET).T)
    assert r.min() >= radii[0] and r.max() <= radii[1]
    # Spread over the whole torus, not a corner of it: all radii, directions and angles are drawn
    # (near r = 32 most poses would cover the agent's start, so the inner edge is thinner).
    assert r.min() < radii[0] + 20 and r.max() > radii[1] - 10
    phi = np.arctan2(*(inits[:, :2] - TARGET).T[::-1])
    assert np.histogram(phi, bins=8, range=(-np.pi, np.pi))[0].min() > 150
    assert np.all(np.abs(inits[:, 2]) <= np.pi) and np.histogram(inits[:, 2], bins=8)[0].min() > 150
    # The agent starts at the target: no T may touch its disc (radius 15 px).
    assert _distance_to_t(TARGET, inits).min() >= 15.0


def test_samplers_are_deterministic_and_seeded(task):
    a = task.sample_initial_states("id", 50, seed=11)
    np.testing.assert_array_equal(a, task.sample_initial_states("id", 50, seed=11))
    assert not np.array_equal(a, task.sample_initial_states("id", 50, seed=12))
    assert not np.array_equal(a, task.sample_initial_states("ood", 50, seed=11))
    assert task.sample_initial_states("ood", 0, seed=0).shape == (0, 3)


def test_sampler_bad_input(task):
    with pytest.raises(ValueError, match="split"):
        task.sample_initial_states("test", 3, 0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n"):
        task.sample_initial_states("id", -1, 0)


def test_ood_distance_is_zero_on_the_id_torus_and_one_at_the_ood_rim(task):
    r = np.array([0.0, 16.0, 32.0, 100.0, 180.0, 357.0, 534.0, 600.0])
    phi = np.linspace(0, 5, len(r))
    inits = np.stack([750 + r * np.cos(phi), 750 + r * np.sin(phi), phi], 1)
    np.testing.assert_allclose(task.ood_distance(inits), [32 / 354, 16 / 354, 0, 0, 0, 0.5, 1.0, 420 / 354], atol=1e-12)
    ood = task.sample_initial_states("ood", 500, seed=1)
    d = task.ood_distance(ood)
    assert d.min() >= 0 and d.max() <= 1 and d.max() > 0.9
    assert np.all(task.ood_distance(task.sample_initial_states("id", 500, seed=1)) == 0)
    with pytest.raises(ValueError, match=r"inits.*\(n, 3\)"):
        task.ood_distance(np.zeros((4, 2)))


def test_object_position_and_id_region(task):
    inits = task.sample_initial_states("ood", 5, seed=0)
    np.testing.assert_array_equal(task.object_position(inits), inits[:, :2])
    fig, ax = plt.subplots()
    task.draw_id_region(ax)
    circles = sorted(((p.center, p.radius, p.get_edgecolor()) for p in ax.patches), key=lambda c: c[1])
    plt.close(fig)
    assert [(tuple(c), r) for c, r, _ in circles] == [((750.0, 750.0), 32.0), ((750.0, 750.0), 180.0)]
    assert all(np.allclose(e[:3], (1, 0, 0)) for _, _, e in circles)


def test_observation_is_the_structured_world_frame_view():
    from pst.tasks.pusht import observation

    raw = np.array([[[700.0, 720.0, 900.0, 650.0, 1.25]] * 2] * 3)  # (3, 2, 5)
    obs = observation(raw)
    assert obs.ee.shape == (3, 2, 3) and obs.entities.shape == (3, 2, 1, 3)
    assert obs.targets.shape == (3, 2, 1, 2) and obs.extras.shape == (3, 2, 0)
    np.testing.assert_array_equal(obs.ee[0, 0], [700.0, 720.0, 0.0])
    np.testing.assert_array_equal(obs.entities[0, 0, 0], [900.0, 650.0, 1.25])
    np.testing.assert_array_equal(obs.targets[2, 1, 0], TARGET)
    with pytest.raises(ValueError, match=r"\(\.\.\., 5\)"):
        observation(np.zeros((2, 4)))


@pytest.mark.parametrize("kind", ["P", "T1", "T2"])
def test_problem_spaces(task, kind):
    space = task.problem_space(kind, None, history=2, chunk=16)
    assert (space.kind, space.dim, space.frame, space.action, space.history, space.chunk) == (
        kind,
        2,
        "translation",
        "absolute",
        2,
        16,
    )
    assert space.lam == (150.0 if kind == "T2" else None)
    assert task.problem_space(kind, 90.0, 1, 1).lam == (90.0 if kind == "T2" else None)
    # The task's observations go through the space.
    obs = task.make_batch_env(task.sample_initial_states("id", 4, seed=0))
    try:
        first = obs.reset()
    finally:
        obs.close()
    from pst.transforms.observation import Observation

    x = space.transform_obs(Observation.stack([first, first], axis=1))
    assert x.shape[0] == 4 and np.isfinite(x).all()
    with pytest.raises(ValueError, match="kind"):
        task.problem_space("T3", None, 1, 1)


def test_batch_env_starts_from_the_given_inits_and_reports_distance(task):
    inits = task.sample_initial_states("ood", 6, seed=2)
    env = task.make_batch_env(inits)
    try:
        assert env.num_envs == 6
        obs = env.reset()
        np.testing.assert_allclose(obs.entities[:, 0], inits, atol=1e-9)
        np.testing.assert_allclose(obs.ee[:, :2], np.broadcast_to(TARGET, (6, 2)))
        # Holding the agent still: the T does not move, the reward is minus its distance.
        for _ in range(3):
            obs, reward, info = env.step(obs.ee[:, :2])
        d = np.hypot(*(inits[:, :2] - TARGET).T)
        np.testing.assert_allclose(info["distance"], d, atol=1e-6)
        np.testing.assert_allclose(reward, -d, atol=1e-6)
        np.testing.assert_allclose(info["initial_distance"], d, atol=1e-6)
        assert info["is_success"].dtype == bool and not info["is_success"].any()
        # Stepping on after the horizon keeps every env in its episode (no auto-reset).
        for _ in range(task.spec.horizon + 5):
            obs, reward, info = env.step(obs.ee[:, :2])
        np.testing.assert_allclose(info["distance"], d, atol=1e-6)
        # Reset goes back to the same starts.
        np.testing.assert_allclose(env.reset().entities[:, 0], inits, atol=1e-9)
    finally:
        env.close()
    with pytest.raises(ValueError, match="inits"):
        task.make_batch_env(np.zeros((3, 2)))


def test_collect_demos_records_every_episode_with_its_success(task):
    episodes = task.collect_demos(8, seed=5)
    inits = task.sample_initial_states("id", 8, seed=5)
    assert len(episodes) == 8
    for e, init in zip(episodes, inits):
        np.testing.assert_array_equal(e.init, init)
        np.testing.assert_allclose(e.obs.entities[0, 0], init, atol=1e-9)
        np.testing.assert_allclose(e.obs.ee[0], [750.0, 750.0, 0.0])
        assert 1 <= len(e) <= task.spec.horizon and e.actions.shape == (len(e), 2) and e.rewards.shape == (len(e),)
        # An episode goes on DEMO_TAIL steps after its first success (the first reward within 20 px).
        first = e.meta["first_success_step"]
        if first >= 0:
            assert np.all(-e.rewards[:first] > 20.0) and -e.rewards[first] <= 20.0
            assert len(e) == min(first + 1 + DEMO_TAIL, task.spec.horizon)
        else:
            assert len(e) == task.spec.horizon
        assert e.success == (-e.rewards[-1] <= 20.0)
    assert np.mean([e.success for e in episodes]) >= 0.75
    # The obs at step t+1 is the result of action t: the agent moves toward the command.
    e = episodes[0]
    assert np.linalg.norm(e.obs.ee[1, :2] - e.actions[0]) < np.linalg.norm(e.obs.ee[0, :2] - e.actions[0]) + 1e-9
