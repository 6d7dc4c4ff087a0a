"""Per-episode records, the summary table across seeds, the figures and report.md of a run."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from pst.eval.binning import across_seeds, assign_bins, bin_centres, binned_stats, ood_bin_edges
from pst.eval.heatmap import mean_per_start, plot_heatmaps
from pst.eval.rollout import RolloutResult
from pst.eval.sets import EvalSets
from pst.fileio import save_figure, write_text_atomic
from pst.tasks.base import Task

SPACE_COLOURS = {"P": "tab:blue", "T1": "tab:orange", "T2": "tab:green"}
"""The paper's colours: baseline blue, T1 orange, T2 green."""

EPISODE_KEYS = (
    "space",
    "lam",
    "policy",
    "seed",
    "split",
    "start",
    "init",
    "ood_distance",
    "final_reward",
    "final_distance",
    "initial_distance",
    "success",
    "progress",
    "distance_moved",
    "relative_distance_moved",
)
"""The keys of every record in results.json's `episodes`. `distance_moved` is how much closer to
the goal the object ended than it started (`initial_distance - final_distance`, the task's length
unit) and `relative_distance_moved` that as a share of `initial_distance` (0 where that is 0):
the paper's real-world metrics, per episode."""

METRICS = ("final_reward", "success", "progress")
"""What the summary table reports, per split, as mean ± std across seeds."""


def episode_records(
    result: RolloutResult,
    sets: EvalSets,
    ood_distance: np.ndarray,
    *,
    space: str,
    lam: float | None,
    policy: str,
    seed: int,
) -> list[dict[str, Any]]:
    """One JSON-ready record per episode of a rollout over `sets.inits` (in that order).

    `ood_distance (n,)` is the task's normalised distance of each start from the ID manifold;
    `lam` is T2's λ, None for the other spaces.
    """
    inits, splits = sets.inits, sets.splits
    n = len(inits)
    if result.final_reward.shape != (n,) or np.shape(ood_distance) != (n,):
        raise ValueError(
            f"result, ood_distance: need ({n},) per-episode arrays for {n} starts, got "
            f"{result.final_reward.shape} and {np.shape(ood_distance)}"
        )
    return [
        {
            "space": space,
            "lam": None if lam is None else float(lam),
            "policy": policy,
            "seed": int(seed),
            "split": str(splits[i]),
            "start": i,
            "init": [float(v) for v in inits[i]],
            "ood_distance": float(ood_distance[i]),
            "final_reward": float(result.final_reward[i]),
            "final_distance": float(result.final_distance[i]),
            "initial_distance": float(result.initial_distance[i]),
            "success": bool(result.success[i]),
            "progress": float(result.progress[i]),
            "distance_moved": float(result.initial_distance[i] - result.final_distance[i]),
            "relative_distance_moved": _relative_moved(result.initial_distance[i], result.final_distance[i]),
        }
        for i in range(n)
    ]


def _relative_moved(initial: float, final: float) -> float:
    return float((initial - final) / initial) if initial > 0 else 0.0


REAL_WORLD_METRICS = (
    ("final_distance", "mean dist. at termination", lambda r: r["final_distance"]),
    ("distance_moved", "mean dist. moved towards goal", lambda r: r["initial_distance"] - r["final_distance"]),
    (
        "relative_distance_moved",
        "mean rel. dist. moved towards goal",
        lambda r: _relative_moved(r["initial_distance"], r["final_distance"]),
    ),
)
"""The paper's real-world table (its PushT-Real evaluation): record key, row label, and the value
from a record's distances (so results.json files written before the keys existed render too)."""


def real_world_markdown(records: list[dict]) -> str:
    """The paper's real-world metrics as its table lays them out: one column per space, one row
    per metric, each the mean over every seed's ID and OOD episodes together (the paper's 15 ID +
    15 OOD rollouts of one seed), then per split."""
    found = variants(records)
    header = "| metric | " + " | ".join(variant_label(s, lam, records) for s, lam in found) + " |"
    lines = [header, "|---" * (len(found) + 1) + "|"]
    for split in (None, "id", "ood"):
        for key, label, of in REAL_WORLD_METRICS:
            cells = []
            for space, lam in found:
                rows = _select(records, space, lam, split)
                value = float(np.mean([of(r) for r in rows])) if rows else float("nan")
                cells.append(f"{100 * value:.2f}%" if key.startswith("relative") else f"{value:.4f}")
            where = "" if split is None else f" ({split.upper()})"
            lines.append(f"| {label}{where} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _space_order(space: str) -> int:
    return list(SPACE_COLOURS).index(space) if space in SPACE_COLOURS else len(SPACE_COLOURS)


def variants(records: list[dict]) -> list[tuple[str, float | None]]:
    """The `(space, lam)` pairs present, in the paper's order (P, T1, T2 by increasing λ)."""
    found = {(r["space"], r["lam"]) for r in records}
    return sorted(found, key=lambda v: (_space_order(v[0]), v[0], -1.0 if v[1] is None else v[1]))


def variant_label(space: str, lam: float | None, records: list[dict]) -> str:
    """`T2` alone when the run has one λ for it, `T2 λ=150` when it ablates several."""
    lams = {r["lam"] for r in records if r["space"] == space}
    return f"{space} λ={lam:g}" if lam is not None and len(lams) > 1 else space


def _select(records: list[dict], space: str, lam: float | None, split: str | None = None) -> list[dict]:
    return [r for r in records if r["space"] == space and r["lam"] == lam and (split is None or r["split"] == split)]


def _per_seed_means(rows: list[dict], metric: str) -> np.ndarray:
    seeds = sorted({r["seed"] for r in rows})
    return np.array([np.mean([float(r[metric]) for r in rows if r["seed"] == s]) for s in seeds])


def _finite_or_none(x: float) -> float | None:
    # results.json stays strict JSON: an undefined statistic (one seed's std) is null, not NaN.
    return float(x) if np.isfinite(x) else None


def summary(records: list[dict]) -> list[dict[str, Any]]:
    """Per `(space, lam)`: for each split and metric, the mean over each seed's episodes, then
    the mean and sample std of those across seeds (None where undefined: std of one seed)."""
    out = []
    for space, lam in variants(records):
        rows = _select(records, space, lam)
        entry: dict[str, Any] = {
            "space": space,
            "lam": lam,
            "label": variant_label(space, lam, records),
            "seeds": sorted({r["seed"] for r in rows}),
        }
        for split in ("id", "ood"):
            split_rows = [r for r in rows if r["split"] == split]
            entry[split] = {"episodes_per_seed": len(split_rows) // max(len(entry["seeds"]), 1)}
            for metric in METRICS:
                mean, std = across_seeds(_per_seed_means(split_rows, metric)) if split_rows else (np.nan, np.nan)
                entry[split][metric] = {"mean": _finite_or_none(mean), "std": _finite_or_none(std)}
        out.append(entry)
    return out


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _colours(records: list[dict]) -> dict[tuple[str, float | None], str]:
    plt = _plt()
    colours = {}
    for space in {v[0] for v in variants(records)}:
        lams = [v[1] for v in variants(records) if v[0] == space]
        if len(lams) == 1:
            colours[(space, lams[0])] = SPACE_COLOURS.get(space, "tab:gray")
        else:
            shades = plt.get_cmap("Greens")(np.linspace(0.45, 0.95, len(lams)))
            colours.update({(space, lam): shades[i] for i, lam in enumerate(lams)})
    return colours


def plot_binned(records: list[dict], path: str | os.PathLike, n_ood_bins: int, title: str) -> Path:
    """The paper's main figure: final reward vs normalised distance from the ID manifold, one
    line per space with a ±1 std band across seeds."""
    plt = _plt()
    starts = {r["start"]: r["ood_distance"] for r in records}
    edges = ood_bin_edges(np.array(list(starts.values())), n_ood_bins)
    x = bin_centres(edges)
    fig, ax = plt.subplots(figsize=(5.5, 3.8), layout="constrained")
    colours = _colours(records)
    for space, lam in variants(records):
        rows = _select(records, space, lam)
        d = np.array([r["ood_distance"] for r in rows])
        stats = binned_stats(
            np.array([r["final_reward"] for r in rows]),
            assign_bins(d, edges),
            np.array([r["seed"] for r in rows]),
            len(x),
        )
        colour = colours[(space, lam)]
        ax.plot(x, stats.mean, marker="o", color=colour, label=variant_label(space, lam, records))
        band = np.nan_to_num(stats.std)
        ax.fill_between(x, stats.mean - band, stats.mean + band, color=colour, alpha=0.2, linewidth=0)
    ax.axvline(0.0, color="0.6", linewidth=0.8, linestyle=":")
    ax.set_xlabel("normalised distance from the ID manifold (0 = ID)")
    ax.set_ylabel("final reward (mean ± std across seeds)")
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def plot_heatmaps_for(records: list[dict], task: Task, sets: EvalSets, path: str | os.PathLike, title: str) -> Path:
    """Heat maps of final reward (mean over seeds) per initial object position, one panel per
    `(space, lam)`, one colour scale."""
    positions = np.asarray(task.object_position(sets.inits), dtype=np.float64)
    panels = {}
    for space, lam in variants(records):
        rows = _select(records, space, lam)
        idx, means = mean_per_start(np.array([r["final_reward"] for r in rows]), np.array([r["start"] for r in rows]))
        panels[variant_label(space, lam, records)] = (positions[idx], means)
    return plot_heatmaps(task, panels, path, title)


def plot_lambda_ablation(records: list[dict], path: str | os.PathLike, title: str) -> Path | None:
    """ID and OOD mean final reward (± std across seeds) vs λ for T2; None unless the run has
    T2 at two or more λ."""
    lams = sorted({r["lam"] for r in records if r["space"] == "T2"})
    if len(lams) < 2:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.0, 3.6), layout="constrained")
    for split, style in (("id", "-"), ("ood", "--")):
        stats = [across_seeds(_per_seed_means(_select(records, "T2", lam, split), "final_reward")) for lam in lams]
        mean = np.array([m for m, _ in stats])
        std = np.nan_to_num(np.array([s for _, s in stats]))
        ax.plot(lams, mean, style, marker="o", color=SPACE_COLOURS["T2"], label=f"T2 {split.upper()}")
        ax.fill_between(lams, mean - std, mean + std, color=SPACE_COLOURS["T2"], alpha=0.15, linewidth=0)
    ax.set_xlabel("λ")
    ax.set_ylabel("final reward (mean ± std across seeds)")
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def _fmt(stat: dict[str, float | None], digits: int) -> str:
    mean, std = stat["mean"], stat["std"]
    if mean is None:
        return "n/a"
    return f"{mean:.{digits}f} ± {std:.{digits}f}" if std is not None else f"{mean:.{digits}f} (1 seed)"


def summary_markdown(rows: list[dict[str, Any]]) -> str:
    """The summary as a Markdown table: per space, ID and OOD final reward, success, progress."""
    lines = [
        "| space | seeds | ID final reward | OOD final reward | ID success | OOD success | ID progress "
        "| OOD progress |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        cells = [row["label"], str(len(row["seeds"]))]
        for metric, digits in (("final_reward", 2), ("success", 2), ("progress", 2)):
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


def render_report(results: dict[str, Any], figures: dict[str, str]) -> str:
    """report.md of a run from its results.json payload and figure file names."""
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
    timings = results.get("timings", {})
    if timings:
        parts += ["Wall time per phase (s): " + ", ".join(f"{k} {v:.1f}" for k, v in timings.items()), ""]
    versions = results.get("versions", {})
    if versions:
        parts += ["Versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()), ""]
    return "\n".join(parts)


def write_report(
    run_dir: str | os.PathLike,
    results: dict[str, Any],
    records: list[dict],
    task: Task,
    sets: EvalSets,
    n_ood_bins: int,
) -> dict[str, str]:
    """Write the figures and report.md into `run_dir`; returns the figure file names by kind."""
    run_dir = Path(run_dir)
    title = f"{results['config']['policy']} · {results['config']['env']}"
    figures = {
        "binned": plot_binned(records, run_dir / "binned.png", n_ood_bins, title).name,
        "heatmaps": plot_heatmaps_for(records, task, sets, run_dir / "heatmaps.png", title).name,
    }
    ablation = plot_lambda_ablation(records, run_dir / "lambda_ablation.png", title)
    if ablation is not None:
        figures["lambda_ablation"] = ablation.name
    write_text_atomic(run_dir / "report.md", render_report(results, figures))
    return figures
