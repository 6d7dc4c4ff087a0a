"""How far from the end-effector a dataset's entities and targets lie: what T2's λ-ball clips.

The paper's rule for λ: just large enough that the task's geometry in the demonstrations is
not clipped, and no larger, so that OOD states are projected into the demonstrated range. The
distances below are frame-independent (every problem-space frame is rigid), so they read
straight off the world-frame observations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pst.transforms.observation import Observation


@dataclass(frozen=True)
class EEDistances:
    """Distances of positions from the EE, one column per name.

    Attributes:
        names: entity names, then target names.
        distances: `(N, K + F)`, task units (px, m), one row per observation.
    """

    names: tuple[str, ...]
    distances: np.ndarray

    def beyond(self, lam: float) -> np.ndarray:
        """`(K + F,)` share of observations whose position lies farther than `lam` from the EE
        (the ones T2 moves onto the ball)."""
        if not np.isfinite(lam) or lam <= 0:
            raise ValueError(f"lam: expected a positive radius, got {lam}")
        return (self.distances > lam).mean(axis=0) if len(self.distances) else np.zeros(len(self.names))


def ee_distances(obs: Observation, entity_names: tuple[str, ...], target_names: tuple[str, ...]) -> EEDistances:
    """Distances from the EE position of each entity's position and each target, over every
    observation of `obs` (any leading shape, flattened)."""
    k, f = obs.entities.shape[-2], obs.targets.shape[-2]
    if (k, f) != (len(entity_names), len(target_names)):
        raise ValueError(
            f"entity_names, target_names: expected {k} and {f} names for the observation, "
            f"got {len(entity_names)} and {len(target_names)}"
        )
    d = obs.targets.shape[-1]
    ee = obs.ee[..., None, :d]
    dist = np.concatenate(
        [np.linalg.norm(obs.entities[..., :d] - ee, axis=-1), np.linalg.norm(obs.targets - ee, axis=-1)], axis=-1
    )
    return EEDistances(tuple(entity_names) + tuple(target_names), dist.reshape(-1, k + f))
