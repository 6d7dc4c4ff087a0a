"""A task whose starts place one object in the table plane: ID and OOD are axis-aligned
rectangles of its `x, y` (the OOD one minus the ID one), the heading, if the start has one,
uniform. Shared by the Meta-World tasks and aloha-pusht."""

from __future__ import annotations

import abc
import math
from typing import TYPE_CHECKING

import numpy as np

from pst.envs.splits import Split, check_split
from pst.tasks.base import Task

if TYPE_CHECKING:
    from matplotlib.axes import Axes


class RectangleRegionsTask(Task):
    """Starts `(n, D_init)` = `x, y[, yaw]` drawn from the split's rectangle by rejection
    sampling; the OOD distance is the scaled Chebyshev excess over the ID rectangle (0 inside,
    1 on the OOD rectangle's edge)."""

    id_low: np.ndarray
    id_high: np.ndarray
    ood_low: np.ndarray
    ood_high: np.ndarray

    @abc.abstractmethod
    def _feasible(self, inits: np.ndarray) -> np.ndarray:
        """`(n,)` whether each start may be used."""

    def _check_inits(self, inits: np.ndarray) -> np.ndarray:
        d = len(self.layout.init)
        arr = np.asarray(inits, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != d:
            raise ValueError(f"inits: expected object poses of shape (n, {d}) = {self.layout.init}, got {arr.shape}")
        if not np.isfinite(arr).all():
            raise ValueError("inits: contains non-finite values")
        return arr

    def _draw(self, rng: np.random.Generator, split: Split, n: int) -> np.ndarray:
        low, high = (self.id_low, self.id_high) if split == "id" else (self.ood_low, self.ood_high)
        xy = rng.uniform(low, high, size=(n, 2))
        if len(self.layout.init) == 3:
            return np.concatenate((xy, rng.uniform(0.0, 2.0 * math.pi, size=(n, 1))), axis=1)
        return xy

    def sample_initial_states(self, split: Split, n: int, seed: int) -> np.ndarray:
        """`(n, D_init)` starts of `split`, the same for the same seed (rejection sampling from
        the split's region)."""
        check_split(split)
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n: expected an int >= 0, got {n!r}")
        rng = np.random.default_rng(seed)
        out = np.empty((0, len(self.layout.init)))
        while len(out) < n:
            cand = self._draw(rng, split, 2 * (n - len(out)) + 8)
            keep = self._feasible(cand)
            if split == "ood":
                keep &= self.ood_distance(cand) > 0.0
            out = np.concatenate((out, cand[keep]))
        return out[:n]

    def ood_distance(self, inits: np.ndarray) -> np.ndarray:
        """`(n,)` the scaled Chebyshev excess over the ID rectangle."""
        xy = self._check_inits(inits)[:, :2]
        below = (self.id_low - xy) / (self.id_low - self.ood_low)
        above = (xy - self.id_high) / (self.ood_high - self.id_high)
        return np.maximum(np.maximum(below, above).max(axis=1), 0.0)

    def object_position(self, inits: np.ndarray) -> np.ndarray:
        """`(n, 2)` the object's start `x, y`."""
        return self._check_inits(inits)[:, :2].copy()

    def draw_id_region(self, ax: Axes) -> None:
        """The ID rectangle in red."""
        from matplotlib.patches import Rectangle

        w, h = self.id_high - self.id_low
        ax.add_patch(Rectangle(tuple(self.id_low), w, h, fill=False, edgecolor="red", linewidth=1.5))
