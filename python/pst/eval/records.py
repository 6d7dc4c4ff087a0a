"""Per-episode records (results.json's `episodes`) and what every table reads from them: the
variants run, a selection, per-seed means and the summary across seeds."""

from __future__ import annotations

from typing import Any

import numpy as np

from pst.eval.binning import across_seeds
from pst.eval.rollout import RolloutResult
from pst.eval.sets import EvalSets

SPACES = ("P", "T1", "T2")
"""The paper's problem spaces, in its order (baseline first)."""

REAL_WORLD_TASK = "aloha-pusht"
"""pst's stand-in for the paper's real-robot PushT: its runs get the real-world table and claims."""

POLICY_NAMES = {"mlp": "MLP", "diffusion": "DP"}
"""The paper's names of the policy classes (rows of the statistics figure)."""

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

REQUIRED_KEYS = EPISODE_KEYS[:-2]
"""The keys a record must hold to be reported: results.json files written before the real-world
metrics existed lack the last two, which `REAL_WORLD_METRICS` derive from the distances."""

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
            "relative_distance_moved": relative_moved(result.initial_distance[i], result.final_distance[i]),
        }
        for i in range(n)
    ]


def relative_moved(initial: float, final: float) -> float:
    """`(initial - final) / initial`, 0 where `initial` is 0."""
    return float((initial - final) / initial) if initial > 0 else 0.0


REAL_WORLD_METRICS = (
    ("final_distance", "mean dist. at termination", lambda r: r["final_distance"]),
    ("distance_moved", "mean dist. moved towards goal", lambda r: r["initial_distance"] - r["final_distance"]),
    (
        "relative_distance_moved",
        "mean rel. dist. moved towards goal",
        lambda r: relative_moved(r["initial_distance"], r["final_distance"]),
    ),
)
"""The paper's real-world table (its PushT-Real evaluation): record key, row label, and the value
from a record's distances (so results.json files written before the keys existed render too)."""


def _space_order(space: str) -> int:
    return SPACES.index(space) if space in SPACES else len(SPACES)


def variants(records: list[dict]) -> list[tuple[str, float | None]]:
    """The `(space, lam)` pairs present, in the paper's order (P, T1, T2 by increasing λ)."""
    found = {(r["space"], r["lam"]) for r in records}
    return sorted(found, key=lambda v: (_space_order(v[0]), v[0], -1.0 if v[1] is None else v[1]))


def variant_label(space: str, lam: float | None, records: list[dict]) -> str:
    """`T2` alone when the run has one λ for it, `T2 λ=150` when it ablates several."""
    lams = {r["lam"] for r in records if r["space"] == space}
    return f"{space} λ={lam:g}" if lam is not None and len(lams) > 1 else space


def select(records: list[dict], space: str, lam: float | None, split: str | None = None) -> list[dict]:
    """The records of one `(space, lam)`, on `split` (`id`, `ood`; None: both)."""
    return [r for r in records if r["space"] == space and r["lam"] == lam and (split is None or r["split"] == split)]


def per_seed_means(rows: list[dict], metric: str) -> np.ndarray:
    """`(S,)` each seed's mean of `metric` over its records in `rows`, seeds in increasing order."""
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
        rows = select(records, space, lam)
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
                mean, std = across_seeds(per_seed_means(split_rows, metric)) if split_rows else (np.nan, np.nan)
                entry[split][metric] = {"mean": _finite_or_none(mean), "std": _finite_or_none(std)}
        out.append(entry)
    return out
