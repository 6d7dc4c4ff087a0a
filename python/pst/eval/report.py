"""report.md of a run or of many (`pst report`): the summary and real-world tables, the claims
section (`pst.eval.claims_tables`), and the files written."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pst.eval.claims import Claim
from pst.eval.claims_tables import check_every_set, claims_json, claims_section
from pst.eval.experiments import Experiment, group_experiments, load_experiments
from pst.eval.figures import plot_binned, plot_heatmaps_for, plot_lambda_ablations, plot_statistics
from pst.eval.records import REAL_WORLD_METRICS, REAL_WORLD_TASK, select, summary, variant_label, variants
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
