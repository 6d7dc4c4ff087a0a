"""Evaluation: fixed ID/OOD sets, batched rollouts, binning across seeds, heat maps, report."""

from pst.eval.binning import SeedStats, across_seeds, assign_bins, bin_centres, binned_stats, ood_bin_edges
from pst.eval.heatmap import Grid, interpolate_grid, plot_heatmaps
from pst.eval.records import EPISODE_KEYS, episode_records, summary
from pst.eval.report import write_report
from pst.eval.rollout import Policy, RolloutResult, rollout
from pst.eval.sets import EvalSets, load_or_make_eval_sets, make_eval_sets

__all__ = [
    "EPISODE_KEYS",
    "EvalSets",
    "Grid",
    "Policy",
    "RolloutResult",
    "SeedStats",
    "across_seeds",
    "assign_bins",
    "bin_centres",
    "binned_stats",
    "episode_records",
    "interpolate_grid",
    "load_or_make_eval_sets",
    "make_eval_sets",
    "ood_bin_edges",
    "plot_heatmaps",
    "rollout",
    "summary",
    "write_report",
]
