"""Heat maps of final reward per initial object position, as in the paper's PushT figure."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import griddata

from pst.fileio import save_figure
from pst.tasks.base import Task


@dataclass(frozen=True)
class Grid:
    """Values interpolated onto a regular grid.

    Attributes:
        x: `(R_x,)` cell centres along the first coordinate.
        y: `(R_y,)` cell centres along the second coordinate.
        z: `(R_y, R_x)` interpolated values, row `j` at `y[j]`; NaN outside the convex hull of
            the data points, where nothing was measured.
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray


def mean_per_start(values: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Average `values (n,)` over the seeds of each start; `start (n,)` indexes the evaluation
    set. Returns the sorted start indices `(m,)` and their means `(m,)`."""
    values, start = np.asarray(values, dtype=np.float64), np.asarray(start)
    if values.shape != start.shape or values.ndim != 1:
        raise ValueError(f"values, start: need equal (n,) shapes, got {values.shape}, {start.shape}")
    idx, inverse = np.unique(start, return_inverse=True)
    sums = np.bincount(inverse, weights=values)
    return idx, sums / np.bincount(inverse)


def interpolate_grid(
    points: np.ndarray,
    values: np.ndarray,
    extent: tuple[float, float, float, float],
    resolution: int = 200,
) -> Grid:
    """Linear interpolation of scattered `values (n,)` at `points (n, 2)` onto a
    `resolution × resolution` grid over `extent = (x_min, x_max, y_min, y_max)`."""
    points, values = np.asarray(points, dtype=np.float64), np.asarray(values, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2 or values.shape != (points.shape[0],):
        raise ValueError(f"points, values: need (n, 2) and (n,), got {points.shape} and {values.shape}")
    if points.shape[0] < 3:
        raise ValueError(f"points: need at least 3 points to interpolate, got {points.shape[0]}")
    if resolution < 2:
        raise ValueError(f"resolution: need at least 2, got {resolution}")
    x_min, x_max, y_min, y_max = extent
    if not (x_max > x_min and y_max > y_min):
        raise ValueError(f"extent: need x_min < x_max and y_min < y_max, got {extent}")
    x = np.linspace(x_min, x_max, resolution)
    y = np.linspace(y_min, y_max, resolution)
    gx, gy = np.meshgrid(x, y)
    z = griddata(points, values, (gx, gy), method="linear")
    return Grid(x, y, z)


def square_extent(points: np.ndarray, margin: float = 0.05) -> tuple[float, float, float, float]:
    """A square extent around `points (n, 2)` with a relative `margin`, same for every panel."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2 * (1 + margin)
    half = half if half > 0 else 1.0
    return (centre[0] - half, centre[0] + half, centre[1] - half, centre[1] + half)


def plot_heatmaps(
    task: Task,
    panels: dict[str, tuple[np.ndarray, np.ndarray]],
    path: str | os.PathLike,
    title: str,
    resolution: int = 200,
    colorbar_label: str = "final reward (mean over seeds)",
) -> Path:
    """One panel per entry of `panels` (label -> (points (n, 2), values (n,))), on one extent and
    one colour scale, the task's ID region outlined; saved as PNG, atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not panels:
        raise ValueError("panels: need at least one panel")
    extent = square_extent(np.concatenate([p for p, _ in panels.values()]))
    grids = {label: interpolate_grid(p, v, extent, resolution) for label, (p, v) in panels.items()}
    values = np.concatenate([v for _, v in panels.values()])
    vmin, vmax = float(values.min()), float(values.max())
    vmax = vmax if vmax > vmin else vmin + 1.0

    fig, axes = plt.subplots(1, len(grids), figsize=(4.2 * len(grids) + 0.8, 4.2), squeeze=False, layout="constrained")
    image = None
    for ax, (label, grid) in zip(axes[0], grids.items()):
        image = ax.imshow(
            grid.z, origin="lower", extent=extent, vmin=vmin, vmax=vmax, cmap="viridis", interpolation="nearest"
        )
        task.draw_id_region(ax)
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
        ax.set_aspect("equal")
        ax.set_title(label)
        ax.set_xlabel("initial object x")
    axes[0][0].set_ylabel("initial object y")
    assert image is not None  # `values` above holds at least one panel
    fig.colorbar(image, ax=axes[0].tolist(), label=colorbar_label, shrink=0.9)
    fig.suptitle(title)
    return save_figure(fig, path)
