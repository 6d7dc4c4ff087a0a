"""The structured, world-frame observation every task produces and every problem space reads."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

_FIELDS = ("ee", "entities", "targets", "extras")


@dataclass(frozen=True)
class Observation:
    """A world-frame observation, with any leading batch/time shape `L`.

    Attributes:
        ee: `(*L, 3)` SE(2) pose `x, y, theta` or `(*L, 7)` SE(3) pose `x, y, z, qw, qx, qy, qz`.
        entities: `(*L, K, 3|7)` poses of the moving entities (the T block, the cube, the tool).
        targets: `(*L, F, 2|3)` fixed points of the task (the goal), constant within an episode.
        extras: `(*L, E)` scalars that no transform touches (gripper opening); `E` may be 0.
    """

    ee: np.ndarray
    entities: np.ndarray
    targets: np.ndarray
    extras: np.ndarray

    def __getitem__(self, index) -> Observation:
        """Index the leading dimensions of every field alike."""
        return Observation(self.ee[index], self.entities[index], self.targets[index], self.extras[index])

    @staticmethod
    def stack(observations: list[Observation], axis: int = 0) -> Observation:
        """Stack observations along a new leading axis (time or batch)."""
        return Observation(*(np.stack([getattr(o, f) for o in observations], axis=axis) for f in _FIELDS))

    @staticmethod
    def concatenate(observations: Sequence[Observation]) -> Observation:
        """Join observations along their first leading axis (e.g. the steps of many episodes)."""
        return Observation(*(np.concatenate([getattr(o, f) for o in observations]) for f in _FIELDS))
