"""The paper's claims, each checked on pst's runs with a confidence interval across seeds.

A comparison is a difference of means, `A − B`, between two groups of per-seed values (each
training seed's mean, over its episodes of the compared starts, of the final reward, or of the
metric the claim is about). Its 95% confidence interval `[lo, hi]` is Welch's t interval
(unequal variances, Welch–Satterthwaite degrees of freedom); the groups are independent
trainings, so no pairing is assumed. It needs two seeds on each side, else the comparison is
`not measured`; where neither side varies across seeds the interval is undefined and the
comparison `inconclusive`. A bootstrap was not used: with 3 to 8 seeds per group its intervals
are too narrow (a resample of 3 values has at most 10 distinct means).

**The rule.** Each kind of claim is a region of `A − B` at a margin `δ` (`REGIONS`):

    at least   A ≥ B   A − B > −δ        (A not worse than B by more than δ)
    similar    A ≈ B   −δ < A − B < δ    (within δ of each other)
    better     A > B   A − B > δ         (A better by more than δ)
    worse      A < B   A − B < −δ        (A worse by more than δ)

A comparison **holds** where its interval lies inside the region, **does not hold** where it
lies wholly outside, and is **inconclusive** where it straddles a boundary (the seeds cannot
tell). Every verdict is given twice: at `δ = 0` (the interval alone; *similar* can then only
fail) and at the task's practical margin `TaskSpec.margin` (10% of what the task calls success,
in the reward's unit: `margin_of`). A claim holds where all of its measured comparisons hold,
does not hold where any does not, and is `not measured` where its data (a space, a policy
class, a λ ablation, two seeds) is absent: never guessed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from pst.eval.experiments import Experiment
from pst.eval.records import REAL_WORLD_TASK

Kind = Literal["at least", "similar", "better", "worse"]
Verdict = Literal["holds", "does not hold", "inconclusive", "not measured"]
VERDICTS: tuple[Verdict, ...] = ("holds", "does not hold", "inconclusive", "not measured")
LEVEL = 0.95

REGIONS: dict[Kind, tuple[float, float]] = {
    "at least": (-1.0, math.inf),
    "similar": (-1.0, 1.0),
    "better": (1.0, math.inf),
    "worse": (-math.inf, -1.0),
}
"""Each kind's region of `A − B`: the open interval between its bounds, in units of δ."""

CLAIMED: dict[Kind, str] = {"at least": "A ≥ B", "similar": "A ≈ B", "better": "A > B", "worse": "A < B"}

SHARE_MARGIN = 0.1
"""δ of a comparison of shares of starts (the DP heat map's): 10 percentage points, 10% of a
share's whole range as the tasks' δ is 10% of what they call success."""


def region(kind: Kind, margin: float) -> tuple[float, float]:
    """The open interval of `A − B` in which `kind` holds at margin `margin` (`REGIONS`)."""
    low, high = REGIONS[kind]
    return (low * margin if math.isfinite(low) else low, high * margin if math.isfinite(high) else high)


def decide(kind: Kind, lo: float, hi: float, margin: float) -> Verdict:
    """The verdict of an interval `[lo, hi]` of `A − B` on a claim of `kind` at `margin`: holds
    inside the region, does not hold wholly outside it, inconclusive across a boundary."""
    low, high = region(kind, margin)
    if low < lo and hi < high:
        return "holds"
    if hi < low or lo > high:
        return "does not hold"
    return "inconclusive"


def _bound(multiple: float) -> str:
    return {-1.0: "−δ", 1.0: "δ"}[multiple]


def rule_rows() -> list[tuple[Kind, str, str, str, str]]:
    """Per kind: the claim, its region, when it holds and when it does not, in words, written
    from `REGIONS` (so the prose of SWEEPS.md and report.md is the rule `decide` applies)."""
    rows: list[tuple[Kind, str, str, str, str]] = []
    for kind, (low, high) in REGIONS.items():
        lows, highs = ([_bound(low)] if math.isfinite(low) else []), ([_bound(high)] if math.isfinite(high) else [])
        inside = [f"{b} < A − B" for b in lows] + [f"A − B < {b}" for b in highs]
        holds = [f"lo > {b}" for b in lows] + [f"hi < {b}" for b in highs]
        fails = [f"hi < {b}" for b in lows] + [f"lo > {b}" for b in highs]
        rows.append((kind, CLAIMED[kind], " and ".join(inside), " and ".join(holds), " or ".join(fails)))
    return rows


def rule_text() -> str:
    """The rule as a Markdown table (`rule_rows`)."""
    lines = ["| kind | claim | region of A − B | holds if | does not hold if |", "|---|---|---|---|---|"]
    lines += ["| " + " | ".join(row) + " |" for row in rule_rows()]
    return "\n".join(lines)


@dataclass(frozen=True)
class Comparison:
    """One test of a claim: `a` against `b` (per-seed values), with its interval and verdicts.

    Attributes:
        where: the experiment (task · policy) compared in.
        what: `A − B` in words, e.g. `T2 − T1, OOD`.
        kind: the relation claimed between A and B.
        a, b: per-seed means of the compared metric; empty where not measured.
        margin: the practical δ, in the metric's unit; None where the task (and so δ) is unknown.
        diff, lo, hi: `mean(a) − mean(b)` and its 95% Welch interval; None where not measured
            (lo, hi also where neither side varies).
        strict: the verdict at δ = 0.
        verdict: the verdict at `margin`.
        note: why a comparison is not measured or inconclusive without an interval.
    """

    where: str
    what: str
    kind: Kind
    a: np.ndarray
    b: np.ndarray
    margin: float | None
    diff: float | None
    lo: float | None
    hi: float | None
    strict: Verdict
    verdict: Verdict
    note: str = ""

    def at(self, margin: float | None) -> Verdict:
        """The verdict at another margin (the same interval)."""
        if self.lo is None or self.hi is None:
            return self.strict
        return "not measured" if margin is None else decide(self.kind, self.lo, self.hi, margin)


def welch_interval(a: np.ndarray, b: np.ndarray, level: float = LEVEL) -> tuple[float, float, float]:
    """`mean(a) − mean(b)` and its Welch t confidence interval at `level`; two values per side at
    least, and a spread on one side at least (else the interval is undefined: ValueError)."""
    from scipy import stats

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.size < 2 or b.size < 2:
        raise ValueError(f"a, b: need at least 2 values per side, got {a.size} and {b.size}")
    diff = float(a.mean() - b.mean())
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = float(np.sqrt(va + vb))
    if se == 0.0:
        raise ValueError("a, b: neither side varies; the interval is undefined")
    df = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))
    half = float(stats.t.ppf(0.5 + level / 2, df)) * se
    return diff, diff - half, diff + half


def compare(
    where: str, what: str, kind: Kind, a: np.ndarray | None, b: np.ndarray | None, margin: float | None
) -> Comparison:
    """A comparison of per-seed values `a` and `b`; None or fewer than 2 values: not measured;
    no spread on either side: inconclusive (equal seeds do not make a difference certain)."""
    empty = np.zeros(0)
    missing: Verdict = "not measured"
    if a is None or b is None:
        return Comparison(where, what, kind, empty, empty, margin, None, None, None, missing, missing, "no data")
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.size < 2 or b.size < 2:
        note = f"{min(a.size, b.size)} seed(s); needs 2 per side"
        return Comparison(where, what, kind, a, b, margin, None, None, None, missing, missing, note)
    if a.var() == 0.0 and b.var() == 0.0:
        note = "no spread across seeds on either side: no interval"
        diff = float(a.mean() - b.mean())
        return Comparison(where, what, kind, a, b, margin, diff, None, None, "inconclusive", "inconclusive", note)
    diff, lo, hi = welch_interval(a, b)
    practical: Verdict = "not measured" if margin is None else decide(kind, lo, hi, margin)
    note = "" if margin is not None else "no margin: pst has no such task"
    return Comparison(where, what, kind, a, b, margin, diff, lo, hi, decide(kind, lo, hi, 0.0), practical, note)


def aggregate(verdicts: Sequence[Verdict]) -> Verdict:
    """A claim's verdict from its comparisons' (module docstring)."""
    measured = [v for v in verdicts if v != "not measured"]
    if not measured:
        return "not measured"
    if "does not hold" in measured:
        return "does not hold"
    return "holds" if all(v == "holds" for v in measured) else "inconclusive"


@dataclass(frozen=True)
class Claim:
    """A claim of the paper and its comparisons on pst's runs.

    Attributes:
        key: a short name (`t2-vs-t1`).
        text: the claim, as the paper makes it (its section in brackets).
        comparisons: every comparison made; none where nothing could be measured.
        scope: what the comparisons need, said when there are none.
    """

    key: str
    text: str
    comparisons: tuple[Comparison, ...]
    scope: str

    @property
    def verdict(self) -> Verdict:
        """At each comparison's practical margin."""
        return aggregate([c.verdict for c in self.comparisons])

    @property
    def strict(self) -> Verdict:
        """At δ = 0."""
        return aggregate([c.strict for c in self.comparisons])


def margin_of(exp: Experiment) -> float | None:
    """The practical δ of `exp`'s task (`TaskSpec.margin`, in the reward's unit); None where pst
    has no such task any more."""
    return None if exp.task is None else exp.task.spec.margin


def _spaces(exp: Experiment) -> dict[str, float | None]:
    """P, T1 and T2 (at the experiment's main λ) where present: space to λ."""
    present = {(r["space"], r["lam"]) for r in exp.records}
    out: dict[str, float | None] = {}
    for space in ("P", "T1"):
        if (space, None) in present:
            out[space] = None
    if exp.main_lam is not None and ("T2", exp.main_lam) in present:
        out["T2"] = exp.main_lam
    return out


def _label(space: str, lam: float | None) -> str:
    return space if lam is None else f"{space} λ={lam:g}"


def _pairs(
    exp: Experiment, kind: Kind, split: str, pairs: Sequence[tuple[str, float | None, str, float | None]]
) -> list[Comparison]:
    return [
        compare(
            exp.label,
            f"{_label(sa, la)} − {_label(sb, lb)}, {split.upper()}",
            kind,
            exp.per_seed(sa, la, split),
            exp.per_seed(sb, lb, split),
            margin_of(exp),
        )
        for sa, la, sb, lb in pairs
    ]


def _id_similar(exp: Experiment) -> list[Comparison]:
    s = _spaces(exp)
    names = list(s)
    pairs = [(a, s[a], b, s[b]) for i, a in enumerate(names) for b in names[i + 1 :]]
    return _pairs(exp, "similar", "id", pairs)


def _degrades(exp: Experiment) -> list[Comparison]:
    return [
        compare(
            exp.label,
            f"{_label(space, lam)}: farthest OOD bin − ID",
            "worse",
            exp.per_seed_bin(space, lam, -1),
            exp.per_seed(space, lam, "id"),
            margin_of(exp),
        )
        for space, lam in _spaces(exp).items()
    ]


def _at_least(a: str, b: str) -> Callable[[Experiment], list[Comparison]]:
    def comparisons(exp: Experiment) -> list[Comparison]:
        s = _spaces(exp)
        return _pairs(exp, "at least", "ood", [(a, s[a], b, s[b])]) if a in s and b in s else []

    return comparisons


def reference_lam(exp: Experiment) -> float | None:
    """The λ the ablation claims compare against: the paper's (the task's own), around which its
    ablation varies λ, where T2 ran at it; else the experiment's main λ."""
    paper = exp.task.spec.default_lam if exp.task is not None else None
    return paper if paper in exp.lams else exp.main_lam


def _small_lam(exp: Experiment) -> list[Comparison]:
    ref = reference_lam(exp)
    below = [lam for lam in exp.lams if ref is not None and lam < ref]
    return _pairs(exp, "worse", "id", [("T2", below[0], "T2", ref)]) if below else []


def _large_lam_t1(exp: Experiment) -> list[Comparison]:
    """T2 at its largest λ above every chosen one (the main and the paper's: λ growing towards
    ∞) against T1."""
    chosen = [lam for lam in (exp.main_lam, reference_lam(exp)) if lam is not None]
    above = [lam for lam in exp.lams if chosen and lam > max(chosen)]
    if not above or "T1" not in _spaces(exp):
        return []
    return _pairs(exp, "similar", "ood", [("T2", above[-1], "T1", None)])


def _large_lam_ood(exp: Experiment) -> list[Comparison]:
    """The DP's T2 at its largest λ above the reference against T2 at the reference (for the
    DP on PushT: its ablation's 500 px against the paper's 150)."""
    ref = reference_lam(exp)
    above = [lam for lam in exp.lams if ref is not None and lam > ref]
    if not above or exp.policy != "diffusion":
        return []
    pair = [("T2", above[-1], "T2", ref)]
    return _pairs(exp, "worse", "ood", pair) + _pairs(exp, "similar", "id", pair)


def _dp_heatmap(exp: Experiment) -> list[Comparison]:
    """The share of OOD starts a DP solves (the task's success at the last step), T2 − P."""
    s = _spaces(exp)
    if exp.policy != "diffusion" or "T2" not in s or "P" not in s:
        return []
    return [
        compare(
            exp.label,
            f"{_label('T2', s['T2'])} − P, share of OOD starts solved",
            "better",
            exp.per_seed("T2", s["T2"], "ood", "success"),
            exp.per_seed("P", None, "ood", "success"),
            SHARE_MARGIN,
        )
    ]


def _moved(exp: Experiment, space: str, lam: float | None) -> np.ndarray | None:
    """Each seed's distance moved towards the goal, its ID and OOD means weighted equally (the
    paper's 15 + 15 real-world rollouts)."""
    id_, ood = exp.per_seed(space, lam, "id", "distance_moved"), exp.per_seed(space, lam, "ood", "distance_moved")
    return None if id_ is None or ood is None else (id_ + ood) / 2


def _real(pairs: Sequence[tuple[str, str, Kind]]) -> Callable[[Experiment], list[Comparison]]:
    def comparisons(exp: Experiment) -> list[Comparison]:
        s = _spaces(exp)
        if exp.env != REAL_WORLD_TASK or exp.policy != "diffusion":
            return []
        return [
            compare(
                exp.label,
                f"{_label(a, s[a])} − {_label(b, s[b])}, distance moved towards the goal (ID + OOD)",
                kind,
                _moved(exp, a, s[a]),
                _moved(exp, b, s[b]),
                margin_of(exp),
            )
            for a, b, kind in pairs
            if a in s and b in s
        ]

    return comparisons


def _dp_better(experiments: Sequence[Experiment]) -> list[Comparison]:
    """DP − MLP in distribution, per space, where both classes ran on the same data and starts."""
    out = []
    for mlp in (e for e in experiments if e.policy == "mlp" and e.in_figure):
        for dp in (e for e in experiments if e.policy == "diffusion" and e.in_figure and e.data_key == mlp.data_key):
            s_mlp, s_dp = _spaces(mlp), _spaces(dp)
            for space in (x for x in s_dp if x in s_mlp):
                out.append(
                    compare(
                        dp.data_label,
                        f"DP − MLP in {space}, ID",
                        "better",
                        dp.per_seed(space, s_dp[space], "id"),
                        mlp.per_seed(space, s_mlp[space], "id"),
                        margin_of(mlp),
                    )
                )
    return out


PER_EXPERIMENT: tuple[tuple[str, str, Callable[[Experiment], list[Comparison]], str], ...] = (
    (
        "id-similar",
        "For both policy types, the in-distribution performance is similar in all three problem spaces "
        "(Main Results)",
        _id_similar,
        "two of P, T1, T2",
    ),
    (
        "degrades",
        "All problem spaces lose performance from in-distribution to the farthest OOD bin (Main Results)",
        _degrades,
        "any space",
    ),
    (
        "t1-vs-p",
        "T1 is able to aid OOD generalisation in certain cases: at least as good as P out of distribution "
        "(Main Results)",
        _at_least("T1", "P"),
        "P and T1",
    ),
    (
        "t2-vs-t1",
        "T2 performs at least as well as T1 out of distribution, on every task (Main Results)",
        _at_least("T2", "T1"),
        "T1 and T2",
    ),
    (
        "t2-vs-p",
        "T2 performs at least as well as the baseline P out of distribution, on every task (Main Results)",
        _at_least("T2", "P"),
        "P and T2",
    ),
    (
        "dp-heatmap",
        "With the Diffusion Policy, T2 achieves high reward for most initial states, OOD as well: more OOD "
        "starts solved than in P (Main Results, PushT heat map)",
        _dp_heatmap,
        "the DP in P and T2",
    ),
    (
        "real-t2-best",
        "On the real robot (here aloha-pusht, DP), T2 moves the T farthest towards the goal of the three "
        "spaces (Real-World Evaluation)",
        _real([("T2", "P", "better"), ("T2", "T1", "better")]),
        "the DP on aloha-pusht in P, T1 and T2",
    ),
    (
        "real-t1-below-p",
        "On the real robot (here aloha-pusht, DP), T1 moves the T less far towards the goal than P "
        "(Real-World Evaluation)",
        _real([("T1", "P", "worse")]),
        "the DP on aloha-pusht in P and T1",
    ),
    (
        "small-lam",
        "A too small λ hurts in-distribution performance, for both policy classes (Ablations)",
        _small_lam,
        "T2 at a λ below the paper's (a λ ablation)",
    ),
    (
        "large-lam-t1",
        "As λ grows, T2 loses its effect and matches T1 (Ablations)",
        _large_lam_t1,
        "T1 and T2 at a λ above the main and the paper's (a λ ablation)",
    ),
    (
        "large-lam-ood",
        "For the Diffusion Policy, a large λ lowers OOD performance while the in-distribution performance "
        "stays (Ablations)",
        _large_lam_ood,
        "the DP's T2 at a λ above the paper's (a λ ablation)",
    ),
)


def check_claims(experiments: Sequence[Experiment]) -> list[Claim]:
    """Every claim of the paper on `experiments`; per-experiment claims use the experiments of the
    statistics figure (`Experiment.in_figure`), T2 at each one's main λ."""
    shown = [e for e in experiments if e.in_figure]
    claims = [
        Claim(key, text, tuple(c for e in shown for c in fn(e)), scope) for key, text, fn, scope in PER_EXPERIMENT
    ]
    dp = Claim(
        "dp-vs-mlp",
        "The Diffusion Policy learns the task better than the MLP, already in distribution (Main Results)",
        tuple(_dp_better(experiments)),
        "both policy classes on the same task, data and starts",
    )
    return [*claims[:5], dp, *claims[5:]]
