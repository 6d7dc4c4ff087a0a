"""report.md of a run or of many (`pst report`): the summary and real-world tables, the claims
section, and the files written."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pst.eval.claims import SHARE_MARGIN, VERDICT_SETS, Claim, check_claims
from pst.eval.experiments import Experiment, group_experiments, load_experiments
from pst.eval.figures import plot_binned, plot_heatmaps_for, plot_lambda_ablations, plot_statistics
from pst.eval.records import REAL_WORLD_METRICS, REAL_WORLD_TASK, select, summary, variant_label, variants
from pst.eval.verdicts import LEVEL, VERDICTS, Comparison, rule_text
from pst.fileio import write_json_atomic, write_text_atomic
from pst.tasks.base import Task

NOT_RECORDED = "not recorded"
"""`made_by`'s commit of a result whose versions were not recorded (scored before pst did)."""


def made_by(results: dict[str, Any], key: str = "trained_with") -> dict[str, list[str]]:
    """The commits a results.json's results were trained (`key` "trained_with") or scored
    ("scored_with") with, each with its results' names, where they differ or some were not
    recorded; else every result at `versions`' commit ("all")."""
    each = results.get(key)
    if not each:
        return {str(results.get("versions", {}).get("git", "unknown")): ["all"]}
    by_commit: dict[str, list[str]] = {}
    for name, made in each.items():
        by_commit.setdefault(made.get("git", "unknown") if made else NOT_RECORDED, []).append(name)
    return by_commit


def trained_commits(results: dict[str, Any]) -> str:
    """`made_by`'s commits of the trainings on one line ("a / b"), as the sweep index and the
    recipe comparison record them."""
    return " / ".join(sorted(made_by(results)))


def real_world_markdown(records: list[dict]) -> str:
    """The paper's real-world metrics as its table lays them out: one column per space, one row
    per metric. First ID and OOD weighted equally (the mean of the two splits' means: the paper's
    15 ID + 15 OOD rollouts), then each split on its own; each a mean over every seed's episodes."""
    found = variants(records)
    header = "| metric | " + " | ".join(variant_label(s, lam, records) for s, lam in found) + " |"
    lines = [header, "|---" * (len(found) + 1) + "|"]
    for split in (None, "id", "ood"):
        for key, label, of in REAL_WORLD_METRICS:
            cells = []
            for space, lam in found:
                means = [
                    float(np.mean([of(r) for r in rows])) if rows else float("nan")
                    for rows in (select(records, space, lam, s) for s in ((split,) if split else ("id", "ood")))
                ]
                value = float(np.mean(means))
                cells.append(f"{100 * value:.2f}%" if key.startswith("relative") else f"{value:.4f}")
            where = " (ID + OOD, equally weighted)" if split is None else f" ({split.upper()})"
            lines.append(f"| {label}{where} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _fmt(stat: dict[str, float | None], digits: int) -> str:
    mean, std = stat["mean"], stat["std"]
    if mean is None:
        return "n/a"
    return f"{mean:.{digits}f} ± {std:.{digits}f}" if std is not None else f"{mean:.{digits}f} (1 seed)"


def reward_digits(rows: list[dict[str, Any]]) -> int:
    """Decimals that show the summary's rewards to three significant digits of the largest
    (PickPlace's are metres: -0.0604, not -0.06), at least 2."""
    means = [row[split]["final_reward"]["mean"] for row in rows for split in ("id", "ood")]
    scale = max([abs(m) for m in means if m is not None and m != 0], default=1.0)
    return max(2, 2 - math.floor(math.log10(scale)))


def summary_markdown(rows: list[dict[str, Any]]) -> str:
    """The summary as a Markdown table: per space, ID and OOD final reward, success, progress."""
    lines = [
        "| space | seeds | ID final reward | OOD final reward | ID success | OOD success | ID progress "
        "| OOD progress |",
        "|---|---|---|---|---|---|---|---|",
    ]
    digits_of = {"final_reward": reward_digits(rows), "success": 2, "progress": 2}
    for row in rows:
        cells = [row["label"], str(len(row["seeds"]))]
        for metric, digits in digits_of.items():
            cells += [_fmt(row["id"][metric], digits), _fmt(row["ood"][metric], digits)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def lambda_paragraph(choice: dict[str, Any]) -> str:
    """What `--lam auto` chose (results.json's `lam_choice`), against the task's own λ."""

    def shares(clipped: dict[str, float]) -> str:
        return ", ".join(f"{name} in {100 * v:.1f}%" for name, v in clipped.items())

    text = (
        f"**λ.** T2's λ = {choice['lam']:g} was chosen from the demonstrations alone (`--lam auto`): "
        f"{choice['rule']}. It clips {shares(choice['clipped'])} of the demonstrated steps."
    )
    if choice["task_lam"] == choice["lam"]:
        return text + " It is the task's own λ."
    return text + (
        f" The task's own λ (the paper's) is {choice['task_lam']:g}, which clips "
        f"{shares(choice['clipped_at_task_lam'])}."
    )


def _observation_lines(cfg: dict[str, Any]) -> list[str]:
    """What a points run's policies observed (docs/POINT_CLOUDS.md); nothing for a state run."""
    if cfg.get("obs", "state") == "state":
        return []
    c = cfg["cloud"]
    return [
        "",
        f"**Observation: point clouds** (`--obs points`): the sensor's {c['n_points']} slots per step (the T's top "
        f"face and the goal's outline), noise {c['noise']:g} px, dropout {c['dropout']:g}, sensor seed {c['seed']}; "
        f"T2 brings clouds to the λ-ball by `{cfg.get('ball', 'project')}`. The T's pose is no input.",
    ]


def render_report(results: dict[str, Any], figures: dict[str, str], claims: Mapping[str, Sequence[Claim]]) -> str:
    """report.md of a run from its results.json payload, figure file names and the paper's claims
    checked on it in each verdict set (`check_every_set`)."""
    cfg = results["config"]
    rows = results["summary"]
    n_seeds = sorted({len(r["seeds"]) for r in rows})
    sets = results["eval_sets"]
    parts = [
        f"# pst: {cfg['policy']} on {cfg['env']}, problem spaces {', '.join(r['label'] for r in rows)}",
        "",
        "Command:",
        "",
        f"```\n{results['command']}\n```",
        "",
        f"Every number is a **mean over {' / '.join(map(str, n_seeds))} training seed(s)** (first the mean over a "
        "seed's episodes, then the mean and sample std across seeds), not a best case. Rewards are the reward "
        "of the last step of each episode, not the best over the episode. All spaces and seeds are evaluated "
        f"on the same fixed starts: {sets['n_id']} ID and {sets['n_ood']} OOD (seed {sets['seed']}, file "
        f"`{sets['file']}`). Profile `{cfg['profile']}`: {cfg['epochs']} epochs, {cfg['demos']} demonstrations.",
        *_observation_lines(cfg),
        "",
        summary_markdown(rows),
        "",
        "Success is the task's own criterion at the last step; progress is `1 - d_final / d_initial` "
        "(1: solved, 0: no progress, negative: the object ended farther from the goal).",
        "",
    ]
    if results.get("episodes"):
        parts += [
            "The paper's real-world metrics (distances in the task's length unit; the object's distance "
            "to the goal at the last step, and how much closer it ended than it started):",
            "",
            real_world_markdown(results["episodes"]),
            "",
        ]
    choice = results.get("lam_choice")
    if choice:
        parts += [lambda_paragraph(choice), ""]
    captions = {
        "binned": "Final reward by normalised distance of the start from the ID manifold (0: ID; then "
        "equal-width OOD shells outward); line: mean across seeds, band: ±1 std across seeds.",
        "heatmaps": "Final reward per initial object position (linear interpolation of the per-start "
        "mean over seeds; blank outside the sampled region); the ID region outlined in red.",
        "lambda_ablation": "T2's ID and OOD final reward against λ (mean ± std across seeds).",
    }
    for key, caption in captions.items():
        if key in figures:
            parts += [f"![{key}]({figures[key]})", "", caption, ""]
    parts += claims_section(claims)
    timings = results.get("timings", {})
    if timings:
        parts += ["Wall time per phase (s): " + ", ".join(f"{k} {v:.1f}" for k, v in timings.items()), ""]
    versions = results.get("versions", {})
    if versions:
        parts += ["Versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()), ""]
    if results.get("trained_with"):  # a run resumed by other code: which code made which result
        shown = {
            key: "; ".join(
                f"{', '.join(names)}: {commit if commit == NOT_RECORDED else 'git ' + commit}"
                for commit, names in made_by(results, key).items()
            )
            for key in ("trained_with", "scored_with")
        }
        parts += [
            f"Not all made by one code (the versions above wrote this file). Trained with {shown['trained_with']}. "
            f"Scored with {shown['scored_with']}.",
            "",
        ]
    return "\n".join(parts)


STATISTICS_CAPTION = (
    "Final reward by normalised distance of the start from the ID manifold (0: ID; then equal-width OOD "
    "shells outward), rows: policy classes, columns: tasks; line: mean across seeds, band: ±1 std across seeds; "
    "T2 at each experiment's main λ."
)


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
        "| claim | δ = 0 | at δ | Holm at δ | comparisons at δ: " + " / ".join(VERDICTS) + " |",
        "|---|---|---|---|---|",
    ]
    for c in claims:
        detail = _counts([x.verdict for x in c.comparisons]) if c.comparisons else f"none: needs {c.scope}"
        if c.comparisons and c.quantifier == "some":
            detail += " (holds where any holds)"
        lines.append(f"| {c.text} | {c.strict} | **{c.verdict}** | {c.holm} | {detail} |")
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
        "evaluation starts (the experiment's eval seed).",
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


def _experiment_figures(out: Path, e: Experiment, prefix: str) -> dict[str, str]:
    title = e.label
    figures = {"binned": plot_binned(e.records, out / f"{prefix}binned.png", e.n_ood_bins, title).name}
    if e.task is not None:
        figures["heatmaps"] = plot_heatmaps_for(e.records, e.task, out / f"{prefix}heatmaps.png", title).name
    return figures


def write_experiments_report(
    out: str | os.PathLike, experiments: list[Experiment], run: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The report of `experiments` into `out`: per experiment the binned figure and heat maps, the
    statistics figure (with two experiments or more), the λ ablation figure (where λ is ablated),
    claims.json and report.md with the reproduction table. `run`: the results.json payload of a
    single run (train.py), whose report.md says how it was made. Returns the file names: each
    experiment's figures by kind (`experiments`, in order), `statistics`, `lambda_ablation`."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if not experiments:
        raise ValueError("runs: none of them was evaluated; nothing to report")
    single = len(experiments) == 1
    names: dict[str, Any] = {
        "experiments": [_experiment_figures(out, e, "" if single else f"{e.slug}-") for e in experiments]
    }
    if not single:
        names["statistics"] = plot_statistics(experiments, out / "statistics.png").name
    ablation = plot_lambda_ablations(experiments, out / "lambda_ablation.png")
    if ablation is not None:
        names["lambda_ablation"] = ablation.name
    claims = check_every_set(experiments)
    write_json_atomic(out / "claims.json", claims_json(claims))
    if run is not None:
        figures = {**names["experiments"][0], **({"lambda_ablation": ablation.name} if ablation else {})}
        text = render_report(run, figures, claims)
    else:
        text = render_experiments(experiments, names, claims)
    write_text_atomic(out / "report.md", text)
    return names


def report_runs(paths: list[str | os.PathLike], out: str | os.PathLike, tasks: dict[str, Task] | None = None):
    """`pst report`: the report of every evaluated run under `paths` into `out`; returns the paths
    written (`report`, `claims`, and the figures' names as `write_experiments_report`)."""
    experiments = load_experiments(paths, tasks)
    names = write_experiments_report(out, experiments)
    return {**names, "report": Path(out) / "report.md", "claims": Path(out) / "claims.json"}


def _describe(e: Experiment) -> str:
    lam = "" if e.main_lam is None else f"; T2's main λ {e.main_lam:g}"
    return (
        f"profile `{e.profile}`, {e.epochs} epochs, {e.demos} demonstrations (seed {e.demo_seed}), "
        f"{e.n_id} ID + {e.n_ood} OOD starts (seed {e.eval_seed}); training seeds "
        f"{', '.join(map(str, e.seeds))}{lam}; {e.n_runs} trainings from {len(e.sources)} results file(s)"
    )


def render_experiments(
    experiments: list[Experiment], names: dict[str, Any], claims: Mapping[str, Sequence[Claim]]
) -> str:
    """report.md of several experiments (`pst report`)."""
    n_runs = sum(len(e.sources) for e in experiments)
    parts = [
        f"# pst report: {len(experiments)} experiment(s) from {n_runs} results file(s)",
        "",
        "Every number is a mean across training seeds of each seed's mean over its episodes, not a best case; "
        "rewards are those of the last step of each episode. Within an experiment every space and seed is "
        "evaluated on the same fixed starts.",
        "",
    ]
    if "statistics" in names:
        parts += [f"![statistics]({names['statistics']})", "", STATISTICS_CAPTION, ""]
        left_out = [e.label + f" ({e.profile}, {e.epochs} epochs)" for e in experiments if not e.in_figure]
        if left_out:
            parts += ["Not in the statistics figure or the claims (another experiment of the same policy and "
                      "data has more runs): " + "; ".join(left_out) + ".", ""]  # fmt: skip
    parts += claims_section(claims)
    if "lambda_ablation" in names:
        parts += [
            f"![lambda_ablation]({names['lambda_ablation']})",
            "",
            "T2's ID and OOD final reward against λ (mean ± std across seeds); rows: the policy classes, "
            "columns: the tasks (\"not run\" where a class's λ is not ablated); T1's level as horizontal lines, "
            "the main λ dotted.",
            "",
        ]
    for e, figures in zip(experiments, names["experiments"]):
        parts += [
            f"## {e.label}, {e.epochs} epochs",
            "",
            _describe(e) + ".",
            "",
            summary_markdown(summary(e.records)),
            "",
        ]
        if e.env == REAL_WORLD_TASK:
            parts += ["The paper's real-world metrics (m):", "", real_world_markdown(e.records), ""]
        parts += [f"![{kind}]({name})" for kind, name in figures.items()] + [""]
        if e.duplicates:
            parts += ["Left out, given by an earlier source already: " + "; ".join(e.duplicates) + ".", ""]
    return "\n".join(parts)


def write_report(run_dir: str | os.PathLike, results: dict[str, Any], task: Task) -> dict[str, str]:
    """A single run's report (train.py) into `run_dir`: `write_experiments_report` of its one
    experiment; returns the figure file names by kind."""
    experiments = group_experiments([("results.json", results)], {task.name: task})
    names = write_experiments_report(run_dir, experiments, run=results)
    return {
        **names["experiments"][0],
        **({"lambda_ablation": names["lambda_ablation"]} if "lambda_ablation" in names else {}),
    }
