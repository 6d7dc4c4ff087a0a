"""The paper's claims on synthetic runs: Welch's interval, the verdict rules, which comparisons
each claim makes, and `not measured` where the runs are missing."""

from __future__ import annotations

import numpy as np
import pytest
from pst.eval.claims import check_claims, compare, decide, welch_interval
from pst.eval.report import group_experiments
from test_pipeline import ReachTask

N_ID, N_OOD = 2, 3


def _results(policy: str, space: str, lam: float | None, rewards: dict[int, tuple[float, float]]) -> dict:
    """A results.json payload of one space: per seed, every ID start at `rewards[seed][0]`, every
    OOD start at `[1]` (initial distance 100 everywhere, so δ = 10)."""
    episodes = []
    for seed, (id_reward, ood_reward) in rewards.items():
        for start in range(N_ID + N_OOD):
            ood = start >= N_ID
            episodes.append(
                {
                    "space": space, "lam": lam, "policy": policy, "seed": seed, "split": "ood" if ood else "id",
                    "start": start, "init": [float(start), 0.0, 0.0],
                    "ood_distance": 0.5 * ood + 0.25 * (start - N_ID) * ood,
                    "final_reward": ood_reward if ood else id_reward, "final_distance": 0.0,
                    "initial_distance": 100.0, "success": False, "progress": 0.0,
                }
            )  # fmt: skip
    config = {
        "env": "toy-reach", "policy": policy, "profile": "default", "epochs": 2, "demos": 8, "demo_seed": 0,
        "eval_seed": 1000, "eval_id": N_ID, "eval_ood": N_OOD, "n_ood_bins": 2, "train": {"policy": policy},
    }  # fmt: skip
    return {"config": config, "episodes": episodes}


def _seeds(id_values, ood_values) -> dict[int, tuple[float, float]]:
    return dict(enumerate(zip(id_values, ood_values)))


def test_welch_interval_is_scipys():
    from scipy import stats

    a, b = np.array([1.0, 2.0, 4.0]), np.array([0.0, 0.5, 0.2, 0.1])
    diff, lo, hi = welch_interval(a, b)
    ci = stats.ttest_ind(a, b, equal_var=False).confidence_interval(0.95)
    assert diff == pytest.approx(a.mean() - b.mean()) and (lo, hi) == pytest.approx((ci.low, ci.high))
    assert welch_interval(np.ones(3), np.zeros(2)) == (1.0, 1.0, 1.0)  # no spread: a point


@pytest.mark.parametrize(
    "kind, lo, hi, verdict",
    [
        ("at least", -0.5, 3.0, "holds"),
        ("at least", -3.0, -1.5, "does not hold"),
        ("at least", -3.0, 1.0, "inconclusive"),
        ("similar", -0.5, 0.5, "holds"),
        ("similar", 1.5, 3.0, "does not hold"),
        ("similar", 0.5, 1.5, "inconclusive"),
        ("better", 0.1, 3.0, "holds"),
        ("better", -2.0, 0.5, "does not hold"),
        ("better", -2.0, 2.0, "inconclusive"),
        ("worse", -2.0, -0.1, "holds"),
        ("worse", -0.5, 2.0, "does not hold"),
    ],
)
def test_verdicts_follow_the_documented_rules(kind, lo, hi, verdict):
    assert decide(kind, lo, hi, margin=1.0) == verdict


def test_fewer_than_two_seeds_or_no_run_is_not_measured():
    a, b = np.array([1.0, 2.0]), np.array([0.0, 0.5])
    assert compare("x", "y", "better", a[:1], b, 1.0).verdict == "not measured"
    assert compare("x", "y", "better", None, b, 1.0).note == "no data"
    assert compare("x", "y", "better", a + 5, b, 1.0).verdict == "holds"


def test_each_claim_compares_what_it_says():
    # MLP: P bad everywhere; T1 good ID, bad OOD; T2 at the main λ (15, the task's) good
    # everywhere; a small λ (5) bad ID; a large λ (100) as T1. DP: better than the MLP ID.
    mlp = [
        _results("mlp", "P", None, _seeds([-60, -62, -61], [-90, -92, -91])),
        _results("mlp", "T1", None, _seeds([-10, -11, -12], [-80, -82, -81])),
        _results("mlp", "T2", 15.0, _seeds([-10, -12, -11], [-20, -22, -21])),
        _results("mlp", "T2", 5.0, _seeds([-40, -42, -41], [-50, -52, -51])),
        _results("mlp", "T2", 100.0, _seeds([-10, -11, -12], [-80, -82, -81])),
    ]
    dp = [_results("diffusion", "T1", None, _seeds([-1, -2, -1.5], [-70, -71, -72]))]
    runs = [(f"run{i}", r) for i, r in enumerate(mlp + dp)]
    experiments = group_experiments(runs, {"toy-reach": ReachTask()})
    assert [(e.policy, e.main_lam) for e in experiments] == [("mlp", 15.0), ("diffusion", None)]
    claims = {c.key: c for c in check_claims(experiments)}
    verdicts = {k: c.verdict for k, c in claims.items()}
    assert verdicts == {
        "id-similar": "does not hold",  # P is 50 below T1 and T2 (δ = 10)
        "degrades": "holds",
        "t2-vs-t1": "holds",
        "t2-vs-p": "holds",
        "dp-vs-mlp": "holds",  # in T1, the one space both ran
        "small-lam": "holds",
        "large-lam-t1": "holds",
        "large-lam-ood": "holds",
    }
    (dp_vs_mlp,) = claims["dp-vs-mlp"].comparisons
    assert dp_vs_mlp.what == "DP − MLP in T1, ID" and dp_vs_mlp.diff == pytest.approx(-1.5 + 11)
    assert [c.what for c in claims["small-lam"].comparisons] == ["T2 λ=5 − T2 λ=15, ID"]
    assert {c.margin for c in claims["t2-vs-t1"].comparisons} == {10.0}
    # Without the DP and the ablation, those claims are not measured; the others still are.
    only = group_experiments(runs[:2], {"toy-reach": ReachTask()})
    verdicts = {c.key: c.verdict for c in check_claims(only)}
    assert verdicts["dp-vs-mlp"] == verdicts["small-lam"] == verdicts["t2-vs-t1"] == "not measured"
    assert verdicts["id-similar"] == "does not hold"


def test_a_reward_that_is_not_a_distance_takes_its_margin_from_the_tasks_reward_span():
    import dataclasses

    # Assembly's reward is Meta-World's (0 to 10 on success), not minus a distance in metres:
    # its δ is a tenth of the span, whatever the starts' initial distances.
    task = ReachTask()
    task.spec = dataclasses.replace(task.spec, reward_span=10.0)
    runs = [
        ("p", _results("mlp", "P", None, _seeds([5.0, 5.2, 5.1], [2.0, 2.2, 2.1]))),
        ("t1", _results("mlp", "T1", None, _seeds([5.5, 5.7, 5.6], [2.5, 2.7, 2.6]))),
    ]
    (experiment,) = group_experiments(runs, {"toy-reach": task})
    assert experiment.margin("id") == experiment.margin("ood") == pytest.approx(1.0)
    claim = {c.key: c for c in check_claims([experiment])}["id-similar"]
    # P is 0.5 below T1: within δ = 1 (similar), where the initial distance's δ of 10 would hide
    # any difference and a metre-sized δ would call it different.
    assert claim.verdict == "holds" and [c.margin for c in claim.comparisons] == pytest.approx([1.0])
    with pytest.raises(ValueError, match="reward_span"):
        dataclasses.replace(task.spec, reward_span=0.0)


def test_a_sweep_runs_auto_lam_is_the_main_lam():
    # A sweep resolves `--lam auto` itself and records it as config.auto_lam (no lam_choice):
    # T2 at that λ is the main comparison, not the λ nearest the task's own (15).
    auto = _results("mlp", "T2", 40.0, _seeds([-10, -11, -12], [-20, -21, -22]))
    auto["config"]["auto_lam"] = 40.0
    runs = [
        ("p", _results("mlp", "P", None, _seeds([-60, -62, -61], [-90, -92, -91]))),
        ("t2-15", _results("mlp", "T2", 15.0, _seeds([-10, -12, -11], [-50, -52, -51]))),
        ("t2-auto", auto),
    ]
    (experiment,) = group_experiments(runs, {"toy-reach": ReachTask()})
    assert experiment.main_lam == 40.0
    (t2_vs_p,) = {c.key: c for c in check_claims([experiment])}["t2-vs-p"].comparisons
    assert t2_vs_p.what.startswith("T2 λ=40 − P")
