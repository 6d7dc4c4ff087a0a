"""The paper's claims, each checked on pst's runs with a confidence interval across seeds.

A comparison is a difference of mean final rewards, `A − B`, between two groups of per-seed
values (each training seed's mean over its episodes of the compared starts). Its 95% confidence
interval is Welch's t interval (unequal variances, Welch–Satterthwaite degrees of freedom); the
groups are independent trainings, so no pairing is assumed. It needs two seeds on each side,
else the comparison is `not measured`. A bootstrap was not used: with 3 to 8 seeds per group
its intervals are too narrow (a resample of 3 values has at most 10 distinct means).

Whether a comparison holds is decided from the interval `[lo, hi]` and a margin `δ` of
practical equality (`Experiment.margin`): a tenth of the mean initial distance of the compared
starts where the final reward is minus the final distance to the goal (`δ` is then the reward
gained by 10% of the way to the goal, in the task's own unit), else a tenth of the task's
`TaskSpec.reward_span` (Assembly's Meta-World reward: 10):

    at least   A ≥ B   holds if lo > −δ               does not hold if hi < −δ
    similar    A ≈ B   holds if −δ < lo and hi < δ    does not hold if lo > δ or hi < −δ
    better     A > B   holds if lo > 0                does not hold if hi < δ
    worse      A < B   holds if hi < 0                does not hold if lo > −δ

and `inconclusive` otherwise (the seeds cannot tell). A claim holds where all of its measured
comparisons hold, does not hold where any does not, and is `not measured` where its data (a
space, a policy class, a λ ablation, two seeds) is absent: never guessed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

if TYPE_CHECKING:
    from pst.eval.report import Experiment

Kind = Literal["at least", "similar", "better", "worse"]
Verdict = Literal["holds", "does not hold", "inconclusive", "not measured"]
LEVEL = 0.95
MARGIN = 0.1
"""δ as a share of the mean initial distance of the compared starts, or of the reward span."""


@dataclass(frozen=True)
class Comparison:
    """One test of a claim: `a` against `b` (per-seed values), with its interval and verdict.

    Attributes:
        where: the experiment (task · policy) compared in.
        what: `A − B` in words, e.g. `T2 − T1, OOD`.
        kind: the relation claimed between A and B.
        a, b: per-seed mean final rewards; empty where not measured.
        margin: δ, in the task's reward unit.
        diff, lo, hi: `mean(a) − mean(b)` and its 95% Welch interval; None where not measured.
        verdict: see the module docstring.
        note: why a comparison is not measured.
    """

    where: str
    what: str
    kind: Kind
    a: np.ndarray
    b: np.ndarray
    margin: float
    diff: float | None
    lo: float | None
    hi: float | None
    verdict: Verdict
    note: str = ""


def welch_interval(a: np.ndarray, b: np.ndarray, level: float = LEVEL) -> tuple[float, float, float]:
    """`mean(a) − mean(b)` and its Welch t confidence interval at `level`; two values per side at least."""
    from scipy import stats

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.size < 2 or b.size < 2:
        raise ValueError(f"a, b: need at least 2 values per side, got {a.size} and {b.size}")
    diff = float(a.mean() - b.mean())
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = float(np.sqrt(va + vb))
    if se == 0.0:
        return diff, diff, diff
    df = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))
    half = float(stats.t.ppf(0.5 + level / 2, df)) * se
    return diff, diff - half, diff + half


def decide(kind: Kind, lo: float, hi: float, margin: float) -> Verdict:
    """The verdict of a comparison from its interval (module docstring)."""
    rules: dict[Kind, tuple[bool, bool]] = {
        "at least": (lo > -margin, hi < -margin),
        "similar": (-margin < lo and hi < margin, lo > margin or hi < -margin),
        "better": (lo > 0, hi < margin),
        "worse": (hi < 0, lo > -margin),
    }
    holds, fails = rules[kind]
    return "holds" if holds else "does not hold" if fails else "inconclusive"


def compare(where: str, what: str, kind: Kind, a: np.ndarray | None, b: np.ndarray | None, margin: float) -> Comparison:
    """A comparison of per-seed values `a` and `b`; None or fewer than 2 values: not measured."""
    empty = np.zeros(0)
    if a is None or b is None:
        return Comparison(where, what, kind, empty, empty, margin, None, None, None, "not measured", "no data")
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.size < 2 or b.size < 2:
        note = f"{min(a.size, b.size)} seed(s); needs 2 per side"
        return Comparison(where, what, kind, a, b, margin, None, None, None, "not measured", note)
    diff, lo, hi = welch_interval(a, b)
    return Comparison(where, what, kind, a, b, margin, diff, lo, hi, decide(kind, lo, hi, margin))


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
        measured = [c.verdict for c in self.comparisons if c.verdict != "not measured"]
        if not measured:
            return "not measured"
        if "does not hold" in measured:
            return "does not hold"
        return "holds" if all(v == "holds" for v in measured) else "inconclusive"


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


def _lams(exp: Experiment) -> list[float]:
    return sorted({r["lam"] for r in exp.records if r["space"] == "T2"})


def _label(space: str, lam: float | None) -> str:
    return space if lam is None else f"{space} λ={lam:g}"


def _pairs(exp: Experiment, kind: Kind, split: str, pairs: Sequence[tuple[str, float | None, str, float | None]]):
    return [
        compare(
            exp.label,
            f"{_label(sa, la)} − {_label(sb, lb)}, {split.upper()}",
            kind,
            exp.per_seed(sa, la, split),
            exp.per_seed(sb, lb, split),
            exp.margin(split),
        )
        for sa, la, sb, lb in pairs
    ]


def _id_similar(exp: Experiment) -> list[Comparison]:
    s = _spaces(exp)
    if len(s) < 2:
        return []
    names = list(s)
    pairs = [(a, s[a], b, s[b]) for i, a in enumerate(names) for b in names[i + 1 :]]
    return _pairs(exp, "similar", "id", pairs)


def _degrades(exp: Experiment) -> list[Comparison]:
    out = []
    for space, lam in _spaces(exp).items():
        ood, id_ = exp.per_seed_bin(space, lam, -1), exp.per_seed(space, lam, "id")
        out.append(
            compare(exp.label, f"{_label(space, lam)}: farthest OOD bin − ID", "worse", ood, id_, exp.margin("id"))
        )
    return out


def _t2_at_least(other: str) -> Callable[[Experiment], list[Comparison]]:
    def comparisons(exp: Experiment) -> list[Comparison]:
        s = _spaces(exp)
        if "T2" not in s or other not in s:
            return []
        return _pairs(exp, "at least", "ood", [("T2", s["T2"], other, None)])

    return comparisons


def _small_lam(exp: Experiment) -> list[Comparison]:
    lams = _lams(exp)
    if exp.main_lam is None or not lams or lams[0] >= exp.main_lam:
        return []
    return _pairs(exp, "worse", "id", [("T2", lams[0], "T2", exp.main_lam)])


def _large_lam_t1(exp: Experiment) -> list[Comparison]:
    lams, s = _lams(exp), _spaces(exp)
    if exp.main_lam is None or not lams or lams[-1] <= exp.main_lam or "T1" not in s:
        return []
    return _pairs(exp, "similar", "ood", [("T2", lams[-1], "T1", None)])


def _large_lam_ood(exp: Experiment) -> list[Comparison]:
    lams = _lams(exp)
    if exp.main_lam is None or not lams or lams[-1] <= exp.main_lam:
        return []
    return _pairs(exp, "worse", "ood", [("T2", lams[-1], "T2", exp.main_lam)]) + _pairs(
        exp, "similar", "id", [("T2", lams[-1], "T2", exp.main_lam)]
    )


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
                        mlp.margin("id"),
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
        "t2-vs-t1",
        "T2 performs at least as well as T1 out of distribution, on every task (Main Results)",
        _t2_at_least("T1"),
        "T1 and T2",
    ),
    (
        "t2-vs-p",
        "T2 performs at least as well as the baseline P out of distribution, on every task (Main Results)",
        _t2_at_least("P"),
        "P and T2",
    ),
    (
        "small-lam",
        "A too small λ hurts in-distribution performance, for both policy classes (Ablations)",
        _small_lam,
        "T2 at a λ below the main one (a λ ablation)",
    ),
    (
        "large-lam-t1",
        "As λ grows, T2 loses its effect and matches T1 (Ablations)",
        _large_lam_t1,
        "T1 and T2 at a λ above the main one (a λ ablation)",
    ),
    (
        "large-lam-ood",
        "A large λ lowers OOD performance while the in-distribution performance stays (Ablations; the paper "
        "says it for the Diffusion Policy)",
        _large_lam_ood,
        "T2 at a λ above the main one (a λ ablation)",
    ),
)


def check_claims(experiments: Sequence[Experiment]) -> list[Claim]:
    """Every claim of the paper on `experiments`; per-experiment claims use the experiments of the
    statistics figure (`Experiment.in_figure`), T2 at each one's main λ."""
    shown = [e for e in experiments if e.in_figure]
    claims = [
        Claim(key, text, tuple(c for e in shown for c in fn(e)), scope) for key, text, fn, scope in PER_EXPERIMENT
    ]
    claims.insert(
        4,
        Claim(
            "dp-vs-mlp",
            "The Diffusion Policy learns the task better than the MLP, already in distribution (Main Results)",
            tuple(_dp_better(experiments)),
            "both policy classes on the same task, data and starts",
        ),
    )
    return claims


def _num(x: float | None) -> str:
    return "–" if x is None else f"{x:.3g}"


def _group(values: np.ndarray) -> str:
    if values.size == 0:
        return "–"
    std = f" ± {values.std(ddof=1):.3g}" if values.size > 1 else ""
    return f"{values.mean():.3g}{std} (n={values.size})"


def claims_markdown(claims: Sequence[Claim]) -> str:
    """The reproduction table: one line per claim with its verdict, then every comparison."""
    lines = [
        "| claim | verdict | comparisons: holds / does not hold / inconclusive / not measured |",
        "|---|---|---|",
    ]
    for c in claims:
        counts = [sum(x.verdict == v for x in c.comparisons) for v in ("holds", "does not hold", "inconclusive")]
        missing = sum(x.verdict == "not measured" for x in c.comparisons)
        detail = " / ".join(map(str, [*counts, missing])) if c.comparisons else f"none: needs {c.scope}"
        lines.append(f"| {c.text} | **{c.verdict}** | {detail} |")
    lines += [
        "",
        "| claim | where | A − B | A | B | A − B [95% CI] | δ | verdict |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in claims:
        for x in c.comparisons:
            ci = "–" if x.diff is None else f"{x.diff:.3g} [{x.lo:.3g}, {x.hi:.3g}]"
            verdict = x.verdict + (f" ({x.note})" if x.note else "")
            lines.append(
                f"| {c.key} | {x.where} | {x.what} ({x.kind}) | {_group(x.a)} | {_group(x.b)} | {ci} | "
                f"{_num(x.margin)} | {verdict} |"
            )
    return "\n".join(lines)


def claims_json(claims: Sequence[Claim]) -> list[dict]:
    """The claims as JSON-ready records (report's claims.json)."""

    def floats(v: np.ndarray) -> list[float]:
        return [float(x) for x in v]

    return [
        {
            "key": c.key,
            "text": c.text,
            "verdict": c.verdict,
            "comparisons": [
                {
                    "where": x.where,
                    "what": x.what,
                    "kind": x.kind,
                    "a": floats(x.a),
                    "b": floats(x.b),
                    "margin": x.margin,
                    "diff": x.diff,
                    "ci": None if x.lo is None else [x.lo, x.hi],
                    "level": LEVEL,
                    "verdict": x.verdict,
                    "note": x.note,
                }
                for x in c.comparisons
            ],
        }
        for c in claims
    ]
