"""The report's figures: the binned figure and heat maps of one experiment, the statistics figure
across experiments and the λ ablation."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from pst.eval.binning import across_seeds, assign_bins, bin_centres, binned_stats, ood_bin_edges
from pst.eval.experiments import Experiment
from pst.eval.heatmap import mean_per_start, plot_heatmaps
from pst.eval.records import POLICY_NAMES, per_seed_means, select, variant_label, variants
from pst.fileio import save_figure
from pst.tasks.base import Task

SPACE_COLOURS = {"P": "tab:blue", "T1": "tab:orange", "T2": "tab:green"}
"""The paper's colours: baseline blue, T1 orange, T2 green."""


def pyplot():
    """matplotlib.pyplot on the file-only Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def variant_colours(records: list[dict]) -> dict[tuple[str, float | None], str]:
    """Each `(space, lam)`'s colour: the space's own, or shades of green for T2 at several λ."""
    plt = pyplot()
    colours = {}
    for space in {v[0] for v in variants(records)}:
        lams = [v[1] for v in variants(records) if v[0] == space]
        if len(lams) == 1:
            colours[(space, lams[0])] = SPACE_COLOURS.get(space, "tab:gray")
        else:
            shades = plt.get_cmap("Greens")(np.linspace(0.45, 0.95, len(lams)))
            colours.update({(space, lam): shades[i] for i, lam in enumerate(lams)})
    return colours


def _draw_binned(
    ax, records: list[dict], n_ood_bins: int, chosen: dict[tuple[str, float | None], tuple[str, Any]]
) -> None:
    """Final reward per OOD bin of each `(space, lam)` of `chosen` (to its label and colour): mean
    line, ±1 std band across seeds."""
    starts = {r["start"]: r["ood_distance"] for r in records}
    edges = ood_bin_edges(np.array(list(starts.values())), n_ood_bins)
    x = bin_centres(edges)
    for (space, lam), (label, colour) in chosen.items():
        rows = select(records, space, lam)
        d = np.array([r["ood_distance"] for r in rows])
        stats = binned_stats(
            np.array([r["final_reward"] for r in rows]),
            assign_bins(d, edges),
            np.array([r["seed"] for r in rows]),
            len(x),
        )
        ax.plot(x, stats.mean, marker="o", color=colour, label=label)
        band = np.nan_to_num(stats.std)
        ax.fill_between(x, stats.mean - band, stats.mean + band, color=colour, alpha=0.2, linewidth=0)
    ax.axvline(0.0, color="0.6", linewidth=0.8, linestyle=":")
    ax.grid(alpha=0.3)


def plot_binned(records: list[dict], path: str | os.PathLike, n_ood_bins: int, title: str) -> Path:
    """The paper's main figure for one experiment: final reward vs normalised distance from the
    ID manifold, one line per space (and λ) with a ±1 std band across seeds."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.8), layout="constrained")
    colours = variant_colours(records)
    chosen = {v: (variant_label(*v, records), colours[v]) for v in variants(records)}
    _draw_binned(ax, records, n_ood_bins, chosen)
    ax.set_xlabel("normalised distance from the ID manifold (0 = ID)")
    ax.set_ylabel("final reward (mean ± std across seeds)")
    ax.set_title(title)
    ax.legend()
    return save_figure(fig, path)


def plot_heatmaps_for(records: list[dict], task: Task, path: str | os.PathLike, title: str) -> Path:
    """Heat maps of final reward (mean over seeds) per initial object position, one panel per
    `(space, lam)`, one colour scale; the starts are the records' `init`."""
    inits = {r["start"]: r["init"] for r in records}
    order = sorted(inits)
    positions = np.asarray(task.object_position(np.array([inits[i] for i in order])), dtype=np.float64)
    row = {start: i for i, start in enumerate(order)}
    panels = {}
    for space, lam in variants(records):
        rows = select(records, space, lam)
        idx, means = mean_per_start(np.array([r["final_reward"] for r in rows]), np.array([r["start"] for r in rows]))
        panels[variant_label(space, lam, records)] = (positions[[row[int(i)] for i in idx]], means)
    return plot_heatmaps(task, panels, path, title)


def policy_task_grid(
    experiments: list[Experiment],
) -> tuple[list[str], list[tuple], dict[tuple[str, tuple], Experiment]]:
    """The layout of the statistics and λ-ablation figures: rows the policy classes (MLP, then the
    Diffusion Policy, then any other), columns the tasks and data (`Experiment.data_key`, in the
    order given), and each cell's experiment, keyed `(policy, data_key)`: the first given for it.
    A cell missing from the dict was not run."""
    policies = [p for p in POLICY_NAMES if any(e.policy == p for e in experiments)]
    policies += sorted({e.policy for e in experiments} - set(policies))
    columns = list(dict.fromkeys(e.data_key for e in experiments))
    cells: dict[tuple[str, tuple], Experiment] = {}
    for e in experiments:
        cells.setdefault((e.policy, e.data_key), e)
    return policies, columns, cells


def _grid_axes(plt, policies: list[str], columns: list[tuple], cells: dict, size: tuple[float, float]):
    """A figure of one panel per (policy, column), titled by its data, its rows labelled by policy
    class; a cell without an experiment says "not run"."""
    fig, axes = plt.subplots(
        len(policies), len(columns), figsize=(size[0] * len(columns), size[1] * len(policies)), squeeze=False,
        layout="constrained",
    )  # fmt: skip
    labels = {e.data_key: e.data_label for e in cells.values()}
    for i, policy in enumerate(policies):
        for j, column in enumerate(columns):
            ax = axes[i][j]
            if i == 0:
                ax.set_title(labels[column])
            if (policy, column) not in cells:
                ax.text(0.5, 0.5, "not run", ha="center", va="center", transform=ax.transAxes, color="0.5")
                ax.set_xticks([])
                ax.set_yticks([])
    return fig, axes


def _seed_counts(records: list[dict], drawn: dict) -> str:
    """The seeds behind each line of a panel: "5", or "3-5" where the lines have different counts."""
    counts = sorted({len({r["seed"] for r in select(records, sp, lam)}) for sp, lam in drawn})
    return str(counts[0]) if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"


def plot_statistics(experiments: list[Experiment], path: str | os.PathLike) -> Path:
    """The paper's statistics figure: rows the policy classes, columns the tasks (and data), lines
    P, T1 and T2 (at each experiment's main λ): mean ± std of the final reward across seeds per
    OOD bin. Only experiments with `in_figure`; an empty panel says the runs are missing."""
    policies, columns, cells = policy_task_grid([e for e in experiments if e.in_figure])
    fig, axes = _grid_axes(pyplot(), policies, columns, cells, (4.0, 3.0))
    for i, policy in enumerate(policies):
        for j, column in enumerate(columns):
            ax = axes[i][j]
            if j == 0:
                ax.set_ylabel(f"{POLICY_NAMES.get(policy, policy)}\nfinal reward")
            if (e := cells.get((policy, column))) is None:
                continue
            chosen = {(sp, lam): (sp, SPACE_COLOURS.get(sp, "tab:gray")) for sp, lam in e.main_variants()}
            _draw_binned(ax, e.records, e.n_ood_bins, chosen)
            ax.text(
                0.98, 0.96, f"{_seed_counts(e.records, chosen)} seeds, {e.epochs} ep", ha="right", va="top",
                transform=ax.transAxes, fontsize=8, color="0.4",
            )  # fmt: skip
            if i == len(policies) - 1:
                ax.set_xlabel("normalised distance from the ID manifold")
            if i == 0 and j == 0:
                ax.legend(loc="lower left", fontsize=8)
    fig.suptitle("final reward per OOD bin, mean ± std across seeds", fontsize=10)
    return save_figure(fig, path)


def ablated(experiments: list[Experiment]) -> list[Experiment]:
    """The experiments that run T2 at two λ or more, the paper's grid's (`in_figure`) first, so
    that a task and policy class ablated twice shows the grid's."""
    return sorted((e for e in experiments if len(e.lams) >= 2), key=lambda e: not e.in_figure)


def plot_lambda_ablations(experiments: list[Experiment], path: str | os.PathLike) -> Path | None:
    """The paper's λ ablation: rows the policy classes (MLP above, DP below), columns the tasks
    with T2 at two λ or more; T2's ID and OOD mean final reward (± std across seeds) against λ,
    T1's level (λ → ∞) as horizontal lines, the main λ dotted; a task and class not ablated says
    "not run". None when no experiment ablates λ."""
    policies, columns, cells = policy_task_grid(ablated(experiments))
    if not cells:
        return None
    fig, axes = _grid_axes(pyplot(), policies, columns, cells, (5.0, 3.6))
    for i, policy in enumerate(policies):
        for j, column in enumerate(columns):
            if (e := cells.get((policy, column))) is None:
                continue
            ax = axes[i][j]
            for split, style in (("id", "-"), ("ood", "--")):
                stats = [
                    across_seeds(per_seed_means(select(e.records, "T2", lam, split), "final_reward")) for lam in e.lams
                ]
                mean = np.array([m for m, _ in stats])
                std = np.nan_to_num(np.array([s for _, s in stats]))
                ax.plot(e.lams, mean, style, marker="o", color=SPACE_COLOURS["T2"], label=f"T2 {split.upper()}")
                ax.fill_between(e.lams, mean - std, mean + std, color=SPACE_COLOURS["T2"], alpha=0.15, linewidth=0)
                t1 = e.per_seed("T1", None, split)
                if t1 is not None:
                    ax.axhline(
                        t1.mean(), color=SPACE_COLOURS["T1"], linestyle=style, linewidth=1, label=f"T1 {split.upper()}"
                    )
            if e.main_lam is not None:
                ax.axvline(e.main_lam, color="0.4", linestyle=":", linewidth=1)
            ax.set_xlabel("λ")
            ax.set_ylabel(f"{POLICY_NAMES.get(policy, policy)}\nfinal reward")
            counts = sorted({len({r["seed"] for r in select(e.records, "T2", lam)}) for lam in e.lams})
            seeds = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
            ax.legend(fontsize=8, title=f"{seeds} seeds per λ, {e.epochs} ep", title_fontsize=8)
            ax.grid(alpha=0.3)
    fig.suptitle("T2's final reward against λ, mean ± std across seeds", fontsize=10)
    return save_figure(fig, path)
