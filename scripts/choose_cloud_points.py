#!/usr/bin/env python
"""Points per cloud, chosen on validation starts: reads finished `train.py --obs points --spaces T2`
runs that differ only in `--points`, evaluated on validation starts (`--eval-seed 2000`; the
evaluation seed is refused), and prints each N's T2 mean final reward (ID, OOD, both pooled),
its training time per epoch, and the choice: the N of the best pooled mean, or the smallest N
within the task's margin (2 px on rust-pusht, the claims' δ) of it, since a smaller cloud is
cheaper to train and to act on. The last line is the chosen N alone (for scripts).

    python scripts/choose_cloud_points.py runs/val-points-32 runs/val-points-64 runs/val-points-128
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ALLOWED_TO_DIFFER = ("cloud.n_points", "train.policy.cloud_points", "lams", "auto_lam")
"""What the compared runs may differ in: the points per cloud, and the λ each chose from its clouds."""


def _flat(d: dict, prefix: str = "") -> dict:
    out: dict = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


def main() -> int:
    from pst.eval.sets import EVAL_SEED
    from pst.tasks import get_task

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="finished run directories, one per N")
    args = p.parse_args()
    rows = []
    first = None
    for run in args.runs:
        if not (run / "results.json").is_file():
            p.error(f"runs: {run} holds no results.json (not a finished run)")
        results = json.loads((run / "results.json").read_text())
        cfg = results["config"]
        if results["eval_sets"]["seed"] == EVAL_SEED:
            p.error(
                f"runs: {run} was evaluated on the evaluation starts (seed {EVAL_SEED}); choose on validation starts"
            )
        if cfg.get("obs") != "points":
            p.error(f"runs: {run} is not a --obs points run")
        flat = {k: v for k, v in _flat(cfg).items() if k not in ALLOWED_TO_DIFFER}
        first = first or (run, flat)
        if differ := sorted(k for k in flat.keys() | first[1].keys() if flat.get(k) != first[1].get(k)):
            p.error(f"runs: {run} differs from {first[0]} in more than --points: {', '.join(differ)}")
        t2 = [r for r in results["summary"] if r["space"] == "T2"]
        if len(t2) != 1:
            p.error(f"runs: {run} holds {len(t2)} T2 rows; expected one (--spaces T2 at one λ)")
        (t2,) = t2
        n_id, n_ood = t2["id"]["episodes_per_seed"], t2["ood"]["episodes_per_seed"]
        id_, ood = t2["id"]["final_reward"]["mean"], t2["ood"]["final_reward"]["mean"]
        pooled = (id_ * n_id + ood * n_ood) / (n_id + n_ood)
        # Seconds per epoch from the training's own record; not in a run's committed files (the
        # choice does not depend on it).
        train = next((run / "train" / "T2").glob("seed*/run.json"), None)
        record = json.loads(train.read_text()) if train is not None else None
        per_epoch = record["timing"]["train_s"] / record["epochs_completed"] if record else float("nan")
        rows.append((cfg["cloud"]["n_points"], id_, ood, pooled, per_epoch, cfg["env"]))
    rows.sort()
    margin = get_task(rows[0][5]).spec.margin or 0.0
    best = max(r[3] for r in rows)
    chosen = min(r[0] for r in rows if r[3] >= best - margin)
    print(f"{'N':>5}{'ID':>10}{'OOD':>10}{'pooled':>10}{'s/epoch':>9}")
    for n, id_, ood, pooled, per_epoch, _ in rows:
        print(f"{n:>5}{id_:>10.2f}{ood:>10.2f}{pooled:>10.2f}{per_epoch:>9.2f}")
    print(f"chosen: N = {chosen} (best pooled {best:.2f}; smallest N within {margin:g} of it)")
    print(chosen)
    return 0


if __name__ == "__main__":
    sys.exit(main())
