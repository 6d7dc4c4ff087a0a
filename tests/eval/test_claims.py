"""The paper's claims on synthetic runs: Welch's interval, the verdict rules, which comparisons
each claim makes, and `not measured` where the runs are missing."""

from __future__ import annotations

import numpy as np
import pytest
from pst.eval.claims import check_claims
from pst.eval.experiments import group_experiments
from pst.eval.verdicts import REGIONS, compare, decide, rule_rows, welch_interval

from tests.run.test_job import ReachTask

N_ID, N_OOD = 2, 3


def _results(policy: str, space: str, lam: float | None, rewards: dict[int, tuple[float, float]]) -> dict:
    """A results.json payload of one space: per seed, every ID start at `rewards[seed][0]`, every
    OOD start at `[1]` (the toy task's δ is 10)."""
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
    with pytest.raises(ValueError, match="neither side varies"):
        welch_interval(np.ones(3), np.zeros(2))


B = np.array([0.0, 0.1, 0.2])
HALF = welch_interval(B, B)[2]
"""Half the width of the interval of `B + d` against `B`, whatever `d`."""
EPS = 1e-6


def _interval_with(end: str, at: float) -> np.ndarray:
    """Per-seed values whose interval against `B` has its `end` (`lo` or `hi`) at `at`."""
    return B + (at + HALF if end == "lo" else at - HALF)


# Each kind's boundaries (δ = 1), each crossed by each end of the interval from either side,
# with the verdict the rule of SWEEPS.md gives there.
BOUNDARY_CASES = [
    # at least: A − B > −δ
    ("at least", "lo", -1 + EPS, "holds"),
    ("at least", "lo", -1 - EPS, "inconclusive"),
    ("at least", "hi", -1 + EPS, "inconclusive"),
    ("at least", "hi", -1 - EPS, "does not hold"),
    # similar: −δ < A − B < δ (the interval is 2·HALF wide, under 2δ: it can lie inside)
    ("similar", "lo", -1 + EPS, "holds"),
    ("similar", "lo", -1 - EPS, "inconclusive"),
    ("similar", "hi", 1 - EPS, "holds"),
    ("similar", "hi", 1 + EPS, "inconclusive"),
    ("similar", "hi", -1 - EPS, "does not hold"),
    ("similar", "hi", -1 + EPS, "inconclusive"),
    ("similar", "lo", 1 + EPS, "does not hold"),
    ("similar", "lo", 1 - EPS, "inconclusive"),
    # better: A − B > δ
    ("better", "lo", 1 + EPS, "holds"),
    ("better", "lo", 1 - EPS, "inconclusive"),
    ("better", "hi", 1 - EPS, "does not hold"),
    ("better", "hi", 1 + EPS, "inconclusive"),
    # worse: A − B < −δ
    ("worse", "hi", -1 - EPS, "holds"),
    ("worse", "hi", -1 + EPS, "inconclusive"),
    ("worse", "lo", -1 + EPS, "does not hold"),
    ("worse", "lo", -1 - EPS, "inconclusive"),
]


@pytest.mark.parametrize("kind, end, at, verdict", BOUNDARY_CASES)
def test_verdicts_change_exactly_at_the_documented_boundaries(kind, end, at, verdict):
    assert HALF < 1.0  # the similar cases need an interval narrower than 2δ
    c = compare("x", "y", kind, _interval_with(end, at), B, margin=1.0)
    assert (c.lo if end == "lo" else c.hi) == pytest.approx(at, abs=1e-9)
    assert c.verdict == verdict


def test_every_boundary_of_every_kind_is_tested():
    crossed = {(kind, round(at)) for kind, _, at, _ in BOUNDARY_CASES}
    bounds = {(kind, b) for kind, region in REGIONS.items() for b in region if np.isfinite(b)}
    assert crossed == bounds


def test_the_strict_verdict_is_the_interval_alone():
    # A − B in [0.5, 0.5 + 2·HALF]: above 0, below δ = 1.
    better = compare("x", "y", "better", _interval_with("lo", 0.5), B, margin=1.0)
    assert (better.strict, better.verdict) == ("holds", "does not hold")
    assert better.at(0.25) == "holds" and better.at(None) == "not measured"
    # δ = 0 leaves similarity nothing to hold in: it can only be refuted.
    similar = compare("x", "y", "similar", _interval_with("lo", -0.1), B, margin=1.0)
    assert (similar.strict, similar.verdict) == ("inconclusive", "holds")
    assert compare("x", "y", "similar", _interval_with("lo", 0.1), B, margin=1.0).strict == "does not hold"


def test_the_documented_rule_is_the_one_applied():
    # rule_rows writes the table of SWEEPS.md and report.md; check its words against decide.
    for kind, _, _, holds, fails in rule_rows():
        for lo, hi in [(-3.0, -2.0), (-2.0, -0.5), (-0.5, 0.5), (0.5, 2.0), (2.0, 3.0), (-3.0, 3.0)]:
            env = {"lo": lo, "hi": hi, "δ": 1.0}
            holds_, fails_ = (eval(text.replace("−", "-"), {}, env) for text in (holds, fails))
            expected = "holds" if holds_ else "does not hold" if fails_ else "inconclusive"
            assert decide(kind, lo, hi, 1.0) == expected, (kind, lo, hi)


def test_no_spread_on_either_side_is_inconclusive_not_certain():
    same = compare("x", "y", "better", np.full(3, 5.0), np.full(3, 1.0), margin=1.0)
    assert (same.strict, same.verdict, same.lo) == ("inconclusive", "inconclusive", None)
    assert "no spread" in same.note and same.diff == 4.0
    # One side varying is an interval (Welch's degrees of freedom come from that side).
    assert compare("x", "y", "better", np.array([5.0, 5.1, 4.9]), np.full(3, 1.0), 1.0).verdict == "holds"


def test_fewer_than_two_seeds_or_no_run_is_not_measured():
    a, b = np.array([1.0, 2.0]), np.array([0.0, 0.5])
    assert compare("x", "y", "better", a[:1], b, 1.0).verdict == "not measured"
    assert compare("x", "y", "better", None, b, 1.0).note == "no data"
    assert compare("x", "y", "better", a + 5, b, 1.0).verdict == "holds"


def test_each_claim_compares_what_it_says():
    # MLP: P bad everywhere; T1 good ID, bad OOD; T2 at the main λ (15, the task's and the
    # paper's) good everywhere; a small λ (5) bad ID; a large λ (100) as T1. DP: better than
    # the MLP ID. The toy task's δ is 10.
    mlp = [
        _results("mlp", "P", None, _seeds([-60, -62, -61], [-90, -92, -91])),
        _results("mlp", "T1", None, _seeds([-10, -11, -12], [-80, -82, -81])),
        _results("mlp", "T2", 15.0, _seeds([-10, -12, -11], [-30, -32, -31])),
        _results("mlp", "T2", 5.0, _seeds([-40, -42, -41], [-50, -52, -51])),
        _results("mlp", "T2", 100.0, _seeds([-10, -11, -12], [-80, -82, -81])),
    ]
    dp = [_results("diffusion", "T1", None, _seeds([5, 4, 4.5], [-70, -71, -72]))]
    runs = [(f"run{i}", r) for i, r in enumerate(mlp + dp)]
    experiments = group_experiments(runs, {"toy-reach": ReachTask()})
    assert [(e.policy, e.main_lam) for e in experiments] == [("mlp", 15.0), ("diffusion", None)]
    claims = {c.key: c for c in check_claims(experiments)}
    verdicts = {k: c.verdict for k, c in claims.items()}
    assert verdicts == {
        "id-similar": "does not hold",  # P is 50 below T1 and T2
        "degrades": "holds",
        "t1-vs-p": "holds",  # T1 10 above P OOD: not worse
        "t2-vs-t1": "holds",
        "t2-vs-p": "holds",
        "dp-vs-mlp": "holds",  # in T1, the one space both ran: 15.5 above, more than δ
        "dp-heatmap": "not measured",  # the DP ran no P or T2
        "real-t2-best": "not measured",  # not aloha-pusht
        "real-t1-below-p": "not measured",
        "small-lam": "holds",
        "large-lam-t1": "holds",
        "large-lam-ood": "not measured",  # the paper's claim for the DP, which ablated no λ
    }
    (dp_vs_mlp,) = claims["dp-vs-mlp"].comparisons
    assert dp_vs_mlp.what == "DP − MLP in T1, ID" and dp_vs_mlp.diff == pytest.approx(4.5 + 11)
    assert [c.what for c in claims["small-lam"].comparisons] == ["T2 λ=5 − T2 λ=15, ID"]
    assert [c.what for c in claims["large-lam-t1"].comparisons] == ["T2 λ=100 − T1, OOD"]
    assert {c.margin for c in claims["t2-vs-t1"].comparisons} == {10.0}
    # Without the DP and the ablation, those claims are not measured; the others still are.
    only = group_experiments(runs[:2], {"toy-reach": ReachTask()})
    verdicts = {c.key: c.verdict for c in check_claims(only)}
    assert verdicts["dp-vs-mlp"] == verdicts["small-lam"] == verdicts["t2-vs-t1"] == "not measured"
    assert verdicts["id-similar"] == "does not hold"


def test_the_lambda_claims_compare_against_the_papers_lambda_not_the_smallest_run():
    # The DP on PushT ran T2 at the paper's λ (here 15) and at the auto λ (40, the main one):
    # 15 is no "too small" λ, and 40 is the large one against 15; the MLP's small λ is below 15.
    auto = _results("diffusion", "T2", 40.0, _seeds([-10, -11, -12], [-60, -61, -62]))
    auto["config"]["auto_lam"] = 40.0
    runs = [
        ("p", _results("diffusion", "P", None, _seeds([-10, -12, -11], [-90, -92, -91]))),
        ("paper", _results("diffusion", "T2", 15.0, _seeds([-10, -12, -11], [-20, -22, -21]))),
        ("auto", auto),
    ]
    (experiment,) = group_experiments(runs, {"toy-reach": ReachTask()})
    claims = {c.key: c for c in check_claims([experiment])}
    assert claims["small-lam"].comparisons == ()
    assert [c.what for c in claims["large-lam-ood"].comparisons] == ["T2 λ=40 − T2 λ=15, OOD", "T2 λ=40 − T2 λ=15, ID"]
    assert claims["large-lam-ood"].verdict == "holds"  # 40 below 15 OOD by 40, ID the same
    (heatmap,) = claims["dp-heatmap"].comparisons
    assert heatmap.what.startswith("T2 λ=40 − P, share of OOD starts solved") and heatmap.margin == 0.1


def test_the_margin_is_the_tasks_own():
    import dataclasses

    task = ReachTask()
    task.spec = dataclasses.replace(task.spec, margin=1.0)
    runs = [
        ("p", _results("mlp", "P", None, _seeds([5.0, 5.2, 5.1], [2.0, 2.2, 2.1]))),
        ("t1", _results("mlp", "T1", None, _seeds([5.5, 5.7, 5.6], [2.5, 2.7, 2.6]))),
    ]
    (experiment,) = group_experiments(runs, {"toy-reach": task})
    claim = {c.key: c for c in check_claims([experiment])}["id-similar"]
    # P is 0.5 below T1: within δ = 1, similar.
    assert claim.verdict == "holds" and [c.margin for c in claim.comparisons] == pytest.approx([1.0])
    with pytest.raises(ValueError, match="margin"):
        dataclasses.replace(task.spec, margin=0.0)
    # A task pst no longer has gives no δ: the strict verdicts stand, the practical are not measured.
    (unknown,) = group_experiments(runs, {})
    (c,) = {c.key: c for c in check_claims([unknown])}["id-similar"].comparisons
    assert (c.margin, c.strict, c.verdict) == (None, "does not hold", "not measured")


@pytest.mark.parametrize(
    "name, margin",
    [("rust-pusht", 2.0), ("metaworld-pickplace", 0.007), ("metaworld-assembly", 1.0), ("aloha-pusht", 0.003)],
)
def test_each_tasks_margin_is_a_tenth_of_what_it_calls_success(name, margin):
    # PushT: 20 px success distance; PickPlace: 7 cm radius; Assembly: a reward of 10 on success;
    # aloha-pusht: 3 cm.
    from pst.tasks import get_task

    assert get_task(name).spec.margin == pytest.approx(margin)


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


# The two verdict sets: the paper's claims at the paper's settings, and pst's extension.


def _on(env: str, payload: dict, profile: str = "default") -> dict:
    payload["config"] = {**payload["config"], "env": env, "profile": profile}
    return payload


def _solved(payload: dict, shares: dict[int, tuple[float, float]]) -> dict:
    """`payload` with each seed's ID and OOD starts solved in the given shares (of N_ID, N_OOD)."""
    for r in payload["episodes"]:
        share = shares[r["seed"]][r["split"] == "ood"]
        index = r["start"] - (N_ID if r["split"] == "ood" else 0)
        r["success"] = index < round(share * (N_OOD if r["split"] == "ood" else N_ID))
    return payload


def test_the_paper_set_compares_t2_at_the_papers_lambda_and_pst_at_the_auto_one():
    from pst.eval.claims import PAPER, PST

    auto = _results("mlp", "T2", 40.0, _seeds([-10, -11, -12], [-20, -21, -22]))
    auto["config"]["auto_lam"] = 40.0
    runs = [
        ("p", _results("mlp", "P", None, _seeds([-10, -12, -11], [-90, -92, -91]))),
        ("t1", _results("mlp", "T1", None, _seeds([-10, -12, -11], [-60, -62, -61]))),
        ("t2-15", _results("mlp", "T2", 15.0, _seeds([-10, -12, -11], [-80, -81, -82]))),
        ("t2-auto", auto),
    ]
    experiments = group_experiments(runs, {"toy-reach": ReachTask()})
    at_paper = {c.key: c for c in check_claims(experiments, PAPER)}
    at_pst = {c.key: c for c in check_claims(experiments, PST)}
    assert [c.what for c in at_paper["t2-vs-t1"].comparisons] == ["T2 λ=15 − T1, OOD"]
    assert [c.what for c in at_pst["t2-vs-t1"].comparisons] == ["T2 λ=40 − T1, OOD"]
    # T2 at the paper's 15 is 20 below T1 OOD, at the auto 40 it is 40 above: the sign turns.
    assert (at_paper["t2-vs-t1"].verdict, at_pst["t2-vs-t1"].verdict) == ("does not hold", "holds")
    # Without a T2 at the paper's λ, the paper set's T2 comparisons are not measured, not replaced.
    no_paper_lam = group_experiments([runs[0], runs[1], runs[3]], {"toy-reach": ReachTask()})
    assert {c.key: c for c in check_claims(no_paper_lam, PAPER)}["t2-vs-p"].verdict == "not measured"


def test_an_existential_claim_holds_where_one_task_of_three_shows_it():
    from pst.eval.claims import PAPER, PST

    runs = []
    # T1 above P OOD on one task; below it by far on the other two.
    for env, t1_ood in (("task-a", -50.0), ("task-b", -150.0), ("task-c", -150.0)):
        runs += [
            (f"{env}-p", _on(env, _results("mlp", "P", None, _seeds([-10, -12, -11], [-100, -102, -101])))),
            (f"{env}-t1", _on(env, _results("mlp", "T1", None, _seeds([-10, -12, -11], [t1_ood, t1_ood - 1, t1_ood - 2])))),
        ]  # fmt: skip
    tasks = {env: ReachTask() for env in ("task-a", "task-b", "task-c")}
    experiments = group_experiments(runs, tasks)
    paper, pst = (next(c for c in check_claims(experiments, s) if c.key == "t1-vs-p") for s in (PAPER, PST))
    assert [c.verdict for c in paper.comparisons] == ["holds", "does not hold", "does not hold"]
    assert (paper.quantifier, paper.verdict) == ("some", "holds")
    assert (pst.quantifier, pst.verdict) == ("every", "does not hold")
    # Where no task shows it, the existential claim does not hold either.
    none = group_experiments(runs[2:], tasks)
    assert next(c for c in check_claims(none, PAPER) if c.key == "t1-vs-p").verdict == "does not hold"


def test_a_pusht_only_claim_is_tested_on_pusht_alone_in_the_paper_set():
    from pst.eval.claims import PAPER, PST, PUSHT_TASK

    # The DP's T2 solves most starts on PushT (6 seeds: 2 ID and 3 OOD starts each); on another
    # task T2 solves fewer than P.
    most = {s: (1.0, 1.0) for s in range(6)} | {4: (0.5, 1.0), 5: (1.0, 2 / 3)}
    few = {s: (0.0, 0.0) for s in range(6)} | {4: (0.5, 0.0), 5: (0.0, 1 / 3)}
    rewards = _seeds([-1, -2, -3, -2, -1, -3], [-5, -6, -7, -6, -5, -7])
    runs = []
    for env, t2, p in ((PUSHT_TASK, most, few), ("task-b", few, most)):
        runs += [
            (f"{env}-p", _on(env, _solved(_results("diffusion", "P", None, rewards), p))),
            (f"{env}-t2", _on(env, _solved(_results("diffusion", "T2", 15.0, rewards), t2))),
        ]
    experiments = group_experiments(runs, {PUSHT_TASK: ReachTask(), "task-b": ReachTask()})
    paper = {c.key: c for c in check_claims(experiments, PAPER)}["dp-heatmap"]
    pst = {c.key: c for c in check_claims(experiments, PST)}["dp-heatmap"]
    # The paper's: on PushT, more than half of the ID and of the OOD starts solved by T2.
    assert [c.where for c in paper.comparisons] == [f"{PUSHT_TASK} · DP"] * 2
    assert [c.against for c in paper.comparisons] == [0.5, 0.5] and paper.strict == "holds"
    # pst's: T2 − P on every task, which task-b refutes.
    assert {c.where for c in pst.comparisons} == {f"{PUSHT_TASK} · DP", "task-b · DP"}
    assert pst.strict == "does not hold"


def test_the_paper_set_takes_the_paper_profile_runs_where_they_are_complete():
    from pst.eval.claims import PAPER, PST, set_experiments

    def space_runs(profile: str, ood: float, spaces=("P", "T1", "T2")) -> list:
        lams = {"P": None, "T1": None, "T2": 15.0}
        return [
            (f"{profile}-{s}", _on("toy-reach", _results("mlp", s, lams[s], _seeds([-10, -12, -11], [ood, ood - 1, ood - 2])), profile))
            for s in spaces
        ]  # fmt: skip

    default = space_runs("default", -50.0)
    tasks = {"toy-reach": ReachTask()}
    complete = group_experiments(default + space_runs("paper", -40.0), tasks)
    assert [e.profile for e in set_experiments(complete, PST)] == ["default"]  # the figure's: the first of two alike
    assert [e.profile for e in set_experiments(complete, PAPER)] == ["paper"]
    # A paper-profile experiment without T2 at the paper's λ does not replace the default one.
    partial = group_experiments(default + space_runs("paper", -40.0, ("P", "T1")), tasks)
    assert [e.profile for e in set_experiments(partial, PAPER)] == ["default"]


def test_one_sample_comparisons_are_scipys_t_interval():
    from scipy import stats

    a = np.array([0.6, 0.7, 0.9])
    c = compare("x", "y", "better", a, 0.5, margin=0.1)
    ci = stats.ttest_1samp(a, 0.5).confidence_interval(0.95)
    assert c.against == 0.5 and c.b.size == 0
    assert (c.diff, c.lo, c.hi) == pytest.approx((a.mean() - 0.5, ci.low - 0.5, ci.high - 0.5))


@pytest.mark.parametrize("kind, end, at, verdict", BOUNDARY_CASES)
def test_the_p_values_give_the_intervals_verdicts(kind, end, at, verdict):
    # p-values of the two conclusions reproduce `decide` at every boundary (so Holm adjusts the
    # same tests the interval makes).
    c = compare("x", "y", kind, _interval_with(end, at), B, margin=1.0)
    inside, outside = c.p_values(1.0)
    alpha = 0.025
    assert ("holds" if inside < alpha else "does not hold" if outside < alpha else "inconclusive") == verdict


def test_holm_keeps_a_lone_verdict_and_tightens_a_family():
    from pst.eval.verdicts import holm

    # An interval whose low end is just above δ: holds alone; in a family of 20 such, Holm needs
    # every p under 0.025 / 20 and the marginal ones fall to inconclusive.
    marginal = compare("x", "y", "better", _interval_with("lo", 1.0 + 1e-3), B, margin=1.0)
    (alone,) = holm([marginal])
    assert (alone.verdict, alone.holm) == ("holds", "holds")
    sure = compare("x", "y", "better", B + 50.0, B, margin=1.0)
    family = holm([marginal] * 19 + [sure])
    assert [c.holm for c in family] == ["inconclusive"] * 19 + ["holds"]
    # Comparisons without an interval keep their verdict and stay out of the family.
    missing = compare("x", "y", "better", None, B, margin=1.0)
    assert holm([missing, marginal])[0].holm == "not measured" and holm([missing, marginal])[1].holm == "holds"


def test_seeds_to_decide_is_where_the_interval_first_decides():
    from scipy import stats

    a, b = np.array([3.0, 5.0, 1.0]), np.array([0.0, 1.0, 2.0])  # diff 2, δ 1: inconclusive at 3 seeds
    c = compare("x", "y", "better", a, b, margin=1.0)
    assert c.verdict == "inconclusive"
    n = c.seeds_to_decide()
    assert n is not None and n > 3

    def decided(k: int) -> bool:
        se = np.sqrt((a.var(ddof=1) + b.var(ddof=1)) / k)
        df = (a.var(ddof=1) + b.var(ddof=1)) ** 2 / ((a.var(ddof=1) ** 2 + b.var(ddof=1) ** 2) / (k - 1))
        return 2.0 - stats.t.ppf(0.975, df) * se > 1.0

    assert decided(n) and not decided(n - 1)
    assert compare("x", "y", "better", B + 50.0, B, margin=1.0).seeds_to_decide() == 3  # decided already
    # A difference on the boundary never decides.
    assert compare("x", "y", "better", B + 1.0, B, margin=1.0).seeds_to_decide() is None


def test_each_claim_is_also_checked_on_a_second_draw_of_starts():
    from pst.eval.claims import PAPER

    def draw(eval_seed: int, t2_ood: float) -> list:
        out = []
        for space, lam, ood in (("T1", None, -60.0), ("T2", 15.0, t2_ood)):
            payload = _results("mlp", space, lam, _seeds([-10, -12, -11], [ood, ood - 1, ood - 2]))
            payload["config"]["eval_seed"] = eval_seed
            for r in payload["episodes"]:
                r["init"] = [r["init"][0] + eval_seed, 0.0, 0.0]  # other starts
            out.append((f"{space}-{eval_seed}", payload))
        return out

    tasks = {"toy-reach": ReachTask()}
    # T2 20 above T1 OOD on the first draw, 30 below on the second.
    both = group_experiments(draw(1000, -40.0) + draw(3000, -90.0), tasks)
    claim = {c.key: c for c in check_claims(both, PAPER)}["t2-vs-t1"]
    assert (claim.verdict, claim.second_draw) == ("holds", "does not hold")
    assert [c.where for c in claim.comparisons] == ["toy-reach · MLP"]  # the first draw's, not both
    one = group_experiments(draw(1000, -40.0), tasks)
    assert {c.key: c for c in check_claims(one, PAPER)}["t2-vs-t1"].second_draw == "not measured"
