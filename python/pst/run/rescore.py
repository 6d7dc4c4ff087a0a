"""Another draw of evaluation starts for finished runs (`pst rescore`): every trained policy of a
run scored again, without training, on starts drawn with another seed by the same samplers at
the same sizes, into a run directory of its own.

A verdict on one draw of starts says how the policies did on those starts; the same trainings
scored on a second draw say how much of it was the draw. The rescored run's results.json is a
run's like any other (its `config.eval_seed` the new seed), so `pst report` groups it as another
experiment of the same recipe and the paper's claims give each verdict on both draws
(`pst.eval.claims.second_draws`). The directory::

    eval_sets.npz            the new draw of starts
    eval/<tag>-seed<k>.json  per-episode records, one per training (skipped when present: resumable)
    results.json             `rescored_from` names the run whose trainings were scored
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pst.eval.records import summary
from pst.eval.sets import VALIDATION_SEED, load_or_make_eval_sets
from pst.fileio import read_json, write_json_atomic
from pst.provenance import versions
from pst.run.schedule import EvalJob, score

if TYPE_CHECKING:
    from pst.tasks.base import Task

Log = Callable[[str], object]


def _trainings(src: Path) -> list[tuple[str, dict[str, Any], Path]]:
    """`(tag, run.json, checkpoint)` of every training of run directory `src`, each finished."""
    from pst.train import CHECKPOINT_NAME, RUN_JSON_NAME

    found = []
    for train_dir in sorted((src / "train").glob("*/seed*")):
        run_json = read_json(train_dir / RUN_JSON_NAME, "training record", expect=dict)
        if run_json.get("status") != "finished":
            raise ValueError(f"run: {train_dir} has not finished training; finish the run first (re-run its command)")
        found.append((train_dir.parent.name, run_json, train_dir / CHECKPOINT_NAME))
    if not found:
        raise ValueError(f"run: {src} holds no trainings (train/<tag>/seed<k>/); rescore a run directory of train.py")
    return found


def rescore(
    src: str | Path,
    eval_seed: int,
    out: str | Path,
    *,
    device: str = "auto",
    log: Log = print,
    command: str = "",
    task: Task | None = None,
) -> dict[str, Any]:
    """Score every training of run directory `src` on the evaluation starts of `eval_seed` into
    `out`; returns the results.json payload written there. Refuses the run's own evaluation
    seed (the same starts) and the validation seed (the starts recipes are chosen on). `task`
    stands in for the run's task (`pst.tasks.get_task`)."""
    from pst.device import resolve_device
    from pst.tasks import get_task

    src, out = Path(src), Path(out)
    before = read_json(src / "results.json", "run results", expect=dict, hint="finish the run first")
    cfg = before["config"]
    if eval_seed == cfg.get("eval_seed"):
        raise ValueError(f"eval_seed: {eval_seed} is the seed {src} was scored on; give another")
    if eval_seed == VALIDATION_SEED:
        raise ValueError(f"eval_seed: {eval_seed} is VALIDATION_SEED, the starts recipes are chosen on; give another")
    if src.resolve() == out.resolve():
        raise ValueError(f"out: {out} is the run itself; rescore into a directory of its own")
    task = task or get_task(cfg["env"])
    out.mkdir(parents=True, exist_ok=True)
    sets = load_or_make_eval_sets(out / "eval_sets.npz", task, cfg["eval_id"], cfg["eval_ood"], eval_seed)
    ood_distance = np.asarray(task.ood_distance(sets.inits), dtype=np.float64)
    made_with = versions()
    dev = str(resolve_device(device))
    scored: dict[str, dict[str, Any]] = {}
    t0 = time.perf_counter()
    for tag, run_json, checkpoint in _trainings(src):
        seed = int(run_json["seed"])
        name = f"{tag}-seed{seed}"
        path = out / "eval" / f"{name}.json"
        if not path.exists():
            log(f"rescore: {name} on {len(sets.id)} ID + {len(sets.ood)} OOD starts of seed {eval_seed}")
            ev = EvalJob(task, sets, ood_distance, eval_seed + seed, cfg["policy"], path, made_with)
            space, lam = run_json["space"]["kind"], run_json["space"]["lam"]
            score(ev, checkpoint, space, lam, seed, run_json["versions"], dev, progress=False)
        scored[name] = read_json(path, "evaluation records", expect=dict)
    records = [r for s in scored.values() for r in s["episodes"]]
    results = {
        "command": command,
        "config": {**cfg, "eval_seed": eval_seed},
        "seeds": before.get("seeds", sorted({r["seed"] for r in records})),
        "rescored_from": str(src),
        "versions": dict(made_with),
        "trained_with": {name: s["trained_with"] for name, s in scored.items()},
        "scored_with": {name: s["versions"] for name, s in scored.items()},
        "eval_sets": {"file": "eval_sets.npz", "seed": sets.seed, "n_id": len(sets.id), "n_ood": len(sets.ood)},
        **({"lam_choice": before["lam_choice"]} if before.get("lam_choice") else {}),
        "summary": summary(records),
        "timings": {"rescore": time.perf_counter() - t0},
        "episodes": records,
    }
    write_json_atomic(out / "results.json", results)
    return results


def run_directories(paths: list[Path]) -> list[Path]:
    """The run directories of `paths`: a run directory itself, or each of a sweep's runs."""
    found: list[Path] = []
    for p in paths:
        if (p / "sweep.json").is_file():
            found += sorted(d for d in (p / "runs").iterdir() if (d / "results.json").is_file())
        elif (p / "results.json").is_file():
            found.append(p)
        else:
            raise ValueError(f"runs: {p} is neither a finished run directory nor a sweep directory")
    return found
