"""The claims as tables and records: report.md's reproduction tables, one per verdict set, the
comparisons behind them, the verdicts that change at half of every δ or under Holm's adjustment,
and claims.json."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pst.eval.claims import SHARE_MARGIN, VERDICT_SETS, Claim, check_claims
from pst.eval.experiments import Experiment
from pst.eval.verdicts import LEVEL, VERDICTS, Comparison, rule_text


def _num(x: float | None) -> str:
    return "–" if x is None else f"{x:.3g}"


def _group(values: np.ndarray) -> str:
    if values.size == 0:
        return "–"
    std = f" ± {values.std(ddof=1):.3g}" if values.size > 1 else ""
    return f"{values.mean():.3g}{std} (n={values.size})"


def _counts(verdicts: list[str]) -> str:
    return " / ".join(str(verdicts.count(v)) for v in VERDICTS)


def margin_changes(claims: Sequence[Claim], factor: float = 0.5) -> list[tuple[str, Comparison, str]]:
    """The comparisons whose verdict at `factor` × their δ differs from that at δ: `(claim key,
    comparison, verdict there)`."""
    return [
        (c.key, x, x.at(factor * x.margin))
        for c in claims
        for x in c.comparisons
        if x.margin is not None and x.at(factor * x.margin) != x.verdict
    ]


def _seeds_to_decide(x: Comparison) -> str:
    n = x.seeds_to_decide()
    if x.lo is None or x.margin is None:
        return "–"
    return "> 64" if n is None else str(n)


def claims_markdown(claims: Sequence[Claim]) -> str:
    """The reproduction table: one line per claim with its verdicts at δ = 0, at δ and Holm-adjusted
    at δ, every comparison (with the seeds per side that would decide it at its observed spread),
    and the verdicts that change when δ is halved."""
    lines = [
        "| claim | δ = 0 | at δ | Holm at δ | 2nd draw at δ | comparisons at δ: " + " / ".join(VERDICTS) + " |",
        "|---|---|---|---|---|---|",
    ]
    for c in claims:
        detail = _counts([x.verdict for x in c.comparisons]) if c.comparisons else f"none: needs {c.scope}"
        if c.comparisons and c.quantifier == "some":
            detail += " (holds where any holds)"
        lines.append(f"| {c.text} | {c.strict} | **{c.verdict}** | {c.holm} | {c.second_draw} | {detail} |")
    lines += [
        "",
        "| claim | where | A − B | A | B | A − B [95% CI] | δ | δ = 0 | at δ | Holm at δ | seeds to decide |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in claims:
        for x in c.comparisons:
            if x.diff is None:
                ci = "–"
            else:
                ci = f"{x.diff:.3g}" + ("" if x.lo is None else f" [{x.lo:.3g}, {x.hi:.3g}]")
            verdict = x.verdict + (f" ({x.note})" if x.note else "")
            b = _group(x.b) if x.against is None else f"{x.against:g}"
            lines.append(
                f"| {c.key} | {x.where} | {x.what} ({x.kind}) | {_group(x.a)} | {b} | {ci} | "
                f"{_num(x.margin)} | {x.strict} | {verdict} | {x.holm or '–'} | {_seeds_to_decide(x)} |"
            )
    return "\n".join([*lines, "", halved_markdown(claims), "", holm_markdown(claims)])


def halved_markdown(claims: Sequence[Claim]) -> str:
    """The comparisons whose verdict changes when every δ is halved."""
    changed = margin_changes(claims)
    total = sum(x.margin is not None and x.lo is not None for c in claims for x in c.comparisons)
    lines = [f"At half of every δ (5% of what each task calls success instead of 10%), {len(changed)} of "
             f"{total} verdicts change" + (":" if changed else ".")]  # fmt: skip
    lines += [f"- {key}, {x.where}, {x.what}: {x.verdict} at δ, {there} at δ/2" for key, x, there in changed]
    return "\n".join(lines)


def holm_markdown(claims: Sequence[Claim]) -> str:
    """The claims whose verdict at δ changes under Holm's adjustment, with the family's size."""
    family = sum(x.lo is not None and x.margin is not None for c in claims for x in c.comparisons)
    changed = [c for c in claims if c.holm != c.verdict]
    text = (
        f"Holm-adjusted over the {family} comparisons with an interval and a δ, {len(changed)} of {len(claims)} "
        "claims change their verdict at δ" + (":" if changed else ".")
    )
    return "\n".join([text, *(f"- {c.key}: {c.verdict} → {c.holm}" for c in changed)])


def claims_json(claims_by_set: Mapping[str, Sequence[Claim]]) -> dict[str, Any]:
    """The claims of each verdict set (`pst.eval.claims.VERDICT_SETS`) as JSON-ready records
    (report's claims.json): per set its title, what it tests and its claims."""

    def floats(v: np.ndarray) -> list[float]:
        return [float(x) for x in v]

    def record(c: Claim) -> dict[str, Any]:
        return {
            "key": c.key,
            "text": c.text,
            "quantifier": c.quantifier,
            "strict_verdict": c.strict,
            "verdict": c.verdict,
            "holm_verdict": c.holm,
            "second_draw_verdict": c.second_draw,
            "comparisons": [
                {
                    "where": x.where,
                    "what": x.what,
                    "kind": x.kind,
                    "a": floats(x.a),
                    "b": floats(x.b) if x.against is None else x.against,
                    "margin": x.margin,
                    "diff": x.diff,
                    "ci": None if x.lo is None else [x.lo, x.hi],
                    "level": LEVEL,
                    "strict_verdict": x.strict,
                    "verdict": x.verdict,
                    "holm_strict_verdict": x.holm_strict,
                    "holm_verdict": x.holm,
                    "seeds_to_decide": x.seeds_to_decide(),
                    "note": x.note,
                }
                for x in c.comparisons
            ],
        }

    sets = {s.key: s for s in VERDICT_SETS}
    return {
        key: {"title": sets[key].title, "about": sets[key].about, "claims": [record(c) for c in claims]}
        for key, claims in claims_by_set.items()
    }


def check_every_set(experiments: Sequence[Experiment]) -> dict[str, list[Claim]]:
    """The claims of `experiments` in every verdict set, the paper's settings first."""
    return {s.key: check_claims(experiments, s) for s in VERDICT_SETS}


def set_differences(claims_by_set: Mapping[str, Sequence[Claim]]) -> list[tuple[str, str, str]]:
    """The claims whose verdict at δ differs between the paper's settings and pst's extension:
    `(key, paper's verdict, pst's)`."""
    pst = {c.key: c.verdict for c in claims_by_set["pst"]}
    return [(c.key, c.verdict, pst[c.key]) for c in claims_by_set["paper"] if c.verdict != pst[c.key]]


def claims_section(claims_by_set: Mapping[str, Sequence[Claim]]) -> list[str]:
    """report.md's reproduction tables, one per verdict set, with the rule their verdicts follow."""
    parts = [
        "## The paper's claims",
        "",
        f"Each comparison is a difference A − B of per-seed means (per seed: the mean over its episodes of the "
        f"compared starts; the final reward unless said), with its {LEVEL:.0%} Welch t interval [lo, hi] (no "
        "pairing, unequal variances; Student's one-sample interval where B is a fixed value). Each kind of claim "
        "is a region of A − B; a comparison *holds* where its interval lies inside the region, *does not hold* "
        "where it lies wholly outside, and is *inconclusive* where it straddles a boundary, or where neither "
        "side varies across seeds. Every verdict is given at δ = 0 (the interval alone) and at the task's δ "
        "(`TaskSpec.margin`: 10% of what the task calls success, in the reward's unit; shares of starts: "
        f"{SHARE_MARGIN:g}). A claim holds where all its measured comparisons hold (where any holds, for a "
        'claim the paper makes "in certain cases") and does not hold where any does not (where all do not); '
        "missing runs are *not measured* (docs/SWEEPS.md, 'Statistics'). *Holm at δ* is the verdict under "
        "Holm's step-down adjustment over all the set's comparisons with an interval (a family-wise error "
        f"under {1 - LEVEL:.0%}, each comparison tested at the conclusion its interval points to); *seeds to "
        "decide* is the number of seeds per side at which the interval at δ, at the observed means and spreads, "
        "would hold or not hold (> 64: not within reach). Every verdict is conditional on one draw of "
        "evaluation starts (the experiment's eval seed); *2nd draw at δ* is the claim's verdict on the same "
        "trainings scored on another draw (`pst rescore`), where the runs have one.",
        "",
        rule_text(),
        "",
    ]
    for s in VERDICT_SETS:
        parts += [f"### {s.title}", "", s.about, "", claims_markdown(claims_by_set[s.key]), ""]
    differ = set_differences(claims_by_set)
    parts += [
        "### Where the two sets differ",
        "",
        *(
            [f"- {key}: {paper} at the paper's settings, {pst} in pst's extension" for key, paper, pst in differ]
            or ["Every claim's verdict at δ is the same in both sets."]
        ),
        "",
    ]
    return parts
