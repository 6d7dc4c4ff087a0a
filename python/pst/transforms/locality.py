"""How far from the end-effector a dataset's entities and targets lie: what T2's λ-ball clips.

The paper's rule for λ: just large enough that the task's geometry in the demonstrations is
not clipped, and no larger, so that OOD states are projected into the demonstrated range. The
distances below are frame-independent (every problem-space frame is rigid), so they read
straight off the world-frame observations.

`choose_lam` turns the rule into a number from the demonstrations alone (`pst lambda`,
`train.py --lam auto`); docs/PROBLEM_SPACES.md, "Choosing λ", has the definition and why.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from pst.transforms.observation import Observation

if TYPE_CHECKING:
    from pathlib import Path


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
    # The row count spelt out: -1 is ambiguous for a dataset without entities or targets (K + F = 0).
    return EEDistances(tuple(entity_names) + tuple(target_names), dist.reshape(math.prod(dist.shape[:-1]), k + f))


class Recorded(Protocol):
    """What `episode_distances` reads of an episode (`pst.data.Episode`): its observations."""

    @property
    def obs(self) -> Observation: ...


def episode_distances(
    episodes: Sequence[Recorded], entity_names: tuple[str, ...], target_names: tuple[str, ...]
) -> EEDistances:
    """`ee_distances` over every step of every episode (a dataset's demonstrated states)."""
    if len(episodes) == 0:
        raise ValueError("episodes: the dataset has no episodes, so there are no distances to measure")
    return ee_distances(Observation.concatenate([e.obs for e in episodes]), entity_names, target_names)


DEFAULT_QUANTILE = 0.99
"""The quantile `choose_lam` takes by default. The paper's rule has two sides: λ "just large
enough such that the geometry of the object and its interaction with target position doesn't
produce values greater than the projection radius", and "small enough that it ideally causes
in-distribution states to be projected to the λ-ball, and thus cover it". The maximum meets
only the first (no demonstrated state lies on the ball, so every OOD state T2 moves onto it
lands where nothing was demonstrated) and follows a single outlying step; 0.99 leaves 99% of
the demonstrated steps unclipped for every entity and target and puts the remaining 1% (114 of
PushT's 11,408 steps) on the ball's surface, where the OOD states are sent."""

LAM_DIGITS = 3
"""`choose_lam` rounds λ up to this many significant digits (248 px, 0.413 m): a readable value
for run directories and reports that clips no more than the unrounded quantile does."""

AUTO_LAM = "auto"
"""`--lam auto`: T2's λ chosen from the run's own demonstrations before anything is trained
(`pst.run.job.resolve_lam`, `choose_lam`), never from an evaluation set."""


@dataclass(frozen=True)
class LambdaChoice:
    """T2's λ chosen from demonstrations alone (`choose_lam`).

    Attributes:
        lam: the chosen λ, task units: the largest per-name quantile, rounded up to
            `LAM_DIGITS` significant digits.
        quantile: the quantile q taken of each name's distances.
        names: entity names, then target names.
        quantiles: `(K + F,)` the q-quantile of each name's distance from the EE.
        binding: the name whose quantile set λ.
        clipped: `(K + F,)` share of the demonstrated steps whose position T2 moves onto the
            ball at `lam` (at most `1 - quantile` for every name).
        n_steps: demonstrated steps measured.
    """

    lam: float
    quantile: float
    names: tuple[str, ...]
    quantiles: np.ndarray
    binding: str
    clipped: np.ndarray
    n_steps: int

    def describe(self) -> str:
        """One sentence: the value and the statistic behind it."""
        return (
            f"the {self.quantile:g} quantile of {self.binding}'s distance from the EE over all "
            f"{self.n_steps} demonstrated steps, rounded up to {LAM_DIGITS} significant digits"
        )

    def to_dict(self) -> dict:
        """JSON values (`lam`, `quantile`, `binding`, per-name `quantiles` and `clipped`, `n_steps`, `rule`)."""
        return {
            "lam": self.lam,
            "quantile": self.quantile,
            "binding": self.binding,
            "quantiles": {n: float(v) for n, v in zip(self.names, self.quantiles)},
            "clipped": {n: float(v) for n, v in zip(self.names, self.clipped)},
            "n_steps": self.n_steps,
            "rule": self.describe(),
        }


def _round_up(x: float, digits: int) -> float:
    step = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    # The tolerance keeps a value that already has `digits` digits (250.0) from going up a step.
    return float(f"{math.ceil(x / step - 1e-9) * step:.{digits}g}")


def choose_lam(dist: EEDistances, quantile: float = DEFAULT_QUANTILE) -> LambdaChoice:
    """T2's λ from demonstrated states alone: the `quantile` of each entity's and each target's
    distance from the EE over every demonstrated step, the largest of these over the names,
    rounded up to `LAM_DIGITS` significant digits.

    Every step counts, not only those in contact with an object: each step is a training
    sample, and the demonstrator's action at a step away from the object (walking around it,
    approaching it) still depends on where the object and the target lie. Taking the largest
    name's quantile means no entity or target is clipped in more than `1 - quantile` of the
    steps. The distances are frame-independent, so one λ serves every frame (`ee_distances`).
    """
    if not dist.names:
        raise ValueError(
            "entity_names, target_names: the dataset names no entities and no targets, so T2 has "
            "nothing to project and λ nothing to measure"
        )
    if len(dist.distances) == 0:
        raise ValueError("dist: no demonstrated steps to measure λ on (an empty dataset)")
    if isinstance(quantile, bool) or not (np.isfinite(quantile) and 0 < quantile <= 1):
        raise ValueError(f"quantile: expected a number in (0, 1], got {quantile!r}")
    quantiles = np.quantile(dist.distances, quantile, axis=0)
    top = int(np.argmax(quantiles))
    if not quantiles[top] > 0:
        raise ValueError(
            f"dist: every entity and target lies at the EE in more than a share {quantile:g} of the "
            "steps, so no positive λ follows from them"
        )
    lam = _round_up(float(quantiles[top]), LAM_DIGITS)
    return LambdaChoice(
        lam, float(quantile), dist.names, quantiles, dist.names[top], dist.beyond(lam), len(dist.distances)
    )


def lam_grid(dist: EEDistances, n: int = 50) -> np.ndarray:
    """`(n,)` λ values from the largest distance / n to the largest distance, for the curve of
    clipped shares (`EEDistances.beyond` at each)."""
    top = float(dist.distances.max()) if dist.distances.size else 0.0
    if not top > 0:
        raise ValueError("dist: no positive distance to draw a λ curve over")
    return np.linspace(top / n, top, n)


def plot_clipped_curve(
    dist: EEDistances, choice: LambdaChoice, path: str | Path, title: str, reference: float | None = None
) -> Path:
    """Share of demonstrated steps T2 clips against λ, one line per entity and target; the
    chosen λ (and `reference`, e.g. the task's paper λ) marked. Written as PNG to `path`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pst.fileio import save_figure

    grid = np.unique(np.concatenate([lam_grid(dist, 200), [choice.lam] + ([reference] if reference else [])]))
    shares = np.stack([dist.beyond(lam) for lam in grid])
    fig, ax = plt.subplots(figsize=(5.5, 3.8), layout="constrained")
    for i, name in enumerate(dist.names):
        ax.plot(grid, 100 * shares[:, i], label=name)
    ax.axhline(100 * (1 - choice.quantile), color="0.5", linewidth=0.8, linestyle=":")
    ax.axvline(choice.lam, color="tab:green", linewidth=1.2, label=f"chosen λ = {choice.lam:g}")
    if reference:
        ax.axvline(reference, color="tab:red", linewidth=1.0, linestyle="--", label=f"task's λ = {reference:g}")
    ax.set_xlabel("λ (task units)")
    ax.set_ylabel("demonstrated steps clipped (%)")
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    return save_figure(fig, path)
