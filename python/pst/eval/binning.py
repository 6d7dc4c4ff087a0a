"""Binning by distance from the ID manifold, as in the paper's main figure: bin 0 holds the ID
starts (distance 0), bins 1..n are equal-width OOD shells expanding outward."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def ood_bin_edges(distances: np.ndarray, n_ood_bins: int) -> np.ndarray:
    """`(n_ood_bins + 1,)` edges of equal-width OOD bins from 0 to the largest distance.

    `distances` are the normalised distances of the whole evaluation set; being fixed per run,
    the edges are the same for every problem space and seed.
    """
    d = np.asarray(distances, dtype=np.float64)
    if d.ndim != 1 or d.size == 0 or not np.all(np.isfinite(d)) or np.any(d < 0):
        raise ValueError(f"distances: need a non-empty (n,) array of finite values >= 0, got shape {d.shape}")
    if n_ood_bins < 1:
        raise ValueError(f"n_ood_bins: need at least 1, got {n_ood_bins}")
    top = d.max()
    return np.linspace(0.0, top if top > 0 else 1.0, n_ood_bins + 1)


def assign_bins(distances: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """`(n,)` bin of each distance: 0 for distance 0 (ID), `i` for `edges[i-1] < d <= edges[i]`;
    distances beyond the last edge go to the last bin."""
    d = np.asarray(distances, dtype=np.float64)
    edges = np.asarray(edges, dtype=np.float64)
    bins = np.searchsorted(edges, d, side="left")
    return np.clip(bins, 0, len(edges) - 1)


def bin_centres(edges: np.ndarray) -> np.ndarray:
    """`(n_ood_bins + 1,)` x positions of the bins: 0 for ID, the middle of each OOD shell."""
    edges = np.asarray(edges, dtype=np.float64)
    return np.concatenate([[0.0], 0.5 * (edges[:-1] + edges[1:])])


@dataclass(frozen=True)
class SeedStats:
    """A quantity per bin, first averaged over episodes within each seed, then across seeds.

    Attributes:
        per_seed: `(S, n_bins)` mean over a seed's episodes in each bin (NaN where a bin is empty).
        mean: `(n_bins,)` mean across seeds.
        std: `(n_bins,)` sample standard deviation across seeds (ddof 1); NaN with one seed.
        counts: `(n_bins,)` episodes per bin and seed.
    """

    per_seed: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    counts: np.ndarray


def across_seeds(per_seed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and sample std (ddof 1; NaN with fewer than two seeds) over axis 0 of `(S, ...)`."""
    per_seed = np.asarray(per_seed, dtype=np.float64)
    mean = per_seed.mean(axis=0)
    if per_seed.shape[0] < 2:
        return mean, np.full_like(mean, np.nan)
    return mean, per_seed.std(axis=0, ddof=1)


def binned_stats(values: np.ndarray, bins: np.ndarray, seeds: np.ndarray, n_bins: int) -> SeedStats:
    """Per-bin statistics of `values (n,)` over episodes labelled by `bins (n,)` and `seeds (n,)`.

    Every seed must have been evaluated on the same set, so each bin holds the same episodes
    for every seed; a mismatch raises ValueError.
    """
    values, bins, seeds = (np.asarray(a) for a in (values, bins, seeds))
    if not (values.shape == bins.shape == seeds.shape and values.ndim == 1):
        raise ValueError(
            f"values, bins, seeds: need equal (n,) shapes, got {values.shape}, {bins.shape}, {seeds.shape}"
        )
    if bins.size and (bins.min() < 0 or bins.max() >= n_bins):
        raise ValueError(f"bins: need values in [0, {n_bins}), got [{bins.min()}, {bins.max()}]")
    unique_seeds = np.unique(seeds)
    if unique_seeds.size == 0:
        raise ValueError("values: no episodes to bin")
    per_seed = np.full((len(unique_seeds), n_bins), np.nan)
    counts = None
    for i, s in enumerate(unique_seeds):
        mine = seeds == s
        c = np.bincount(bins[mine], minlength=n_bins)
        if counts is not None and not np.array_equal(c, counts):
            raise ValueError(f"seeds: seed {s} was evaluated on a different set ({c} episodes per bin, not {counts})")
        counts = c
        sums = np.bincount(bins[mine], weights=values[mine].astype(np.float64), minlength=n_bins)
        with np.errstate(invalid="ignore", divide="ignore"):
            per_seed[i] = np.where(c > 0, sums / np.maximum(c, 1), np.nan)
    mean, std = across_seeds(per_seed)
    return SeedStats(per_seed, mean, std, counts if counts is not None else np.zeros(n_bins, dtype=np.int64))
