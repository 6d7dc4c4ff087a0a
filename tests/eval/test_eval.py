"""The evaluation's parts with small fakes: fixed sets, batched rollouts (history padding,
executed chunks), binning across seeds, the heat-map grid, records and the report."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pst.eval.binning import across_seeds, assign_bins, bin_centres, binned_stats, ood_bin_edges
from pst.eval.heatmap import interpolate_grid, mean_per_start, square_extent
from pst.eval.records import EPISODE_KEYS, episode_records, summary, variants
from pst.eval.report import write_report
from pst.eval.rollout import RolloutResult, rollout
from pst.eval.sets import EvalSets, load_or_make_eval_sets, make_eval_sets
from pst.tasks import SpaceTemplate, Task, TaskSpec
from pst.transforms.observation import Observation


class RingTask(Task):
    """Starts on rings around the origin: ID radius in [1, 2], OOD in (2, 4]."""

    name = "fake-ring"
    spec = TaskSpec(
        horizon=5,
        n_demos=2,
        n_eval_id=4,
        n_eval_ood=6,
        default_lam=1.0,
        space=SpaceTemplate(dim=2, frame="translation", action="absolute"),
        paper={},
    )

    def sample_initial_states(self, split, n, seed):
        rng = np.random.default_rng(seed)
        r = rng.uniform(1, 2, n) if split == "id" else rng.uniform(2, 4, n)
        a = rng.uniform(0, 2 * np.pi, n)
        return np.stack([r * np.cos(a), r * np.sin(a), a], axis=1)

    def ood_distance(self, inits):
        return np.clip((np.hypot(inits[:, 0], inits[:, 1]) - 2) / 2, 0, None)

    def object_position(self, inits):
        return inits[:, :2]

    def draw_id_region(self, ax):
        import matplotlib.patches

        for r in (1, 2):
            ax.add_patch(matplotlib.patches.Circle((0, 0), r, fill=False, color="red"))

    def collect_demos(self, n, seed):
        raise NotImplementedError

    def make_batch_env(self, inits):
        return CounterEnv(len(inits))


class CounterEnv:
    """Env whose observation at step t has `ee = (t, env index, 0)`; reward is minus the
    distance, which shrinks by the action's first component each step."""

    def __init__(self, n, start_distance=10.0):
        self.num_envs = n
        self.t = 0
        self.start = np.full(n, start_distance)
        self.distance = self.start.copy()
        self.actions = []

    def _obs(self):
        n = self.num_envs
        ee = np.stack([np.full(n, float(self.t)), np.arange(n, dtype=float), np.zeros(n)], axis=1)
        return Observation(ee, np.zeros((n, 1, 3)), np.zeros((n, 1, 2)), np.zeros((n, 0)))

    def reset(self):
        self.t = 0
        self.distance = self.start.copy()
        return self._obs()

    def step(self, actions):
        assert actions.shape == (self.num_envs, 2)
        self.actions.append(actions.copy())
        self.t += 1
        self.distance = self.distance - actions[:, 0]
        info = {"distance": self.distance.copy(), "is_success": self.distance <= 1.0, "initial_distance": self.start}
        return self._obs(), -self.distance, info

    def close(self):
        pass


class RecordingPolicy:
    """Returns a chunk of `chunk` actions `(1, k)` for k = 0..chunk-1 and records what it saw."""

    def __init__(self, history, n_action_steps, chunk):
        self.history, self.n_action_steps, self.chunk = history, n_action_steps, chunk
        self.seen = []

    def act(self, obs_history):
        self.seen.append(obs_history.ee.copy())
        b = obs_history.ee.shape[0]
        k = np.arange(self.chunk, dtype=float)
        return np.broadcast_to(np.stack([np.ones(self.chunk), k], axis=1), (b, self.chunk, 2)).copy()


# --- evaluation sets --------------------------------------------------------------------


def test_eval_sets_are_reproducible_and_round_trip(tmp_path):
    task = RingTask()
    a = make_eval_sets(task, 4, 6, seed=3)
    b = make_eval_sets(task, 4, 6, seed=3)
    c = make_eval_sets(task, 4, 6, seed=4)
    np.testing.assert_array_equal(a.inits, b.inits)
    assert not np.array_equal(a.inits, c.inits)
    assert a.inits.shape == (10, 3) and list(a.splits) == ["id"] * 4 + ["ood"] * 6
    # The splits come from different seeds: the angles do not repeat across them.
    assert not np.allclose(a.id[:, 2], a.ood[:4, 2])
    path = a.save(tmp_path / "eval_sets.npz")
    back = EvalSets.load(path)
    assert (back.task, back.seed) == ("fake-ring", 3)
    np.testing.assert_array_equal(back.inits, a.inits)


def test_stored_sets_are_reused_and_a_mismatch_is_refused(tmp_path):
    task = RingTask()
    path = tmp_path / "eval_sets.npz"
    first = load_or_make_eval_sets(path, task, 4, 6, seed=3)
    # A different request with a stored file returns the stored sets, unchanged ...
    again = load_or_make_eval_sets(path, task, 4, 6, seed=3)
    np.testing.assert_array_equal(first.inits, again.inits)
    # ... and never silently mixes in others.
    with pytest.raises(ValueError, match="eval_sets.npz"):
        load_or_make_eval_sets(path, task, 5, 6, seed=3)
    with pytest.raises(ValueError, match="seed"):
        load_or_make_eval_sets(path, task, 4, 6, seed=9)


def test_corrupt_set_file_names_the_file(tmp_path):
    path = tmp_path / "broken.npz"
    path.write_bytes(b"not an npz")
    with pytest.raises(ValueError, match="broken.npz"):
        EvalSets.load(path)


def test_empty_split_is_refused():
    with pytest.raises(ValueError, match="n_id"):
        make_eval_sets(RingTask(), 0, 3, seed=0)


# --- rollouts ---------------------------------------------------------------------------


def test_rollout_pads_history_with_first_observation_and_executes_chunks():
    env = CounterEnv(3)
    policy = RecordingPolicy(history=2, n_action_steps=3, chunk=4)
    result = rollout(policy, env, horizon=7)
    # Queried at t = 0, 3, 6; the last query executes only 1 of its 3 actions (horizon 7).
    assert len(policy.seen) == 3 and len(env.actions) == 7
    first, second, third = (s[:, :, 0] for s in policy.seen)
    np.testing.assert_array_equal(first, [[0, 0]] * 3)  # padded: the first observation twice
    np.testing.assert_array_equal(second, [[2, 3]] * 3)  # oldest first
    np.testing.assert_array_equal(third, [[5, 6]] * 3)
    # Each env's history stays its own (env index in ee[..., 1]).
    np.testing.assert_array_equal(policy.seen[1][:, 0, 1], [0, 1, 2])
    # Executed actions are the first n_action_steps of each chunk, in order.
    np.testing.assert_array_equal([a[0, 1] for a in env.actions], [0, 1, 2, 0, 1, 2, 0])
    np.testing.assert_allclose(result.final_distance, 3.0)
    np.testing.assert_allclose(result.final_reward, -3.0)
    np.testing.assert_allclose(result.initial_distance, 10.0)
    np.testing.assert_allclose(result.progress, 0.7)
    assert not result.success.any()
    assert set(result.seconds) == {"env", "policy"}


def test_rollout_history_one_sees_only_the_current_observation():
    env = CounterEnv(2, start_distance=2.0)
    policy = RecordingPolicy(history=1, n_action_steps=1, chunk=1)
    result = rollout(policy, env, horizon=4)
    assert [s.shape for s in policy.seen] == [(2, 1, 3)] * 4
    assert [s[0, 0, 0] for s in policy.seen] == [0, 1, 2, 3]
    assert result.success.all()  # distance 2 - 4 = -2 <= 1
    np.testing.assert_allclose(result.progress, 2.0)


def test_rollout_rejects_a_short_chunk():
    class Short(RecordingPolicy):
        def act(self, obs_history):
            return super().act(obs_history)[:, :1]

    with pytest.raises(ValueError, match=r"policy: act must return actions of shape \(B=2, T>=3"):
        rollout(Short(history=1, n_action_steps=3, chunk=3), CounterEnv(2), horizon=5)


# --- binning ----------------------------------------------------------------------------


def test_bins_id_at_zero_and_concentric_ood_shells():
    d = np.array([0.0, 0.0, 0.1, 0.25, 0.26, 0.5, 0.99, 1.0])
    edges = ood_bin_edges(d, 4)
    np.testing.assert_allclose(edges, [0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_array_equal(assign_bins(d, edges), [0, 0, 1, 1, 2, 2, 4, 4])
    np.testing.assert_allclose(bin_centres(edges), [0, 0.125, 0.375, 0.625, 0.875])
    # Beyond the last edge (another set's distances) still lands in the last shell.
    assert assign_bins(np.array([1.5]), edges)[0] == 4


def test_binned_stats_mean_within_seed_then_across_seeds():
    bins = np.array([0, 0, 1, 0, 0, 1])
    seeds = np.array([0, 0, 0, 1, 1, 1])
    values = np.array([1.0, 3.0, 10.0, 5.0, 7.0, 20.0])
    stats = binned_stats(values, bins, seeds, n_bins=3)
    np.testing.assert_allclose(stats.per_seed[:, :2], [[2.0, 10.0], [6.0, 20.0]])
    assert np.isnan(stats.per_seed[:, 2]).all()  # empty bin
    np.testing.assert_allclose(stats.mean[:2], [4.0, 15.0])
    np.testing.assert_allclose(stats.std[:2], [np.std([2, 6], ddof=1), np.std([10, 20], ddof=1)])
    np.testing.assert_array_equal(stats.counts, [2, 1, 0])


def test_binned_stats_refuses_seeds_on_different_sets():
    with pytest.raises(ValueError, match="seeds: seed 1"):
        binned_stats(np.ones(4), np.array([0, 1, 0, 0]), np.array([0, 0, 1, 1]), n_bins=2)


def test_one_seed_has_no_std():
    mean, std = across_seeds(np.array([[1.0, 2.0]]))
    np.testing.assert_allclose(mean, [1.0, 2.0])
    assert np.isnan(std).all()


def test_bad_distances_are_refused():
    with pytest.raises(ValueError, match="distances"):
        ood_bin_edges(np.array([0.1, -0.2]), 3)
    with pytest.raises(ValueError, match="n_ood_bins"):
        ood_bin_edges(np.array([0.1]), 0)


# --- heat-map grid ----------------------------------------------------------------------


def test_grid_shape_hull_and_values_at_data_points():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    vals = np.array([0.0, 1.0, 2.0, 3.0])  # v = x + 2y: linear, so interpolation is exact
    grid = interpolate_grid(pts, vals, extent=(-1.0, 2.0, -1.0, 2.0), resolution=31)
    assert grid.x.shape == (31,) and grid.y.shape == (31,) and grid.z.shape == (31, 31)
    gx, gy = np.meshgrid(grid.x, grid.y)
    inside = (gx >= -1e-9) & (gx <= 1 + 1e-9) & (gy >= -1e-9) & (gy <= 1 + 1e-9)
    assert np.isnan(grid.z[~inside]).all()
    np.testing.assert_allclose(grid.z[inside], (gx + 2 * gy)[inside], atol=1e-9)
    # Grid nodes that coincide with data points take the data values.
    for (x, y), v in zip(pts, vals):
        j, i = np.argmin(abs(grid.y - y)), np.argmin(abs(grid.x - x))
        assert grid.z[j, i] == pytest.approx(v)


def test_grid_rejects_bad_shapes():
    with pytest.raises(ValueError, match=r"points, values: need \(n, 2\)"):
        interpolate_grid(np.zeros((4, 3)), np.zeros(4), (0, 1, 0, 1))
    with pytest.raises(ValueError, match="extent"):
        interpolate_grid(np.eye(3)[:, :2], np.zeros(3), (1, 0, 0, 1))


def test_mean_per_start_averages_over_seeds_and_extent_is_square():
    idx, means = mean_per_start(np.array([1.0, 3.0, 5.0, 7.0]), np.array([1, 0, 1, 0]))
    np.testing.assert_array_equal(idx, [0, 1])
    np.testing.assert_allclose(means, [5.0, 3.0])
    x0, x1, y0, y1 = square_extent(np.array([[0.0, 0.0], [4.0, 1.0]]), margin=0.0)
    assert (x1 - x0) == pytest.approx(y1 - y0) == pytest.approx(4.0)


# --- records, summary, report ----------------------------------------------------------


def _fake_records(task, sets):
    """Two seeds per space; T2 solves everything, P only ID starts."""
    d = task.ood_distance(sets.inits)
    records = []
    for space, lam in (("P", None), ("T1", None), ("T2", 1.0)):
        for seed in (0, 1):
            good = np.ones(len(d)) if space == "T2" else (d == 0).astype(float)
            reward = -(1 - good) * 5 - 0.1 * seed
            result = RolloutResult(
                final_reward=reward,
                final_distance=-reward,
                initial_distance=np.full(len(d), 5.0),
                success=good > 0,
                progress=1 + reward / 5,
            )
            records += episode_records(result, sets, d, space=space, lam=lam, policy="mlp", seed=seed)
    return records


def test_records_hold_the_documented_keys_and_summary_is_across_seeds():
    task = RingTask()
    sets = make_eval_sets(task, 4, 6, seed=0)
    records = _fake_records(task, sets)
    assert len(records) == 3 * 2 * 10
    assert all(tuple(r) == EPISODE_KEYS for r in records)
    json.dumps(records)  # JSON-ready as written into results.json
    assert variants(records) == [("P", None), ("T1", None), ("T2", 1.0)]
    rows = {r["label"]: r for r in summary(records)}
    assert rows["T2"]["ood"]["success"]["mean"] == 1.0
    assert rows["P"]["ood"]["success"]["mean"] == 0.0
    # Seed means -0.0 and -0.1 on ID: mean -0.05, sample std 0.0707.
    assert rows["P"]["id"]["final_reward"]["mean"] == pytest.approx(-0.05)
    assert rows["P"]["id"]["final_reward"]["std"] == pytest.approx(np.std([0.0, -0.1], ddof=1))
    assert rows["P"]["id"]["episodes_per_seed"] == 4 and rows["P"]["ood"]["episodes_per_seed"] == 6


def test_write_report_makes_figures_and_markdown(tmp_path):
    task = RingTask()
    sets = make_eval_sets(task, 4, 6, seed=0)
    records = _fake_records(task, sets)
    # A λ ablation adds a T2 variant and its figure.
    d = task.ood_distance(sets.inits)
    for seed in (0, 1):
        r = np.full(len(d), -2.0)
        res = RolloutResult(r, -r, np.full(len(d), 5.0), np.zeros(len(d), bool), 1 + r / 5)
        records += episode_records(res, sets, d, space="T2", lam=0.5, policy="mlp", seed=seed)
    results = {
        "config": {"policy": "mlp", "env": task.name, "profile": "default", "epochs": 1, "demos": 2},
        "command": "python train.py --env fake-ring",
        "summary": summary(records),
        "eval_sets": {"n_id": 4, "n_ood": 6, "seed": 0, "file": "eval_sets.npz"},
        "timings": {"train": 1.0},
        "versions": {"numpy": np.__version__},
    }
    results["config"].update(
        demo_seed=0, eval_seed=0, eval_id=4, eval_ood=6, n_ood_bins=3, train={"policy": {"type": "mlp"}}
    )
    results["episodes"] = records
    figures = write_report(tmp_path, results, task)
    assert figures == {"binned": "binned.png", "heatmaps": "heatmaps.png", "lambda_ablation": "lambda_ablation.png"}
    for name in figures.values():
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = (tmp_path / "report.md").read_text()
    for needle in (
        "python train.py --env fake-ring",
        "mean over 2 training seed",
        "![binned](binned.png)",
        "| T2 λ=0.5 |",
        "| T2 λ=1 |",
        "not a best case",
    ):
        assert needle in report
    assert not list(tmp_path.glob(".*tmp"))  # atomic writes leave no temp files


def test_one_seed_summary_has_null_std_and_says_so():
    from pst.eval.report import summary_markdown

    task = RingTask()
    sets = make_eval_sets(task, 4, 6, seed=0)
    records = [r for r in _fake_records(task, sets) if r["seed"] == 0]
    rows = summary(records)
    stds = [row[split][m]["std"] for row in rows for split in ("id", "ood") for m in ("final_reward", "success")]
    assert stds and all(s is None for s in stds)
    json.dumps(rows, allow_nan=False)  # strict JSON
    assert "(1 seed)" in summary_markdown(rows)


def test_summary_shows_rewards_in_metres_to_three_significant_digits():
    from pst.eval.report import summary_markdown

    def row(id_reward: float, ood_reward: float) -> dict:
        stat = {"mean": 0.5, "std": 0.1}
        return {
            "label": "P",
            "seeds": [0, 1],
            "id": {"final_reward": {"mean": id_reward, "std": 0.0064}, "success": stat, "progress": stat},
            "ood": {"final_reward": {"mean": ood_reward, "std": 0.0203}, "success": stat, "progress": stat},
        }

    assert "| -0.060 ± 0.006 | -0.336 ± 0.020 |" in summary_markdown([row(-0.0604, -0.3360)])
    assert "| -39.54 ± 0.01 | -317.25 ± 0.02 |" in summary_markdown([row(-39.54, -317.25)])


def test_summary_with_a_split_not_evaluated_says_n_a():
    from pst.eval.report import summary_markdown

    stat, missing = {"mean": 0.5, "std": 0.1}, {"mean": None, "std": None}
    row = {
        "label": "P",
        "seeds": [0, 1],
        "id": {"final_reward": {"mean": -0.0604, "std": 0.0064}, "success": stat, "progress": stat},
        "ood": {"final_reward": missing, "success": missing, "progress": missing},
    }
    assert "| -0.0604 ± 0.0064 | n/a |" in summary_markdown([row])  # 3 digits of 0.0604
