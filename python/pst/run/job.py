"""The main job behind `train.py`: collect (or reuse) demonstrations, train one policy class in
each problem space and seed, evaluate every trained policy on the same fixed ID/OOD starts,
and write the report.

A run directory holds everything a run produces and is enough to resume it::

    run_config.json     the resolved configuration (a resumed run must match it)
    eval_sets.npz       the fixed evaluation starts
    train/<tag>/seed<k>/ checkpoints of one training (tag: P, T1, T2 or T2-lam<λ>, `pst.run.config.tag`)
    eval/<tag>-seed<k>.json  per-episode records of one evaluation
    results.json, report.md, binned.png, heatmaps.png[, lambda_ablation.png]

Re-running the same command with the same `--out` skips finished trainings and evaluations and
resumes an interrupted training from its last checkpoint.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pst.eval.records import summary
from pst.eval.report import reward_digits, write_report
from pst.eval.sets import load_or_make_eval_sets
from pst.fileio import read_json, write_json_atomic
from pst.provenance import CODE_KEYS, versions
from pst.run.config import RunConfig, resolve_auto
from pst.run.schedule import EvalJob, TrainJob, train_all
from pst.tasks.base import Task
from pst.transforms.locality import AUTO_LAM

if TYPE_CHECKING:
    from pst.data.episode import Episode

Log = Callable[[str], object]


def dataset_path(cfg: RunConfig) -> Path:
    """The run's demonstrations: its `data`, else their cache `<data_dir>/<env>-<demos>-<demo_seed>.mcap`."""
    if cfg.data is not None:
        return Path(cfg.data)
    return Path(cfg.data_dir) / f"{cfg.env}-{cfg.demos}-{cfg.demo_seed}.mcap"


def collect_or_load(cfg: RunConfig, task: Task, log: Log = print) -> list[Episode]:
    """The run's expert demonstrations: read from the cache if there, else collected and cached.

    A cached file must come from the same task, count, seed and task parameters; anything else
    raises ValueError. A run on `data` reads every episode of it.
    """
    from pst.data.dataset import DatasetError, read_dataset

    path = dataset_path(cfg)
    if cfg.data is not None:
        data = read_dataset(path)
        if (data.metadata.task, len(data.episodes)) != (cfg.env, cfg.demos):
            raise ValueError(f"data: {path} no longer holds the {cfg.demos} {cfg.env} episodes this run was made with")
        log(f"data: {len(data.episodes)} demonstrations ({data.metadata.source}) from {path}")
        return data.episodes
    if path.exists():
        try:
            episodes = task.load_demos(cfg.demos, cfg.demo_seed, path)
        except DatasetError as err:
            raise DatasetError(
                f"{err}; it is a cached dataset: delete it to collect the demonstrations again"
            ) from None
        log(f"collect: reusing {len(episodes)} demonstrations from {path}")
        return episodes
    log(f"collect: {cfg.demos} expert demonstrations (seed {cfg.demo_seed}) -> {path}")
    return task.record_demos(cfg.demos, cfg.demo_seed, path)


def resolve_lam(cfg: RunConfig, episodes: Sequence[Episode], task: Task) -> tuple[RunConfig, dict[str, Any] | None]:
    """`cfg` with `auto` in its λ values replaced by `choose_lam` of the run's demonstrations
    `episodes`, and the record of that choice for results.json (the statistic, the share of
    demonstrated steps each name has clipped at the chosen λ and at the task's own λ); `cfg`
    and None when no λ is `auto`."""
    if AUTO_LAM not in cfg.lams:
        return cfg, None
    from pst.transforms.locality import choose_lam, episode_distances

    if cfg.obs == "points":
        # On clouds: the reach of each class's points (`cloud_distances`), not the objects' poses.
        from pst.transforms.point_clouds import PointCloudSpace, cloud_distances

        space = cfg.sensor_space(task)
        assert isinstance(space, PointCloudSpace)
        dist = cloud_distances(space, episodes)
    else:
        dist = episode_distances(episodes, task.layout.entities, task.layout.targets)
    choice = choose_lam(dist)
    lams = resolve_auto(cfg.lams, choice.lam)
    record = {
        **choice.to_dict(),
        "task_lam": task.spec.default_lam,
        "clipped_at_task_lam": {n: float(v) for n, v in zip(dist.names, dist.beyond(task.spec.default_lam))},
    }
    return dataclasses.replace(cfg, lams=lams, auto_lam=choice.lam), record


def check_resumable(run_dir: Path, cfg: RunConfig) -> None:
    """Refuse a run directory that holds a run made with another configuration than `cfg`
    (its λ resolved: `resolve_lam`). Where it runs (device, dataset cache folder, workers) is not
    part of a run's identity. A directory without run_config.json is a new run."""
    path = run_dir / "run_config.json"
    if not path.exists():
        return
    mine = json.loads(json.dumps(cfg.to_dict()))  # tuples as lists, as read back
    stored = read_json(path, "run configuration", expect=dict, hint=f"delete it, or use another --out than {run_dir}")
    where = ("device", "data_dir", "workers")
    diff = sorted(k for k in set(stored) | set(mine) if k not in where and stored.get(k) != mine.get(k))
    if diff:
        raise ValueError(
            f"out: {run_dir} holds a run with another configuration (differs in {', '.join(diff)}); use another --out"
        )


def _check_resumable(run_dir: Path, cfg: RunConfig) -> None:
    """`check_resumable`, then store run_config.json in a new run directory."""
    check_resumable(run_dir, cfg)
    if not (run_dir / "run_config.json").exists():
        write_json_atomic(run_dir / "run_config.json", json.loads(json.dumps(cfg.to_dict())))


def run(
    cfg: RunConfig,
    out: str | Path,
    *,
    task: Task | None = None,
    command: str = "",
    log: Log = print,
    progress: bool = True,
    report: bool = True,
) -> dict[str, Any]:
    """Run (or resume) the main job into the run directory `out`; returns the results.json payload.

    Phases: collect (or reuse) the demonstrations and the evaluation sets; train every
    (space, λ, seed); evaluate each trained policy on the whole set; write the report (unless
    not `report`: a sweep's runs, reported together by `pst report`). `progress`: show progress
    bars (a sweep's runs show none; the sweep has its own). A run on
    a dataset of a task pst does not simulate (`RecordedTask`) trains and stops there: its
    results.json lists the checkpoints and says why nothing was evaluated.
    """
    from pst.device import resolve_device
    from pst.tasks import get_task
    from pst.tasks.recorded import RecordedTask, dataset_task

    if task is None:
        task = dataset_task(cfg.data)[0] if cfg.data is not None else get_task(cfg.env)
    simulated = not isinstance(task, RecordedTask)
    if task.name != cfg.env:
        raise ValueError(f"task: named {task.name!r}, but the run's env is {cfg.env!r}")
    run_dir = Path(out)
    run_dir.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}

    t0 = time.perf_counter()
    episodes = collect_or_load(cfg, task, log)
    # λ from the demonstrations alone, never from the evaluation sets; the stored
    # configuration holds the resolved value, so a resumed run must resolve to the same.
    cfg, lam_choice = resolve_lam(cfg, episodes, task)
    if lam_choice is not None:
        log(f"lam: auto -> {lam_choice['lam']:g}: {lam_choice['rule']} (the task's λ: {lam_choice['task_lam']:g})")
    _check_resumable(run_dir, cfg)
    # Read now, not when results.json is written: the code this invocation trains with is the
    # code it imported at its start, and a commit made while it runs must not be recorded.
    made_with = versions()
    if simulated:
        sets = load_or_make_eval_sets(run_dir / "eval_sets.npz", task, cfg.eval_id, cfg.eval_ood, cfg.eval_seed)
        ood_distance = np.asarray(task.ood_distance(sets.inits), dtype=np.float64)
    timings["collect"] = time.perf_counter() - t0

    jobs = [(space, lam, seed, cfg.tag(space, lam)) for space, lam, seed in cfg.jobs()]

    def eval_path(tag: str, seed: int) -> Path:
        return run_dir / "eval" / f"{tag}-seed{seed}.json"

    def train_dir(tag: str, seed: int) -> Path:
        return run_dir / "train" / tag / f"seed{seed}"

    t0 = time.perf_counter()
    todo = [j for j in jobs if not eval_path(j[3], j[2]).exists()]
    trainings = [
        TrainJob(
            tag,
            seed,
            cfg.space(task, kind, lam),
            train_dir(tag, seed),
            # Scored where it trained, right after (`pst.run.schedule`); the seed of its sampling
            # noise differs per training seed.
            EvalJob(task, sets, ood_distance, cfg.eval_seed + seed, cfg.policy, eval_path(tag, seed), made_with)
            if simulated
            else None,
        )
        for kind, lam, seed, tag in todo
    ]
    workers = 1 if resolve_device(cfg.device).type == "cuda" else cfg.workers
    checkpoints = train_all(
        cfg.train, episodes, trainings, device=cfg.device, workers=workers, log=log, progress=progress
    )
    timings["train_and_evaluate"] = time.perf_counter() - t0
    if not simulated:
        return _trained_only(cfg, run_dir, task, checkpoints, lam_choice, command, made_with, timings, log)

    t0 = time.perf_counter()
    scored = {f"{tag}-seed{seed}": json.loads(eval_path(tag, seed).read_text()) for _, _, seed, tag in jobs}
    records = [r for s in scored.values() for r in s["episodes"]]
    results: dict[str, Any] = {
        "command": command,
        "config": {**cfg.to_dict(), "epochs": cfg.train.epochs},
        "seeds": list(cfg.seeds),
        **_made_with(scored, made_with, run_dir / "results.json"),
        "eval_sets": {"file": "eval_sets.npz", "seed": sets.seed, "n_id": len(sets.id), "n_ood": len(sets.ood)},
        "dataset": str(dataset_path(cfg)),
        **({"lam_choice": lam_choice} if lam_choice is not None else {}),
        "summary": summary(records),
        "timings": timings,
        "timings_note": "wall seconds per phase of the invocation that wrote this file; "
        "a resumed run counts only what it did",
        "episodes": records,
    }
    if report:
        results["figures"] = write_report(run_dir, results, task)
        timings["report"] = time.perf_counter() - t0
    write_json_atomic(run_dir / "results.json", results)
    return results


def _made_with(scored: dict[str, dict[str, Any]], this: dict[str, str], before: Path) -> dict[str, Any]:
    """results.json's `versions`: the versions every result was trained and scored with, where
    their code (`CODE_KEYS`) is the same; else this invocation's, beside `trained_with` and
    `scored_with`, each result's (None: not recorded), so that a run finished or resumed by other
    code does not claim that code made its results. An eval file without them (scored before pst
    recorded them) keeps what the run's earlier results.json (`before`) said of its result."""
    earlier = _attributed(before, list(scored))
    trained = {name: s.get("trained_with") or earlier.get(name) for name, s in scored.items()}
    scorers = {name: s.get("versions") or earlier.get(name) for name, s in scored.items()}
    made = [*trained.values(), *scorers.values()]
    recorded = [{k: m.get(k) for k in CODE_KEYS} for m in made if m is not None]
    if made and len(recorded) == len(made) and all(c == recorded[0] for c in recorded):
        return {"versions": next(iter(scorers.values()))}
    return {"versions": this, "trained_with": trained, "scored_with": scorers}


def _attributed(results_json: Path, names: list[str]) -> dict[str, dict[str, str]]:
    """The versions an earlier results.json gives each of `names` (its `trained_with`'s, else its
    `versions`); empty where there is none or it cannot be read."""
    try:
        results = json.loads(results_json.read_text())
        each, versions = results.get("trained_with") or {}, results["versions"]
    except (OSError, ValueError, KeyError, AttributeError, TypeError):
        return {}
    found = {name: each.get(name) if each else versions for name in names}
    return {name: v for name, v in found.items() if isinstance(v, dict)}


def _trained_only(
    cfg: RunConfig,
    run_dir: Path,
    task: Task,
    checkpoints: dict[tuple[str, int], Path],
    lam_choice: dict[str, Any] | None,
    command: str,
    made_with: dict[str, str],
    timings: dict[str, float],
    log: Log,
) -> dict[str, Any]:
    """results.json of a run that cannot be evaluated: the trainings and why there is no evaluation."""
    from pst.tasks import TASK_NAMES

    reason = (
        f"evaluation skipped: the dataset's task {task.name!r} is not a simulated task pst knows "
        f"({', '.join(TASK_NAMES)}); run the checkpoints on the robot (pst serve, pst.deploy.PolicyRunner)"
    )
    log(reason)
    trainings = []
    for (tag, seed), path in sorted(checkpoints.items()):
        run = json.loads((path.parent / "run.json").read_text())
        losses = run["losses"]
        trainings.append(
            {"tag": tag, "seed": seed, "checkpoint": str(path.relative_to(run_dir)), "final_loss": losses[-1]}
        )
    results: dict[str, Any] = {
        "command": command,
        "config": {**cfg.to_dict(), "epochs": cfg.train.epochs},
        "seeds": list(cfg.seeds),
        "versions": made_with,
        "dataset": str(dataset_path(cfg)),
        **({"lam_choice": lam_choice} if lam_choice is not None else {}),
        "lam": task.spec.default_lam,
        "evaluation": reason,
        "trainings": trainings,
        "timings": timings,
    }
    write_json_atomic(run_dir / "results.json", results)
    return results


def summary_screen(results: dict[str, Any], run_dir: str | Path) -> str:
    """A one-screen summary: ID and OOD mean final reward (± std across seeds) per space; for
    a run without evaluation, its checkpoints and final losses."""
    if "summary" not in results:
        lines = [f"{results['config']['policy']} on {results['config']['env']}: {results['evaluation']}"]
        lines += [
            f"  {t['tag']} seed {t['seed']}: final loss {t['final_loss']:.4g}, {t['checkpoint']}"
            for t in results["trainings"]
        ]
        lines.append(f"results: {Path(run_dir) / 'results.json'}")
        return "\n".join(lines)
    rows = results["summary"]
    width = max(len(r["label"]) for r in rows) + 2
    lines = [
        f"{results['config']['policy']} on {results['config']['env']}: final reward, mean ± std over seeds",
        f"{'space':<{width}}{'seeds':>6}  {'ID':>18}  {'OOD':>18}  {'OOD success':>12}",
    ]
    digits = reward_digits(rows)
    for r in rows:
        cells = []
        for split in ("id", "ood"):
            s = r[split]["final_reward"]
            text = "n/a" if s["mean"] is None else f"{s['mean']:.{digits}f}"
            cells.append(text if s["std"] is None else f"{text} ± {s['std']:.{digits}f}")
        succ = r["ood"]["success"]["mean"]
        lines.append(f"{r['label']:<{width}}{len(r['seeds']):>6}  {cells[0]:>18}  {cells[1]:>18}  {succ:>12.2f}")
    choice = results.get("lam_choice")
    if choice:
        lines.append(
            f"T2's λ = {choice['lam']:g} from the demonstrations (--lam auto); " f"the task's λ: {choice['task_lam']:g}"
        )
    lines.append(f"report: {Path(run_dir) / 'report.md'}")
    return "\n".join(lines)
