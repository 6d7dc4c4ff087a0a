"""How much of the evaluation lies outside what the demonstrations cover, per problem space.

The paper names data coverage of the transformed problem space, |T(X*) \\ T(X̂)|, as what
decides OOD performance; this module estimates it before anything is trained. For one problem
space (P, T1, or T2 at some λ):

1. Transform every demonstrated step into the network's input space (`make_dataset`, the same
   windows training uses, `T_X = T_A = 1`) and standardise it with the statistics of the
   demonstrated inputs (`Normalizer.fit(..., "standard")`, the MLP's normalisation), so that
   distances are in units of the demonstrated spread of each feature.
2. Calibrate a coverage radius on the demonstrations themselves: split the episodes into
   `FOLDS` folds (episode i in fold i mod `FOLDS`) and measure each demonstrated step's
   distance to the nearest step of the other folds; the radius is the `RADIUS_QUANTILE`
   quantile of those distances. A state is *uncovered* when it lies farther from every
   demonstrated step than that: an evaluation state drawn like the demonstrations would be
   uncovered with probability about 1 - `RADIUS_QUANTILE`. Holding out whole episodes keeps a
   step's own neighbours in time from making everything look covered.
3. Transform the evaluation states (each start's initial state, or every state the task's
   scripted expert visits from it) and find each one's nearest demonstrated step with a k-d tree
   (scipy's cKDTree).

A start's uncovered share is the share of its states beyond the radius (0 or 1 for initial
states); a bin's or a split's is the mean over its starts, so every start weighs the same, as
in the binned-reward figure, whose OOD bins (`pst.eval.binning`) and colours this reuses.

Coverage alone always improves as λ shrinks, because a smaller ball merges more states; it
cannot see what merging costs. `inconsistency` is that cost, measured on the demonstrations: the
mean distance between the standardised action targets of each demonstrated step and those of
its `NEIGHBOURS` nearest steps in other folds, divided by the mean distance between the action
targets of random pairs of steps. 0: near states demand the same action (the demonstrator is
recoverable in this space); 1: neighbours are no more alike in their actions than random steps.

`action_gap` asks both halves at once, of the states that matter: along the task's scripted
expert from each evaluation start, the action a nearest-demonstration predictor would take in
the space (the mean action target of the `GAP_NEIGHBOURS` demonstrated steps nearest in the
space's standardised input, brought back to the world frame by the space's inverse) against the
expert's own action, each world action dimension in units of the demonstrated actions' spread.
A space that leaves OOD states uncovered predicts from far, unrelated steps; one that merges
states whose demonstrated actions differ predicts their average: both show as a gap.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from pst.eval.binning import assign_bins, bin_centres, ood_bin_edges
from pst.transforms.observation import Observation

if TYPE_CHECKING:
    from pst.data.episode import Episode
    from pst.eval.sets import EvalSets
    from pst.tasks.base import Task
    from pst.transforms import ProblemSpace
    from pst.transforms.problem_space import Kind

States = Literal["initial", "expert"]
"""Which evaluation states are measured: each start's initial observation, or every
observation of the task's scripted expert run from it (`Task.expert_episodes`)."""
STATES: tuple[States, ...] = ("initial", "expert")

FOLDS = 5
"""Folds of demonstrations (by episode) for the radius and the inconsistency."""
RADIUS_QUANTILE = 0.95
"""Quantile of the held-out nearest-neighbour distances of demonstrated steps that makes the
coverage radius: 5% of held-out demonstrated steps lie beyond it."""
NEIGHBOURS = 8
"""Nearest held-out neighbours whose actions `inconsistency` compares."""
PAIR_SEED = 0
"""Seed of the random pairing that normalises `inconsistency`."""
GAP_NEIGHBOURS = 8
"""Demonstrated steps whose action targets `action_gap`'s predictor averages."""


@dataclass(frozen=True)
class EvalStates:
    """Evaluation states in the world frame and the start each came from.

    Attributes:
        obs: observations with leading `(M,)`.
        start: `(M,)` index of the start (row of `EvalSets.inits`) of each state.
        kind: `initial` or `expert`.
        actions: `(M, D_a)` the expert's world-frame action in each state (`expert` states);
            None for initial states, which have no action (no `action_gap`).
    """

    obs: Observation
    start: np.ndarray
    kind: States
    actions: np.ndarray | None = None


def evaluation_states(task: Task, sets: EvalSets, kind: States = "initial", seed: int = 0) -> EvalStates:
    """The states to measure for every start of `sets`: the env's initial observation
    (`initial`), or each observation of the task's expert from that start (`expert`, seeded
    with `seed`)."""
    inits = sets.inits
    if kind == "initial":
        env = task.make_batch_env(inits)
        try:
            obs = env.reset()
        finally:
            env.close()
        return EvalStates(obs, np.arange(len(inits)), kind)
    if kind == "expert":
        episodes = task.expert_episodes(inits, seed)
        start = np.repeat(np.arange(len(episodes)), [len(e) for e in episodes])
        obs = Observation.concatenate([e.obs for e in episodes])
        return EvalStates(obs, start, kind, np.concatenate([e.actions for e in episodes]))
    raise ValueError(f"states: expected one of {', '.join(STATES)}, got {kind!r}")


@dataclass(frozen=True)
class SpaceCoverage:
    """Coverage of one problem space.

    Attributes:
        label: `P`, `T1`, `T2` or `T2-lam<λ>` (when several λ are compared).
        space: `P`, `T1` or `T2`; lam: T2's λ (None otherwise).
        radius: the coverage radius, standardised units.
        distance: `(M,)` each evaluation state's distance to its nearest demonstrated step.
        per_start: `(n_starts,)` share of each start's states beyond the radius.
        inconsistency: the demonstrations' action inconsistency (module docstring).
        gap: `(n_starts,)` each start's mean action gap (`action_gap`); None for initial states.
    """

    label: str
    space: str
    lam: float | None
    radius: float
    distance: np.ndarray
    per_start: np.ndarray
    inconsistency: float
    gap: np.ndarray | None = None


def standardiser(x: np.ndarray):
    """The map to zero mean and unit std per feature of `x (N, D)`, a feature whose std is
    below 1e-4 only shifted: `Normalizer.fit(x, "standard")`'s rule (pst.policies.normalizer),
    written in numpy so that a diagnostic need not import torch."""
    center, spread = x.mean(axis=0), x.std(axis=0)
    spread = np.where(spread < 1e-4, 1.0, spread)
    return lambda v: (v - center) / spread


def space_coverage(
    episodes: Sequence[Episode],
    space: ProblemSpace,
    states: EvalStates,
    n_starts: int,
    label: str,
    actions: np.ndarray,
    k: int = GAP_NEIGHBOURS,
) -> SpaceCoverage:
    """Coverage of `states` by `episodes` in `space` (module docstring); `space` must have
    `history == chunk == 1`. `actions (N, D)` are the demonstrated steps' standardised action
    targets in one representation shared by every space compared (`coverage` uses T1's), so
    that `inconsistency` asks of every space the same question: does its input determine
    what the demonstrator did? Expert states (with their actions) also get their action gap
    (`action_gap`, `k` neighbours)."""
    from scipy.spatial import cKDTree

    from pst.data.windows import make_dataset

    if (space.history, space.chunk) != (1, 1):
        raise ValueError(
            f"space: coverage compares single states; expected history = chunk = 1, "
            f"got {space.history}, {space.chunk}"
        )
    if len(episodes) < FOLDS:
        raise ValueError(
            f"episodes: need at least {FOLDS} demonstrations to calibrate the coverage radius, " f"got {len(episodes)}"
        )
    data = make_dataset(episodes, space)
    if actions.shape[0] != len(data.x):
        raise ValueError(f"actions: expected one row per demonstrated step ({len(data.x)}), got {actions.shape[0]}")
    normalise = standardiser(data.x)
    x = normalise(data.x)

    fold = data.episode % FOLDS
    nearest = np.empty(len(x))
    neighbour_gap = np.empty(len(x))
    held_k = min(NEIGHBOURS, int(np.bincount(fold, minlength=FOLDS).min()))
    for f in range(FOLDS):
        mine, rest = np.flatnonzero(fold == f), np.flatnonzero(fold != f)
        d, idx = cKDTree(x[rest]).query(x[mine], k=held_k)
        d, idx = d.reshape(len(mine), held_k), rest[idx.reshape(len(mine), held_k)]
        nearest[mine] = d[:, 0]
        neighbour_gap[mine] = np.linalg.norm(actions[idx] - actions[mine, None, :], axis=-1).mean(axis=1)
    radius = float(np.quantile(nearest, RADIUS_QUANTILE))
    pairs = np.random.default_rng(PAIR_SEED).permutation(len(actions))
    random_gap = float(np.linalg.norm(actions - actions[pairs], axis=-1).mean())
    inconsistency = float(neighbour_gap.mean() / random_gap) if random_gap > 0 else 0.0

    tree = cKDTree(x)
    query = normalise(np.asarray(space.transform_obs(states.obs[:, None])))
    distance, _ = tree.query(query, k=1)
    counts = np.bincount(states.start, minlength=n_starts)
    if len(counts) != n_starts or (counts == 0).any():
        raise ValueError(f"states: expected states of every one of the {n_starts} starts")
    uncovered = np.bincount(states.start, weights=(distance > radius).astype(np.float64), minlength=n_starts)
    gap = None
    if states.actions is not None:
        gaps = _gaps(episodes, space, data, tree, query, states, k)
        gap = np.bincount(states.start, weights=gaps, minlength=n_starts) / counts
    return SpaceCoverage(label, space.kind, space.lam, radius, distance, uncovered / counts, inconsistency, gap)


def _gaps(
    episodes: Sequence[Episode], space: ProblemSpace, data, tree, query: np.ndarray, states: EvalStates, k: int
) -> np.ndarray:
    """`(M,)` the action gap of each of `states` (`action_gap`), from the demonstrations' windows
    `data`, their k-d tree `tree` and the states' standardised inputs `query`."""
    if k < 1:
        raise ValueError(f"k: expected at least 1 neighbour, got {k}")
    assert states.actions is not None
    demonstrated = np.concatenate([e.actions for e in episodes])
    spread = demonstrated.std(axis=0)
    spread = np.where(spread < 1e-9, 1.0, spread)
    _, idx = tree.query(query, k=min(k, len(data.x)))
    idx = np.asarray(idx).reshape(len(query), -1)
    predicted = space.inverse_action(states.obs[:, None], data.y[idx].mean(axis=1))[:, 0]
    return np.linalg.norm((predicted - states.actions) / spread, axis=-1)


def action_gap(
    episodes: Sequence[Episode], space: ProblemSpace, expert: Sequence[Episode], k: int = GAP_NEIGHBOURS
) -> np.ndarray:
    """`(n_expert,)` each expert episode's mean action gap in `space` (module docstring): the
    `k`-nearest-demonstration predictor's world-frame action against the expert's, per action
    dimension in units of the demonstrated world actions' std, as a Euclidean norm. `space` must
    have `history == chunk == 1`; `expert` are the task's expert episodes from the measured
    starts (`Task.expert_episodes`); `pst coverage --states expert` reports it per space."""
    if not expert:
        raise ValueError("expert: no expert episodes to measure")
    states = EvalStates(
        Observation.concatenate([e.obs for e in expert]),
        np.repeat(np.arange(len(expert)), [len(e) for e in expert]),
        "expert",
        np.concatenate([e.actions for e in expert]),
    )
    y = _flat_targets(episodes, space)
    gap = space_coverage(episodes, space, states, len(expert), space.kind, standardiser(y)(y), k).gap
    assert gap is not None
    return gap


def _flat_targets(episodes: Sequence[Episode], space: ProblemSpace) -> np.ndarray:
    from pst.data.windows import make_dataset

    y = make_dataset(episodes, space).y
    return y.reshape(len(y), -1)


def space_label(space: str, lam: float | None, lams: Sequence[float]) -> str:
    """`T2-lam300` when several λ are compared, else the space (as run directories tag them)."""
    return f"{space}-lam{lam:g}" if lam is not None and len(lams) > 1 else space


@dataclass(frozen=True)
class CoverageReport:
    """Coverage of the evaluation starts in several problem spaces.

    Attributes:
        spaces: one `SpaceCoverage` per space and λ, in the order asked.
        splits: `(n_starts,)` `id` or `ood` per start; ood_distance: `(n_starts,)`.
        edges: OOD bin edges (`ood_bin_edges` of the whole set); bins: `(n_starts,)` bin of each start.
        states: which states were measured; n_states: how many.
    """

    spaces: list[SpaceCoverage]
    splits: np.ndarray
    ood_distance: np.ndarray
    edges: np.ndarray
    bins: np.ndarray
    states: States
    n_states: int

    def share(self, cov: SpaceCoverage, split: str) -> float:
        """Mean uncovered share of the starts of `split` (`id` or `ood`)."""
        return float(cov.per_start[self.splits == split].mean())

    def gap(self, cov: SpaceCoverage, split: str) -> float | None:
        """Mean action gap of the starts of `split`; None for initial states."""
        return None if cov.gap is None else float(cov.gap[self.splits == split].mean())

    def binned(self, cov: SpaceCoverage) -> np.ndarray:
        """`(n_ood_bins + 1,)` mean uncovered share per bin (0: ID; NaN for an empty bin)."""
        n = len(self.edges)
        counts = np.bincount(self.bins, minlength=n)
        sums = np.bincount(self.bins, weights=cov.per_start, minlength=n)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)

    def to_dict(self) -> dict:
        """JSON values; `uncovered` maps each label to its uncovered OOD share."""
        return {
            "uncovered": {c.label: self.share(c, "ood") for c in self.spaces},
            "uncovered_id": {c.label: self.share(c, "id") for c in self.spaces},
            "inconsistency": {c.label: c.inconsistency for c in self.spaces},
            "action_gap": {c.label: self.gap(c, "ood") for c in self.spaces},
            "action_gap_id": {c.label: self.gap(c, "id") for c in self.spaces},
            "radius": {c.label: c.radius for c in self.spaces},
            "lam": {c.label: c.lam for c in self.spaces},
            "bins": {
                "centres": bin_centres(self.edges).tolist(),
                "starts": np.bincount(self.bins, minlength=len(self.edges)).tolist(),
                "uncovered": {
                    c.label: [None if np.isnan(v) else float(v) for v in self.binned(c)] for c in self.spaces
                },
            },
            "states": self.states,
            "n_states": self.n_states,
            "n_id": int((self.splits == "id").sum()),
            "n_ood": int((self.splits == "ood").sum()),
            "method": {
                "folds": FOLDS,
                "radius_quantile": RADIUS_QUANTILE,
                "neighbours": NEIGHBOURS,
                "gap_neighbours": GAP_NEIGHBOURS,
                "normalisation": "standard",
            },
        }


def coverage(
    task: Task,
    episodes: Sequence[Episode],
    variants: Sequence[tuple[Kind, float | None]],
    sets: EvalSets,
    *,
    states: States = "initial",
    n_ood_bins: int = 5,
    seed: int = 0,
    k: int = GAP_NEIGHBOURS,
) -> CoverageReport:
    """Coverage of `sets`' starts by `episodes` in each `(space, λ)` of `variants` (λ None
    outside T2), with `states` of each start (`evaluation_states`); expert states also get each
    space's action gap (`k` neighbours)."""
    if not variants:
        raise ValueError("spaces: expected at least one problem space")
    if len(episodes) == 0:
        raise ValueError("episodes: the dataset has no episodes")
    lams = sorted({lam for space, lam in variants if space == "T2" and lam is not None})
    measured = evaluation_states(task, sets, states, seed)
    n = len(sets.inits)
    from pst.data.windows import make_dataset

    y = make_dataset(episodes, task.problem_space("T1", None, 1, 1)).y
    y = y.reshape(len(y), -1)
    actions = standardiser(y)(y)
    out = [
        space_coverage(
            episodes, task.problem_space(space, lam, 1, 1), measured, n, space_label(space, lam, lams), actions, k
        )
        for space, lam in variants
    ]
    d = np.asarray(task.ood_distance(sets.inits), dtype=np.float64)
    edges = ood_bin_edges(d, n_ood_bins)
    return CoverageReport(out, sets.splits, d, edges, assign_bins(d, edges), measured.kind, len(measured.start))


def plot_coverage(report: CoverageReport, path: str | os.PathLike, title: str) -> Path:
    """Uncovered share against the normalised distance from the ID manifold: the binned-reward
    figure's axes, bins and colours (`pst.eval.figures.plot_binned`), one line per space."""
    from pst.eval.figures import pyplot, variant_colours
    from pst.fileio import save_figure

    plt = pyplot()
    x = bin_centres(report.edges)
    colours = variant_colours([{"space": c.space, "lam": c.lam} for c in report.spaces])
    fig, ax = plt.subplots(figsize=(5.5, 3.8), layout="constrained")
    for c in report.spaces:
        ax.plot(x, 100 * report.binned(c), marker="o", color=colours[(c.space, c.lam)], label=c.label)
    ax.axvline(0.0, color="0.6", linewidth=0.8, linestyle=":")
    ax.set_xlabel("normalised distance from the ID manifold (0 = ID)")
    ax.set_ylabel(f"{report.states} states uncovered (%)")
    ax.set_ylim(-3, 103)
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    return save_figure(fig, path)
