"""The statistics of a claim's comparisons: intervals across seeds, the verdict rule, Holm's adjustment.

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
in the reward's unit: `pst.eval.claims.margin_of`). A claim (`pst.eval.claims`) holds where all of
its measured comparisons hold (where any does, for an existential claim), does not hold where any
does not (where all do not), and is `not measured` where its data (a space, a policy class, a λ
ablation, two seeds) is absent: never guessed.

Many comparisons make a family: `holm` adjusts each one's verdict so that the chance of any wrong
conclusion in the family stays under 5% (Holm's step-down over the p-values of the conclusions
the intervals point to, `Comparison.p_values`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

Kind = Literal["at least", "similar", "better", "worse"]
Verdict = Literal["holds", "does not hold", "inconclusive", "not measured"]
Quantifier = Literal["every", "some"]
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
    """One test of a claim: `a` against `b` (per-seed values) or against a fixed value, with its
    interval and verdicts.

    Attributes:
        where: the experiment (task · policy) compared in.
        what: `A − B` in words, e.g. `T2 − T1, OOD`.
        kind: the relation claimed between A and B.
        a, b: per-seed means of the compared metric; empty where not measured (`b` also where B
            is `against`).
        margin: the practical δ, in the metric's unit; None where the task (and so δ) is unknown.
        diff, lo, hi: `mean(a) − B` and its 95% interval (Welch's; Student's one-sample t where
            B is `against`); None where not measured (lo, hi also where neither side varies).
        strict: the verdict at δ = 0.
        verdict: the verdict at `margin`.
        note: why a comparison is not measured or inconclusive without an interval.
        against: B where it is a fixed value (e.g. half of the starts), not a group of seeds.
        holm_strict, holm: the verdicts at δ = 0 and at `margin` under Holm's adjustment over the
            comparisons of the verdict set (`holm`); None until adjusted.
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
    against: float | None = None
    holm_strict: Verdict | None = None
    holm: Verdict | None = None

    def at(self, margin: float | None) -> Verdict:
        """The verdict at another margin (the same interval)."""
        if self.lo is None or self.hi is None:
            return self.strict
        return "not measured" if margin is None else decide(self.kind, self.lo, self.hi, margin)

    def p_values(self, margin: float) -> tuple[float, float]:
        """One-sided p-values of the two conclusions at `margin`: `(inside, outside)` the kind's
        region. `inside < (1 − LEVEL) / 2` exactly where the interval lies inside the region
        (holds), `outside < (1 − LEVEL) / 2` where it lies wholly outside (does not hold)."""
        from scipy import stats

        if self.lo is None or self.diff is None:
            raise ValueError(f"{self.what}: no interval, so no p-value")
        diff, se, df = self.diff, *_standard_error(self.a, self.b if self.against is None else self.against)
        low, high = region(self.kind, margin)
        inside = [stats.t.sf((diff - low) / se, df)] * math.isfinite(low)
        inside += [stats.t.sf((high - diff) / se, df)] * math.isfinite(high)
        outside = [stats.t.sf((low - diff) / se, df)] * math.isfinite(low)
        outside += [stats.t.sf((diff - high) / se, df)] * math.isfinite(high)
        return float(max(inside)), float(min(outside))

    def seeds_to_decide(self, limit: int = 64) -> int | None:
        """The seeds per side (the fixed side of an `against` comparison aside) at which the
        interval at δ, at the observed means and spreads, would hold or not hold: the current
        count where it is decided already; None where it would take more than `limit` (or the
        difference sits on a boundary, or there is no interval or no δ)."""
        if self.lo is None or self.diff is None or self.margin is None:
            return None
        if self.verdict != "inconclusive":
            return min(self.a.size, self.b.size) if self.against is None else self.a.size
        from scipy import stats

        sa = self.a.std(ddof=1)
        sb = 0.0 if self.against is not None else self.b.std(ddof=1)
        start = self.a.size if self.against is not None else min(self.a.size, self.b.size)
        for n in range(start + 1, limit + 1):
            se, df = _welch(sa**2, n, None if self.against is not None else sb**2, n)
            half = float(stats.t.ppf(0.5 + LEVEL / 2, df)) * se
            if decide(self.kind, self.diff - half, self.diff + half, self.margin) != "inconclusive":
                return n
        return None


def _welch(var_a: float, n_a: int, var_b: float | None, n_b: int) -> tuple[float, float]:
    """The standard error of a difference of means of groups with sample variances `var_a`,
    `var_b` and sizes `n_a`, `n_b`, and its Welch–Satterthwaite degrees of freedom; `var_b` None:
    B is a fixed value (`n_a − 1` degrees of freedom)."""
    va = var_a / n_a
    if var_b is None:
        return math.sqrt(va), float(n_a - 1)
    vb = var_b / n_b
    if va + vb == 0.0:
        return 0.0, math.nan  # no spread: no interval (the callers refuse it)
    return math.sqrt(va + vb), (va + vb) ** 2 / (va**2 / (n_a - 1) + vb**2 / (n_b - 1))


def _standard_error(a: np.ndarray, b: np.ndarray | float) -> tuple[float, float]:
    """`_welch` of the per-seed values `a` against `b` (a group, or a fixed value)."""
    a = np.asarray(a, dtype=np.float64)
    if isinstance(b, float):
        return _welch(float(a.var(ddof=1)), a.size, None, 0)
    b = np.asarray(b, dtype=np.float64)
    return _welch(float(a.var(ddof=1)), a.size, float(b.var(ddof=1)), b.size)


def welch_interval(a: np.ndarray, b: np.ndarray | float, level: float = LEVEL) -> tuple[float, float, float]:
    """`mean(a) − mean(b)` and its Welch t confidence interval at `level` (Student's one-sample
    interval where `b` is a fixed value); two values per side at least, and a spread on one side
    at least (else the interval is undefined: ValueError)."""
    from scipy import stats

    a = np.asarray(a, dtype=np.float64)
    fixed = isinstance(b, float)
    b_size = 2 if fixed else np.size(b)
    if a.size < 2 or b_size < 2:
        raise ValueError(f"a, b: need at least 2 values per side, got {a.size} and {b_size}")
    diff = float(a.mean() - (b if fixed else np.mean(b)))
    se, df = _standard_error(a, b)
    if se == 0.0:
        raise ValueError("a, b: neither side varies; the interval is undefined")
    half = float(stats.t.ppf(0.5 + level / 2, df)) * se
    return diff, diff - half, diff + half


def compare(
    where: str, what: str, kind: Kind, a: np.ndarray | None, b: np.ndarray | float | None, margin: float | None
) -> Comparison:
    """A comparison of per-seed values `a` and `b` (or `a` against a fixed value `b`); None or
    fewer than 2 values: not measured; no spread on either side: inconclusive (equal seeds do not
    make a difference certain)."""
    empty = np.zeros(0)
    missing: Verdict = "not measured"
    against = float(b) if isinstance(b, (int, float)) else None
    if a is None or b is None:
        return Comparison(where, what, kind, empty, empty, margin, None, None, None, missing, missing, "no data")
    a = np.asarray(a, dtype=np.float64)
    b = empty if against is not None else np.asarray(b, dtype=np.float64)
    if a.size < 2 or (against is None and b.size < 2):
        note = f"{min(a.size, b.size) if against is None else a.size} seed(s); needs 2 per side"
        return Comparison(where, what, kind, a, b, margin, None, None, None, missing, missing, note, against)
    if a.var() == 0.0 and (against is not None or b.var() == 0.0):
        note = "no spread across seeds on either side: no interval"
        diff = float(a.mean() - (b.mean() if against is None else against))
        return Comparison(
            where, what, kind, a, b, margin, diff, None, None, "inconclusive", "inconclusive", note, against
        )
    diff, lo, hi = welch_interval(a, b if against is None else against)
    practical: Verdict = "not measured" if margin is None else decide(kind, lo, hi, margin)
    note = "" if margin is not None else "no margin: pst has no such task"
    return Comparison(
        where, what, kind, a, b, margin, diff, lo, hi, decide(kind, lo, hi, 0.0), practical, note, against
    )


def holm(comparisons: Sequence[Comparison], level: float = LEVEL) -> list[Comparison]:
    """`comparisons` with their Holm-adjusted verdicts (`holm_strict`, `holm`): Holm's step-down
    over the family of every comparison with an interval (at δ: and a δ), each tested at the
    conclusion its interval points to (inside or outside the region, `Comparison.p_values`), so
    that the chance of any wrong conclusion in the family stays under `1 − level` (each is
    tested one-sided at `(1 − level) / 2`, as the unadjusted interval is). A comparison without an
    interval keeps its verdict."""
    alpha = (1 - level) / 2

    def adjusted(margin_of_: Callable[[Comparison], float | None]) -> dict[int, Verdict]:
        family = [(i, c, margin_of_(c)) for i, c in enumerate(comparisons) if c.lo is not None]
        tests = []
        for i, c, margin in family:
            if margin is None:
                continue
            inside, outside = c.p_values(margin)
            tests.append((min(inside, outside), i, "holds" if inside < outside else "does not hold"))
        out: dict[int, Verdict] = {i: "inconclusive" for i, _, margin in family if margin is not None}
        for rank, (p, i, conclusion) in enumerate(sorted(tests)):
            if p >= alpha / (len(tests) - rank):
                break
            out[i] = conclusion  # type: ignore[assignment]
        return out

    strict, practical = adjusted(lambda c: 0.0), adjusted(lambda c: c.margin)
    return [
        dataclasses.replace(
            c,
            holm_strict=strict.get(i, c.strict),
            holm=practical.get(i, c.verdict),
        )
        for i, c in enumerate(comparisons)
    ]


def aggregate(verdicts: Sequence[Verdict], quantifier: Quantifier = "every") -> Verdict:
    """A claim's verdict from its comparisons' (module docstring); `some` (the paper's "in
    certain cases"): holds where any holds, does not hold where every measured one does not."""
    measured = [v for v in verdicts if v != "not measured"]
    if not measured:
        return "not measured"
    if quantifier == "some":
        if "holds" in measured:
            return "holds"
        return "does not hold" if all(v == "does not hold" for v in measured) else "inconclusive"
    if "does not hold" in measured:
        return "does not hold"
    return "holds" if all(v == "holds" for v in measured) else "inconclusive"
