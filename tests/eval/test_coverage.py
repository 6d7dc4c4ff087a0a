"""Coverage of evaluation states by demonstrations (pst.eval.coverage, `pst coverage`): the
uncovered share on toy data where it is known analytically, the per-bin and per-split means,
and the command's output and refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pst.cli import main
from pst.data.episode import Episode
from pst.eval.coverage import EvalStates, coverage, space_coverage, standardiser
from pst.eval.sets import EvalSets
from pst.transforms import ProblemSpace
from pst.transforms.observation import Observation

from tests.run.test_job import ReachEnv, ReachTask

H = 1.0
"""Spacing of the demonstrated grid."""
N_EPISODES = 10
L = 99.0
"""The grid's last point: 0, H, ..., L."""


def line_obs(x: np.ndarray) -> Observation:
    """EE at the origin, the block at (x, 0) with angle 0, the goal at the origin."""
    n = len(x)
    block = np.zeros((n, 1, 3))
    block[:, 0, 0] = x
    return Observation(np.zeros((n, 3)), block, np.zeros((n, 1, 2)), np.zeros((n, 0)))


def grid_episodes() -> list[Episode]:
    """Episode e holds the grid points e, e + 10, e + 20, ... (times H): the grid is their union,
    and every point's neighbours at ±H belong to other episodes, so to other folds (e mod 5)."""
    out = []
    for e in range(N_EPISODES):
        x = np.arange(e, L / H + 1, N_EPISODES) * H
        out.append(Episode(line_obs(x), np.zeros((len(x), 2)), np.zeros(len(x)), np.zeros(3), True))
    return out


def space(kind: str, lam: float | None = None) -> ProblemSpace:
    return ProblemSpace(kind, 2, "translation", "absolute", ("block",), ("goal",), lam=lam)


def actions(episodes, sp):
    from pst.data.windows import make_dataset

    y = make_dataset(episodes, sp).y
    return y.reshape(len(y), -1)


def test_uncovered_share_is_the_known_share_beyond_one_grid_step():
    eps = grid_episodes()
    t1 = space("T1")
    # The block is the only moving feature: the held-out nearest neighbour of every grid point
    # is one spacing away, so the radius is H in standardised units (H / std of the grid).
    std = np.arange(0, L + 1, H).std()
    # Start 0: two states just beyond the grid's end, 0.5 H (covered) and 1.5 H (not): share 1/2.
    # Start 1: one state inside the grid, 0.3 H off a point: covered. Start 2: 5 H beyond: not.
    x = np.array([L + 0.5 * H, L + 1.5 * H, 40.3 * H, L + 5 * H])
    states = EvalStates(line_obs(x), np.array([0, 0, 1, 2]), "expert")
    cov = space_coverage(eps, t1, states, 3, "T1", actions(eps, t1))
    assert cov.radius == pytest.approx(H / std)
    np.testing.assert_allclose(cov.distance, np.array([0.5, 1.5, 0.3, 5.0]) * H / std, atol=1e-9)
    assert cov.per_start.tolist() == [0.5, 0.0, 1.0]


def test_t2_projects_far_states_onto_demonstrated_ones():
    eps = grid_episodes()
    far = EvalStates(line_obs(np.array([10 * L, 3 * L, 50.2 * H])), np.arange(3), "initial")
    t1 = space("T1")
    y = actions(eps, t1)
    # T1: the two far states lie beyond the grid, the third inside it.
    assert space_coverage(eps, t1, far, 3, "T1", y).per_start.tolist() == [1.0, 1.0, 0.0]
    # T2 at λ = 60 H: every grid point beyond 60 H is moved onto the ball, and so is every far
    # state: all three are covered.
    assert space_coverage(eps, space("T2", 60 * H), far, 3, "T2", y).per_start.tolist() == [0.0, 0.0, 0.0]


def test_standardiser_is_the_normalizers_standard_rule():
    from pst.policies.normalizer import Normalizer

    x = np.random.default_rng(0).normal(size=(500, 4)) * [1.0, 30.0, 1e-6, 2.0] + [0, 5, 7, -1]
    norm = Normalizer.fit(x, "standard")
    expected = x * norm.scale.double().numpy() + norm.offset.double().numpy()
    np.testing.assert_allclose(standardiser(x)(x), expected, rtol=1e-5, atol=1e-5)


class ExpertReachTask(ReachTask):
    """The toy reach task with an expert that starts from given initial states."""

    def expert_episodes(self, inits, seed):
        env = ReachEnv(inits)
        obs, steps = env.reset(), []
        for _ in range(self.spec.horizon):
            action = obs.entities[:, 0, :2].copy()
            steps.append((obs, action))
            obs, _, _ = env.step(action)
        return [
            Episode(
                Observation.stack([o[i] for o, _ in steps]),
                np.stack([a[i] for _, a in steps]),
                np.zeros(self.spec.horizon),
                inits[i],
                True,
            )
            for i in range(len(inits))
        ]


@pytest.mark.parametrize("states", ["initial", "expert"])
def test_report_means_per_bin_and_split_and_labels(states):
    task = ExpertReachTask()
    episodes = task.collect_demos(20, 0)
    sets = EvalSets(task.name, 1, task.sample_initial_states("id", 6, 1), task.sample_initial_states("ood", 30, 2))
    variants = [("P", None), ("T1", None), ("T2", 5.0), ("T2", 40.0)]
    report = coverage(task, episodes, variants, sets, states=states, n_ood_bins=3)
    assert [c.label for c in report.spaces] == ["P", "T1", "T2-lam5", "T2-lam40"]
    n = len(sets.inits)
    assert report.n_states == (n if states == "initial" else n * task.spec.horizon)
    d = report.to_dict()
    bins = np.searchsorted(report.edges, task.ood_distance(sets.inits), side="left").clip(0, 3)
    for c in report.spaces:
        assert c.per_start.shape == (n,) and ((0 <= c.per_start) & (c.per_start <= 1)).all()
        assert d["uncovered"][c.label] == pytest.approx(c.per_start[6:].mean())
        assert d["uncovered_id"][c.label] == pytest.approx(c.per_start[:6].mean())
        for b, value in enumerate(d["bins"]["uncovered"][c.label]):
            assert value == (pytest.approx(c.per_start[bins == b].mean()) if (bins == b).any() else None)
    assert d["bins"]["starts"][0] == 6 and sum(d["bins"]["starts"]) == n
    # The farthest OOD starts leave the demonstrated range of P and T1.
    assert d["uncovered"]["P"] > d["uncovered_id"]["P"] and d["uncovered"]["T1"] > d["uncovered_id"]["T1"]
    # One λ alone is labelled T2.
    assert coverage(task, episodes, [("T2", 5.0)], sets).spaces[0].label == "T2"


def test_too_few_demonstrations_and_no_spaces_are_refused():
    task = ExpertReachTask()
    sets = EvalSets(task.name, 1, task.sample_initial_states("id", 2, 1), task.sample_initial_states("ood", 2, 2))
    with pytest.raises(ValueError, match="episodes: need at least 5"):
        coverage(task, task.collect_demos(3, 0), [("T1", None)], sets)
    with pytest.raises(ValueError, match="spaces"):
        coverage(task, task.collect_demos(6, 0), [], sets)
    with pytest.raises(ValueError, match="episodes"):
        coverage(task, [], [("T1", None)], sets)
    with pytest.raises(ValueError, match="states"):
        coverage(task, task.collect_demos(6, 0), [("T1", None)], sets, states="final")


# --- pst coverage --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def pusht_data(tmp_path_factory):
    """20 PushT demonstrations and 4 ID + 8 OOD evaluation starts."""
    from pst.eval.sets import make_eval_sets
    from pst.tasks import get_task

    root = tmp_path_factory.mktemp("pusht")
    assert main(["collect", "--env", "rust-pusht", "--demos", "20", "--out", str(root / "d.mcap")]) == 0
    make_eval_sets(get_task("rust-pusht"), 4, 8, 5).save(root / "eval_sets.npz")
    return root / "d.mcap", root / "eval_sets.npz"


def test_pst_coverage_json_and_figure(pusht_data, tmp_path, capsys):
    data, sets = pusht_data
    capsys.readouterr()
    figure = tmp_path / "cov.png"
    argv = ["coverage", str(data), "--eval-sets", str(sets), "--lam", "auto,150", "--json", "--plot", str(figure)]
    assert main(argv) == 0
    payload = json.loads(capsys.readouterr().out)
    auto = payload["auto_lam"]
    labels = ["P", "T1"] + [f"T2-lam{lam:g}" for lam in sorted({auto, 150.0})]
    assert list(payload["uncovered"]) == labels
    assert all(0 <= v <= 1 for v in payload["uncovered"].values())
    assert payload["n_id"] == 4 and payload["n_ood"] == 8 and payload["states"] == "expert"
    assert payload["n_states"] > 12  # the expert's states, not only the initial ones
    # The expert's states have actions: each space's action gap, P's the largest (it predicts
    # OOD actions from far, unrelated demonstrations).
    gaps = payload["action_gap"]
    assert list(gaps) == labels and all(v > 0 for v in gaps.values()) and max(gaps, key=gaps.get) == "P"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["coverage", str(data), "--eval-sets", str(sets), "--spaces", "P,T1"]) == 0
    assert "action gap ID / OOD" in capsys.readouterr().out

    assert main(["coverage", str(data), "--eval-sets", str(sets), "--spaces", "T1", "--states", "initial"]) == 0
    out = capsys.readouterr().out
    assert "4 ID + 8 OOD starts" in out and "12 initial states" in out and "action gap" not in out
    assert out.splitlines()[2].split()[0] == "T1"

    # Without --lam, T2 is at the auto λ, as in train.py's default profile.
    assert (
        main(["coverage", str(data), "--eval-sets", str(sets), "--spaces", "T2", "--states", "initial", "--json"]) == 0
    )
    payload = json.loads(capsys.readouterr().out)
    assert list(payload["uncovered"]) == ["T2"] and payload["auto_lam"] == auto


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--spaces", "P,T3"], "--spaces"),
        (["--lam", "0"], "--lam"),
        (["--lam", "auto,auto"], "--lam"),
        (["--bins", "0"], "--bins"),
        (["--states", "final"], "--states"),
    ],
)
def test_pst_coverage_refuses_bad_arguments(pusht_data, capsys, extra, match):
    data, sets = pusht_data
    argv = ["coverage", str(data), "--eval-sets", str(sets), *extra]
    try:
        status = main(argv)
    except SystemExit as exit_:
        status = exit_.code
    assert status == 2
    assert match in capsys.readouterr().err


def test_pst_coverage_refuses_a_dataset_of_an_unknown_task(tmp_path, capsys):
    from pst.data.dataset import write_dataset

    task = ReachTask()
    path = write_dataset(
        tmp_path / "toy.mcap",
        task.collect_demos(6, 0),
        layout=task.layout,
        task=task.name,
        params={},
        seed=0,
        source="scripted expert",
    )
    assert main(["coverage", str(path)]) == 2
    assert "not of a task pst knows" in capsys.readouterr().err


def reaching_episodes() -> list[Episode]:
    """`grid_episodes` whose demonstrator commands the block's position: the action is the state."""
    return [
        Episode(e.obs, np.stack([e.obs.entities[:, 0, 0], np.zeros(len(e))], axis=1), e.rewards, e.init, True)
        for e in grid_episodes()
    ]


def test_the_action_gap_is_zero_on_the_demonstrations_and_grows_with_what_a_space_loses():
    from pst.eval.coverage import action_gap

    eps = reaching_episodes()
    spread = np.concatenate([e.actions for e in eps]).std(axis=0)[0]
    # The demonstrations themselves, each step its own nearest neighbour: no gap in P or T1.
    for kind in ("P", "T1"):
        np.testing.assert_allclose(action_gap(eps, space(kind), eps, k=1), 0.0, atol=1e-12)
    # T2 at λ = 10 H merges every state beyond 10 H: their predicted action is some merged
    # step's, not their own, so the episodes holding them have a gap.
    assert (action_gap(eps, space("T2", 10 * H), eps, k=1) > 0.1).all()
    # Beyond the grid (an expert at 2 L) the nearest demonstrated step is the grid's end: the
    # predicted command falls L short, in units of the demonstrated actions' spread.
    far = [Episode(line_obs(np.array([2 * L])), np.array([[2 * L, 0.0]]), np.zeros(1), np.zeros(3), True)]
    assert action_gap(eps, space("T1"), far, k=1)[0] == pytest.approx(L / spread)
    # Averaging neighbours: at k = 3 an inner step's prediction is its own action (its
    # neighbours at ±H average to it).
    inner = [Episode(line_obs(np.array([40.0])), np.array([[40.0, 0.0]]), np.zeros(1), np.zeros(3), True)]
    assert action_gap(eps, space("T1"), inner, k=3)[0] == pytest.approx(0.0, abs=1e-9)


def test_the_action_gap_refuses_what_it_cannot_measure():
    from pst.eval.coverage import action_gap

    eps = reaching_episodes()
    with pytest.raises(ValueError, match="history = chunk = 1, got 2"):
        action_gap(eps, ProblemSpace("T1", 2, "translation", "absolute", ("block",), ("goal",), history=2), eps)
    with pytest.raises(ValueError, match="expert: no expert episodes"):
        action_gap(eps, space("T1"), [])
    with pytest.raises(ValueError, match="k: expected at least 1"):
        action_gap(eps, space("T1"), eps, k=0)
