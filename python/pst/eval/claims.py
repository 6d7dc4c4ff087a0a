"""The paper's claims, each checked on pst's runs with a confidence interval across seeds.

Every claim is a set of comparisons (`pst.eval.verdicts`: each a difference A − B of per-seed
means with its Welch interval, a verdict at δ = 0 and at the task's δ, Holm-adjusted over its
verdict set). The claims are checked in two verdict sets (`VERDICT_SETS`): **the paper's claims
at the paper's settings** (`PAPER`: T2 at each task's paper λ, each claim in the paper's own
scope, the paper-profile runs where they exist) and **pst's extension** (`PST`: T2 at the λ chosen
from the demonstrations, every claim on every task).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from pst.eval.experiments import Experiment, second_draw
from pst.eval.records import REAL_WORLD_TASK
from pst.eval.verdicts import Comparison, Kind, Quantifier, Verdict, aggregate, compare, holm

SHARE_MARGIN = 0.1
"""δ of a comparison of shares of starts (the DP heat map's): 10 percentage points, 10% of a
share's whole range as the tasks' δ is 10% of what they call success."""


@dataclass(frozen=True)
class Claim:
    """A claim of the paper and its comparisons on pst's runs.

    Attributes:
        key: a short name (`t2-vs-t1`).
        text: the claim, as the paper makes it (its section in brackets).
        comparisons: every comparison made; none where nothing could be measured.
        scope: what the comparisons need, said when there are none.
        quantifier: `every` comparison must hold, or `some` (an existential claim).
        second_draw: the claim's verdict at δ on a second draw of evaluation starts of the same
            trainings (`pst rescore`): the experiments' `second_draw`s, where they ran.
    """

    key: str
    text: str
    comparisons: tuple[Comparison, ...]
    scope: str
    quantifier: Quantifier = "every"
    second_draw: Verdict = "not measured"

    @property
    def verdict(self) -> Verdict:
        """At each comparison's practical margin."""
        return aggregate([c.verdict for c in self.comparisons], self.quantifier)

    @property
    def strict(self) -> Verdict:
        """At δ = 0."""
        return aggregate([c.strict for c in self.comparisons], self.quantifier)

    @property
    def holm(self) -> Verdict:
        """At each comparison's practical margin, Holm-adjusted over the verdict set."""
        return aggregate([c.holm or c.verdict for c in self.comparisons], self.quantifier)


def margin_of(exp: Experiment) -> float | None:
    """The practical δ of `exp`'s task (`TaskSpec.margin`, in the reward's unit); None where pst
    has no such task any more."""
    return None if exp.task is None else exp.task.spec.margin


def paper_lam(exp: Experiment) -> float | None:
    """The paper's λ for `exp`'s task (`TaskSpec.default_lam`: PushT 150 px, PickPlace 0.1 m,
    Assembly 0.2 m, aloha-pusht 0.225 m) where T2 ran at it; else None."""
    lam = exp.task.spec.default_lam if exp.task is not None else None
    return lam if lam in exp.lams else None


Lam = Callable[[Experiment], float | None]
"""Which λ's T2 a verdict set compares: `paper_lam` or the experiment's main λ."""


def _main_lam(exp: Experiment) -> float | None:
    return exp.main_lam


def _spaces(exp: Experiment, lam: float | None) -> dict[str, float | None]:
    """P, T1 and T2 (at `lam`) where present: space to λ."""
    present = {(r["space"], r["lam"]) for r in exp.records}
    out: dict[str, float | None] = {}
    for space in ("P", "T1"):
        if (space, None) in present:
            out[space] = None
    if lam is not None and ("T2", lam) in present:
        out["T2"] = lam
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


Comparisons = Callable[[Experiment, "float | None"], list[Comparison]]
"""A claim's comparisons in one experiment, T2 at the given λ."""


def _id_similar(exp: Experiment, lam: float | None) -> list[Comparison]:
    s = _spaces(exp, lam)
    names = list(s)
    pairs = [(a, s[a], b, s[b]) for i, a in enumerate(names) for b in names[i + 1 :]]
    return _pairs(exp, "similar", "id", pairs)


def _degrades(exp: Experiment, lam: float | None) -> list[Comparison]:
    return [
        compare(
            exp.label,
            f"{_label(space, lam_)}: farthest OOD bin − ID",
            "worse",
            exp.per_seed_bin(space, lam_, -1),
            exp.per_seed(space, lam_, "id"),
            margin_of(exp),
        )
        for space, lam_ in _spaces(exp, lam).items()
    ]


def _at_least(a: str, b: str) -> Comparisons:
    def comparisons(exp: Experiment, lam: float | None) -> list[Comparison]:
        s = _spaces(exp, lam)
        return _pairs(exp, "at least", "ood", [(a, s[a], b, s[b])]) if a in s and b in s else []

    return comparisons


def reference_lam(exp: Experiment) -> float | None:
    """The λ the ablation claims compare against: the paper's (the task's own), around which its
    ablation varies λ, where T2 ran at it; else the experiment's main λ."""
    paper = exp.task.spec.default_lam if exp.task is not None else None
    return paper if paper in exp.lams else exp.main_lam


def _small_lam(exp: Experiment, lam: float | None) -> list[Comparison]:
    ref = reference_lam(exp)
    below = [x for x in exp.lams if ref is not None and x < ref]
    return _pairs(exp, "worse", "id", [("T2", below[0], "T2", ref)]) if below else []


def _large_lam_t1(exp: Experiment, lam: float | None) -> list[Comparison]:
    """T2 at its largest λ above every chosen one (the set's and the paper's: λ growing towards
    ∞) against T1."""
    chosen = [x for x in (lam, reference_lam(exp)) if x is not None]
    above = [x for x in exp.lams if chosen and x > max(chosen)]
    if not above or "T1" not in _spaces(exp, lam):
        return []
    return _pairs(exp, "similar", "ood", [("T2", above[-1], "T1", None)])


def _large_lam_ood(exp: Experiment, lam: float | None) -> list[Comparison]:
    """The DP's T2 at its largest λ above the reference against T2 at the reference (for the
    DP on PushT: its ablation's 500 px against the paper's 150)."""
    ref = reference_lam(exp)
    above = [x for x in exp.lams if ref is not None and x > ref]
    if not above or exp.policy != "diffusion":
        return []
    pair = [("T2", above[-1], "T2", ref)]
    return _pairs(exp, "worse", "ood", pair) + _pairs(exp, "similar", "id", pair)


def _dp_heatmap(exp: Experiment, lam: float | None) -> list[Comparison]:
    """The share of OOD starts a DP solves (the task's success at the last step), T2 − P."""
    s = _spaces(exp, lam)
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


MOST = 0.5
""""Most initial states": more than half of them."""


def _dp_most(exp: Experiment, lam: float | None) -> list[Comparison]:
    """The share of ID and of OOD starts the DP in T2 solves, against half of them."""
    s = _spaces(exp, lam)
    if exp.policy != "diffusion" or "T2" not in s:
        return []
    return [
        compare(
            exp.label,
            f"{_label('T2', s['T2'])}: share of {split.upper()} starts solved − {MOST:g}",
            "better",
            exp.per_seed("T2", s["T2"], split, "success"),
            MOST,
            SHARE_MARGIN,
        )
        for split in ("id", "ood")
    ]


def _moved(exp: Experiment, space: str, lam: float | None) -> np.ndarray | None:
    """Each seed's distance moved towards the goal, its ID and OOD means weighted equally (the
    paper's 15 + 15 real-world rollouts)."""
    id_, ood = exp.per_seed(space, lam, "id", "distance_moved"), exp.per_seed(space, lam, "ood", "distance_moved")
    return None if id_ is None or ood is None else (id_ + ood) / 2


def _real(pairs: Sequence[tuple[str, str, Kind]]) -> Comparisons:
    def comparisons(exp: Experiment, lam: float | None) -> list[Comparison]:
        s = _spaces(exp, lam)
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


def _dp_better(experiments: Sequence[Experiment], lam_of: Lam) -> list[Comparison]:
    """DP − MLP in distribution, per space, where both classes ran on the same data and starts."""
    out = []
    for mlp in (e for e in experiments if e.policy == "mlp"):
        for dp in (e for e in experiments if e.policy == "diffusion" and e.data_key == mlp.data_key):
            s_mlp, s_dp = _spaces(mlp, lam_of(mlp)), _spaces(dp, lam_of(dp))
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


PUSHT_TASK = "rust-pusht"
"""The task of the paper's heat-map and λ-ablation figures (its only task there)."""


@dataclass(frozen=True)
class ClaimSpec:
    """A claim of the paper: its text, its comparisons in one experiment, and how the paper
    scopes it (`paper_tasks`, `paper_quantifier`; pst's extension tests every task, every
    comparison), where the paper's wording asks for another test (`paper_text`, `paper_test`)."""

    key: str
    text: str
    test: Comparisons | None
    """None: a comparison across experiments (`dp-vs-mlp`), made by `check_claims` itself."""
    scope: str
    paper_tasks: tuple[str, ...] | None = None
    """The tasks the paper makes the claim on; None: every task."""
    paper_quantifier: Quantifier = "every"
    paper_text: str | None = None
    paper_test: Comparisons | None = None


PUSHT_ONLY = (PUSHT_TASK,)

CLAIMS: tuple[ClaimSpec, ...] = (
    ClaimSpec(
        "id-similar",
        "For both policy types, the in-distribution performance is similar in all three problem spaces "
        "(Main Results)",
        _id_similar,
        "two of P, T1, T2",
    ),
    ClaimSpec(
        "degrades",
        "All problem spaces lose performance from in-distribution to the farthest OOD bin (Main Results)",
        _degrades,
        "any space",
    ),
    ClaimSpec(
        "t1-vs-p",
        "T1 is able to aid OOD generalisation in certain cases: at least as good as P out of distribution "
        "(Main Results)",
        _at_least("T1", "P"),
        "P and T1",
        paper_quantifier="some",
        paper_text="In certain cases T1 is able to aid OOD generalisation: at least as good as P out of "
        "distribution in some experiment (Main Results)",
    ),
    ClaimSpec(
        "t2-vs-t1",
        "T2 performs at least as well as T1 out of distribution, on every task (Main Results)",
        _at_least("T2", "T1"),
        "T1 and T2",
    ),
    ClaimSpec(
        "t2-vs-p",
        "T2 performs at least as well as the baseline P out of distribution, on every task (Main Results)",
        _at_least("T2", "P"),
        "P and T2",
    ),
    ClaimSpec(
        "dp-heatmap",
        "With the Diffusion Policy, T2 achieves high reward for most initial states, OOD as well: more OOD "
        "starts solved than in P (Main Results, PushT heat map)",
        _dp_heatmap,
        "the DP in P and T2",
        paper_tasks=PUSHT_ONLY,
        paper_text="With the Diffusion Policy on PushT, T2 achieves high reward for most initial states, "
        "in-distribution as well as OOD: more than half of each solved (Main Results, PushT heat map)",
        paper_test=_dp_most,
    ),
    ClaimSpec(
        "real-t2-best",
        "On the real robot (here aloha-pusht, DP), T2 moves the T farthest towards the goal of the three "
        "spaces (Real-World Evaluation)",
        _real([("T2", "P", "better"), ("T2", "T1", "better")]),
        "the DP on aloha-pusht in P, T1 and T2",
    ),
    ClaimSpec(
        "real-t1-below-p",
        "On the real robot (here aloha-pusht, DP), T1 moves the T less far towards the goal than P "
        "(Real-World Evaluation)",
        _real([("T1", "P", "worse")]),
        "the DP on aloha-pusht in P and T1",
    ),
    ClaimSpec(
        "small-lam",
        "A too small λ hurts in-distribution performance, for both policy classes (Ablations)",
        _small_lam,
        "T2 at a λ below the paper's (a λ ablation)",
        paper_tasks=PUSHT_ONLY,
    ),
    ClaimSpec(
        "large-lam-t1",
        "As λ grows, T2 loses its effect and matches T1 (Ablations)",
        _large_lam_t1,
        "T1 and T2 at a λ above the main and the paper's (a λ ablation)",
        paper_tasks=PUSHT_ONLY,
    ),
    ClaimSpec(
        "large-lam-ood",
        "For the Diffusion Policy, a large λ lowers OOD performance while the in-distribution performance "
        "stays (Ablations)",
        _large_lam_ood,
        "the DP's T2 at a λ above the paper's (a λ ablation)",
        paper_tasks=PUSHT_ONLY,
    ),
)

DP_VS_MLP = ClaimSpec(
    "dp-vs-mlp",
    "The Diffusion Policy learns the task better than the MLP, already in distribution (Main Results)",
    None,
    "both policy classes on the same task, data and starts",
    paper_tasks=PUSHT_ONLY,
    paper_text="On PushT the Diffusion Policy learns the task better than the MLP, already in distribution "
    "(Main Results, PushT heat map)",
)


@dataclass(frozen=True)
class VerdictSet:
    """Which runs, which λ and which scopes the claims are checked at.

    Attributes:
        key: `paper` (the paper's claims at the paper's settings) or `pst` (pst's extension).
        title: a heading.
        about: what it tests, in a sentence.
    """

    key: str
    title: str
    about: str

    @property
    def paper(self) -> bool:
        return self.key == "paper"


PAPER = VerdictSet(
    "paper",
    "The paper's claims at the paper's settings",
    "T2 at each task's paper λ (PushT 150 px, PickPlace 0.1 m, Assembly 0.2 m, aloha-pusht 0.225 m), each "
    'claim in the paper\'s own scope: existential where the paper says "in certain cases", on PushT alone '
    'where the paper shows PushT alone (the heat maps, the λ ablation, DP against MLP), "most" as more than '
    "half of the starts solved; from the runs at the paper's profile where they exist (P, T1 and T2 at the "
    "paper's λ, 2 seeds each at least), else from the experiment of the statistics figure.",
)
PST = VerdictSet(
    "pst",
    "pst's extension: the auto λ on every task",
    "T2 at each experiment's main λ (the one chosen from the demonstrations, `pst lambda`, else the one nearest "
    "the paper's), every claim tested on every task and every comparison required to hold; the experiments of "
    "the statistics figure.",
)
VERDICT_SETS = (PAPER, PST)


def _complete_at_paper_lam(exp: Experiment) -> bool:
    lam = paper_lam(exp)
    groups = [exp.per_seed("P", None, "id"), exp.per_seed("T1", None, "id"), exp.per_seed("T2", lam, "id")]
    return lam is not None and all(g is not None and g.size >= 2 for g in groups)


def set_experiments(experiments: Sequence[Experiment], at: VerdictSet) -> list[Experiment]:
    """The experiments `at` checks, one per policy class and data (state runs): the statistics
    figure's (`Experiment.in_figure`); for the paper's settings, one at the paper's profile in its
    place where that one ran P, T1 and T2 at the paper's λ with two seeds each."""
    shown = [e for e in experiments if e.in_figure]
    if not at.paper:
        return shown
    paper_runs = {
        (e.policy, e.data_key): e
        for e in experiments
        if e.profile == "paper" and e.observation == "state" and _complete_at_paper_lam(e)
    }
    return [paper_runs.get((e.policy, e.data_key), e) for e in shown]


def check_claims(experiments: Sequence[Experiment], at: VerdictSet = PST) -> list[Claim]:
    """Every claim of the paper on `experiments` in the verdict set `at` (`set_experiments`; T2 at
    the paper's λ or each experiment's main λ; the paper's scopes or every task), each comparison
    also Holm-adjusted over the set (`holm`), each claim also on a second draw of evaluation
    starts where the set's experiments have one (`Claim.second_draw`)."""
    chosen = set_experiments(experiments, at)
    claims = _claims_on(chosen, at)
    twins = [t for t in (second_draw(e, list(experiments)) for e in chosen) if t is not None]
    again = {c.key: c.verdict for c in _claims_on(twins, at)} if twins else {}
    return [dataclasses.replace(c, second_draw=again.get(c.key, "not measured")) for c in claims]


def _claims_on(chosen: Sequence[Experiment], at: VerdictSet) -> list[Claim]:
    """The claims in `at` on the experiments `chosen` for it, Holm-adjusted over them."""
    lam_of: Lam = paper_lam if at.paper else _main_lam

    def scoped(spec: ClaimSpec) -> list[Experiment]:
        tasks = spec.paper_tasks if at.paper else None
        return [e for e in chosen if tasks is None or e.env in tasks]

    def claim(spec: ClaimSpec, comparisons: list[Comparison]) -> Claim:
        text = spec.paper_text if at.paper and spec.paper_text else spec.text
        quantifier = spec.paper_quantifier if at.paper else "every"
        return Claim(spec.key, text, tuple(comparisons), spec.scope, quantifier)

    def comparisons(spec: ClaimSpec) -> list[Comparison]:
        test = spec.paper_test if at.paper and spec.paper_test else spec.test
        assert test is not None
        return [c for e in scoped(spec) for c in test(e, lam_of(e))]

    claims = [claim(spec, comparisons(spec)) for spec in CLAIMS]
    dp = claim(DP_VS_MLP, _dp_better(scoped(DP_VS_MLP), lam_of))
    claims = [*claims[:5], dp, *claims[5:]]
    adjusted = iter(holm([c for claim_ in claims for c in claim_.comparisons]))
    return [dataclasses.replace(c, comparisons=tuple(next(adjusted) for _ in c.comparisons)) for c in claims]
