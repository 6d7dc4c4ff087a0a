"""`pst sweep`: a grid of the main job, one training and its evaluation per run, on a local
process pool (default) or on Ray; every run is resumable and is skipped once finished.

A sweep directory::

    sweep.json        the index: the spec and each invocation (command, git commit, backend), and
                      per run its configuration, state, attempts (a failed first attempt's
                      error), versions and git commit
    data/             the demonstrations, one dataset per (task, count, demonstration seed), shared
    runs/<name>/      one run directory of `pst.run.job.run` holding one space, λ and seed:
                      run_config.json, eval_sets.npz, train/, eval/, results.json;
                      running.json while a worker runs it, error.json once it failed twice
    report.md, *.png  `pst report` of every finished run, written at the end of each invocation
    sweep.lock        while an invocation runs (a second one in the same directory is refused)

A run is named `<env>-<policy>-<tag>-seed<k>-demo<d>-eval<e>`, its tag `P`, `T1`, `T2-lam<λ>` or
`T2-lamauto` (T2 at the λ of its demonstrations, `--lam auto`), so a name never depends on what
else the sweep holds: a grid grows by re-running with longer lists into the same directory.
"""

from __future__ import annotations

import dataclasses
import json
import os
import socket
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pst.eval.sets import EVAL_SEED
from pst.fileio import write_json_atomic
from pst.provenance import git_commit
from pst.run.config import SPACES, Device, RunConfig, make_run_config, tag
from pst.run.index import ERROR, INDEX, RESULTS, RUNNING, damaged_results, lock, mark_done, read_index
from pst.run.job import Log, check_resumable, collect_or_load, dataset_path, resolve_lam
from pst.run.pool import NotRun, ProcessPool
from pst.run.schedule import worker_threads
from pst.transforms.locality import AUTO_LAM

if TYPE_CHECKING:
    from pst.policies.config import PolicyType
    from pst.tasks.base import Task
    from pst.train.config import Profile, TrainConfig
    from pst.transforms.problem_space import Kind

ATTEMPTS = 2
"""A failed run is tried once more (after the others were started); then it is reported failed."""


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs: every combination of its lists. None: each policy's profile decides
    (as in train.py). Field names are `pst sweep`'s flags and a spec file's keys (`-` as `_`)."""

    env: tuple[str, ...]
    policy: tuple[PolicyType, ...] = ("mlp",)
    spaces: tuple[Kind, ...] = SPACES
    seeds: tuple[int, ...] | None = None
    lam: tuple[float | str, ...] | None = None
    demo_seed: tuple[int, ...] = (0,)
    eval_seed: tuple[int, ...] = (EVAL_SEED,)
    profile: Profile = "default"
    epochs: int | None = None
    demos: int | None = None
    eval_id: int | None = None
    eval_ood: int | None = None

    def to_dict(self) -> dict[str, Any]:
        plain: dict[str, Any] = json.loads(json.dumps(dataclasses.asdict(self)))
        return plain


@dataclass(frozen=True)
class SweepRun:
    """One run of a sweep: its directory name and its configuration (one space, λ and seed).
    `config` keeps `auto` in its λ until `resolve_lam`, as a run resolves it itself."""

    name: str
    config: RunConfig

    @property
    def space(self) -> str:
        return self.config.spaces[0]

    @property
    def lam(self) -> float | str | None:
        return self.config.lams[0] if self.space == "T2" else None


def expand(
    spec: SweepSpec,
    data_dir: str | os.PathLike,
    *,
    device: Device = "auto",
    tasks: Mapping[str, Task] | None = None,
    bases: Mapping[PolicyType, TrainConfig] | None = None,
) -> list[SweepRun]:
    """Every run of `spec`, its configuration resolved as train.py resolves one (`make_run_config`).

    `tasks` and `bases` stand in for `pst.tasks.get_task(env)` and a policy's paper configuration
    (e.g. a toy task and a tiny network in tests)."""
    tasks, bases = tasks or {}, bases or {}
    runs = []
    for env in spec.env:
        for policy in spec.policy:
            for demo_seed in spec.demo_seed:
                for eval_seed in spec.eval_seed:
                    common: dict[str, Any] = dict(
                        epochs=spec.epochs,
                        demos=spec.demos,
                        eval_id=spec.eval_id,
                        eval_ood=spec.eval_ood,
                        demo_seed=demo_seed,
                        eval_seed=eval_seed,
                        device=device,
                        data_dir=str(data_dir),
                        workers=1,
                        task=tasks.get(env),
                        base=bases.get(policy),
                    )
                    grid = make_run_config(
                        env, policy, spec.profile, spaces=spec.spaces, lams=spec.lam, seeds=spec.seeds, **common
                    )
                    for space in grid.spaces:
                        for lam in grid.lams if space == "T2" else (None,):
                            for seed in grid.seeds:
                                cfg = make_run_config(
                                    env,
                                    policy,
                                    spec.profile,
                                    spaces=(space,),
                                    lams=None if lam is None else (lam,),
                                    seeds=(seed,),
                                    **common,
                                )
                                # λ is always named: the grid can grow by more λ into this directory.
                                name = f"{env}-{policy}-{tag(space, lam, name_lam=True)}-seed{seed}-demo{demo_seed}-eval{eval_seed}"
                                runs.append(SweepRun(name, cfg))
    return runs


def _task(cfg: RunConfig, tasks: Mapping[str, Task]) -> Task:
    from pst.tasks import get_task

    return tasks.get(cfg.env) or get_task(cfg.env)


def prepare(
    runs: list[SweepRun], *, tasks: Mapping[str, Task] | None = None, log: Log = print
) -> list[tuple[SweepRun, RunConfig]]:
    """Collect (or reuse) each dataset once and resolve every run's λ with it; a run's resolved
    configuration is what its run_config.json holds. A T2 run at a given λ equal to the `auto` λ
    of the same data and seed is left out: T2-lamauto is that run."""
    tasks = tasks or {}
    by_data: dict[Path, list[SweepRun]] = {}
    for r in runs:
        by_data.setdefault(dataset_path(r.config), []).append(r)
    resolved = []
    for group in by_data.values():
        task = _task(group[0].config, tasks)
        episodes = collect_or_load(group[0].config, task, log)
        resolved += [(r, resolve_lam(r.config, episodes, task)[0]) for r in group]

    def twin(c: RunConfig) -> tuple:
        return (c.env, c.policy, c.demo_seed, c.eval_seed, c.seeds, c.spaces, c.lams)

    auto = {twin(cfg) for r, cfg in resolved if r.lam == AUTO_LAM}
    kept = []
    for r, cfg in resolved:
        if r.lam not in (None, AUTO_LAM) and twin(cfg) in auto:
            log(f"sweep: {r.name} is T2 at the auto λ ({cfg.lams[0]:g}) of its data: run once, as T2-lamauto")
            continue
        kept.append((r, cfg))
    return kept


def _run_one(cfg: RunConfig, run_dir: str, threads: int, task: Task | None, command: str) -> dict[str, Any]:
    """One run in a worker (a pool process or a Ray task): `pst.run.job.run` without figures."""
    import torch

    from pst.run import job

    torch.set_num_threads(threads)
    out = Path(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    marker = out / RUNNING
    write_json_atomic(marker, {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()})
    t0 = time.perf_counter()
    try:
        results = job.run(cfg, out, task=task, command=command, log=lambda *_: None, progress=False, report=False)
    finally:
        marker.unlink(missing_ok=True)
    row = results["summary"][0]
    return {
        "seconds": time.perf_counter() - t0,
        "id": row["id"]["final_reward"]["mean"],
        "ood": row["ood"]["final_reward"]["mean"],
    }


class _Ray:
    """Each run a Ray task asking for `threads` CPUs and `gpus` GPUs; `address` `auto` joins the
    local Ray if one runs, else starts one; any other address joins that cluster. A Ray already
    initialised in this process (`ray.init` by the caller) is used as it is. Submits and waits as
    `pst.run.pool.ProcessPool` does."""

    def __init__(self, address: str, threads: int, gpus: float):
        try:
            import ray
        except ImportError:
            raise ValueError("ray: Ray is not installed; pip install 'pst[ray]' (or ray), or leave out --ray") from None
        if not ray.is_initialized():
            if address == "auto":
                try:
                    ray.init(address="auto")
                except ConnectionError:
                    # Ray runs its workers at nice 15 unless told otherwise: behind anything else on
                    # the machine, a training would crawl.
                    ray.init(include_dashboard=False, _system_config={"worker_niceness": 0})
            else:
                ray.init(address=address)
        self.ray = ray
        self.resources: dict[str, Any] = dict(num_cpus=threads, num_gpus=gpus, max_retries=0)

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        return self.ray.remote(**self.resources)(fn).remote(*args)

    def wait(self, handles: list, timeout: float) -> list[tuple[Any, Any, BaseException | None]]:
        ready, _ = self.ray.wait(list(handles), num_returns=len(handles), timeout=timeout)
        out: list[tuple[Any, Any, BaseException | None]] = []
        for ref in ready:
            try:
                out.append((ref, self.ray.get(ref), None))
            except self.ray.exceptions.RayTaskError as err:
                out.append((ref, None, err.cause if isinstance(err.cause, BaseException) else err))
            except self.ray.exceptions.RayError as err:  # a worker or node died
                out.append((ref, None, err))
        return out

    def close(self, terminate: bool = False) -> None:
        # Ray's tasks belong to its cluster: a Ray this process started stops with it.
        pass


@dataclass(frozen=True)
class SweepOutcome:
    """What one invocation of a sweep did: run names finished now, skipped (finished before), failed."""

    done: tuple[str, ...]
    skipped: tuple[str, ...]
    failed: tuple[str, ...]


def _entry(r: SweepRun, cfg: RunConfig) -> dict[str, Any]:
    return {
        "dir": f"runs/{r.name}",
        "env": cfg.env,
        "policy": cfg.policy,
        "space": r.space,
        "lam": r.lam,
        "resolved_lam": cfg.lams[0] if r.space == "T2" else None,
        "seed": cfg.seeds[0],
        "demo_seed": cfg.demo_seed,
        "eval_seed": cfg.eval_seed,
        "config": json.loads(json.dumps(cfg.to_dict())),
        "state": "pending",
        "attempts": 0,
    }


def run_sweep(
    spec: SweepSpec,
    out: str | os.PathLike,
    *,
    ray: str | None = None,
    workers: int | None = None,
    threads: int | None = None,
    device: Device = "auto",
    data_dir: str | os.PathLike | None = None,
    tasks: Mapping[str, Task] | None = None,
    bases: Mapping[PolicyType, TrainConfig] | None = None,
    command: str = "",
    log: Log = print,
    progress: bool = True,
    report: bool = True,
) -> SweepOutcome:
    """Run (or resume) every run of `spec` into the sweep directory `out`.

    Runs whose results.json exists are skipped; the others run on a process pool of `workers`
    processes (default: one per core, 1 on CUDA) with `threads` torch threads each (default: the
    cores shared out, `pst.run.schedule.worker_threads`), or, with `ray` (`auto` or a cluster's
    address), as Ray tasks asking for `threads` (default 1) CPUs and, on CUDA, one GPU each. A run
    that fails is tried once more after the others were started; a second failure is recorded in
    its error.json and sweep.json, and the others go on. One line per finished run and one bar
    with the ETA (`progress`). `report`: write `pst report` of every finished run into `out`.
    `data_dir`: the demonstrations' cache (default: `out/data`).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = tasks or {}
    data_dir = out / "data" if data_dir is None else data_dir
    runs = prepare(expand(spec, data_dir, device=device, tasks=tasks, bases=bases), tasks=tasks, log=log)
    # Every stored run must be the same run before any work starts: a changed flag is refused
    # here, once, instead of failing each of its runs.
    for r, cfg in runs:
        check_resumable(out / "runs" / r.name, cfg)
    with lock(out):
        return _run(runs, spec, out, ray, workers, threads, device, tasks, command, log, progress, report)


def _run(
    runs: list[tuple[SweepRun, RunConfig]],
    spec: SweepSpec,
    out: Path,
    ray: str | None,
    workers: int | None,
    threads: int | None,
    device: Device,
    tasks: Mapping[str, Task],
    command: str,
    log: Log,
    progress: bool,
    report: bool,
) -> SweepOutcome:
    """`run_sweep` once its runs are resolved and checked and its directory locked."""
    from tqdm.auto import tqdm

    from pst.device import resolve_device

    cuda = resolve_device(device).type == "cuda"
    if ray is None:
        workers = workers or (1 if cuda else os.cpu_count() or 1)
        threads = threads or worker_threads(workers)
        backend: ProcessPool | _Ray = ProcessPool(workers, threads)
        where = f"process pool: {workers} run(s) at once, {threads} torch thread(s) each"
    else:
        threads = threads or 1
        backend = _Ray(ray, threads, 1.0 if cuda else 0.0)
        where = f"Ray ({ray}): each run asks for {threads} CPU(s)" + (" and 1 GPU" if cuda else "")

    index = read_index(out)
    index["spec"] = spec.to_dict()
    index["invocations"].append(
        {
            "command": command,
            "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "git": git_commit(),
            "backend": where,
        }
    )
    entries: dict[str, dict[str, Any]] = index["runs"]
    for r, cfg in runs:
        entry = entries.setdefault(r.name, _entry(r, cfg))
        entry["config"] = _entry(r, cfg)["config"]

    def save() -> None:
        write_json_atomic(out / INDEX, index)

    write = tqdm.write if progress else log

    def finished(r: SweepRun) -> bool:
        run_dir = out / "runs" / r.name
        damaged = damaged_results(run_dir)
        if damaged is not None:
            # Kept beside the run, not deleted: nothing the user had is lost.
            aside = (run_dir / RESULTS).replace(run_dir / f"{RESULTS}.damaged")
            write(f"sweep: {damaged}; kept as {aside}, the run runs again")
        return (run_dir / RESULTS).exists()

    before = {r.name: finished(r) for r, _ in runs}
    skipped = [r for r, _ in runs if before[r.name]]
    todo = [(r, cfg) for r, cfg in runs if not before[r.name]]
    for r in skipped:
        mark_done(entries[r.name], out / "runs" / r.name)
    save()
    write(f"sweep: {len(runs)} runs, {len(skipped)} finished before, {len(todo)} to run; {where}")
    bar = tqdm(
        total=len(runs), initial=len(skipped), desc="sweep", unit="run", dynamic_ncols=True, disable=not progress
    )

    def submit(r: SweepRun, cfg: RunConfig, *, attempt: bool = True) -> Any:
        run_dir = out / "runs" / r.name
        (run_dir / ERROR).unlink(missing_ok=True)
        entries[r.name]["attempts"] += attempt
        entries[r.name]["state"] = "submitted"
        return backend.submit(_run_one, cfg, str(run_dir), threads, tasks.get(cfg.env), f"{command}  # run {r.name}")

    done: list[str] = []
    failed: list[str] = []
    for r, _ in todo:
        entries[r.name]["attempts"] = 0  # counted per invocation: a re-run tries a failed run twice again
    interrupted = True  # until the loop ends by itself: then the pool waits, else it stops its workers
    try:
        pending = {submit(r, cfg): (r, cfg) for r, cfg in todo}
        save()
        while pending:
            for handle, value, err in backend.wait(list(pending), timeout=1.0):
                r, cfg = pending.pop(handle)
                entry = entries[r.name]
                if err is None:
                    mark_done(entry, out / "runs" / r.name)
                    entry["seconds"] = value["seconds"]
                    done.append(r.name)
                    bar.update(1)
                    write(
                        f"[{len(skipped) + len(done)}/{len(runs)}] {r.name}: final reward ID {value['id']:.4g}, "
                        f"OOD {value['ood']:.4g} ({value['seconds']:.0f} s)"
                    )
                elif isinstance(err, NotRun):
                    # Another run's worker died and the pool with it: this run lost nothing but time.
                    write(f"sweep: {r.name} was stopped by another run's dead worker; submitted again")
                    pending[submit(r, cfg, attempt=False)] = (r, cfg)
                elif entry["attempts"] < ATTEMPTS:
                    # Kept in the index: a result that needed a second attempt says why.
                    entry.setdefault("failed_attempts", []).append(_one_line(err))
                    write(f"sweep: {r.name} failed ({_one_line(err)}); trying it once more")
                    pending[submit(r, cfg)] = (r, cfg)
                else:
                    entry.update(state="failed", error=_one_line(err))
                    # A worker that died left its marker: the run is failed, not interrupted.
                    (out / "runs" / r.name / RUNNING).unlink(missing_ok=True)
                    write_json_atomic(
                        out / "runs" / r.name / ERROR,
                        {"error": _one_line(err), "attempts": entry["attempts"], "traceback": _traceback(err)},
                    )
                    failed.append(r.name)
                    bar.update(1)
                    count = len(skipped) + len(done) + len(failed)
                    write(f"[{count}/{len(runs)}] {r.name}: FAILED twice: {_one_line(err)}")
                save()
        interrupted = False
    finally:
        bar.close()
        backend.close(terminate=interrupted)
        save()
    write(
        f"sweep: {len(done)} run(s) finished now, {len(skipped)} before, {len(failed)} failed"
        + (f" (pst sweep --status {out}; their error.json)" if failed else "")
    )
    if report and (done or skipped):
        from pst.eval.report import report_runs

        paths = report_runs([out / "runs"], out, tasks=dict(tasks))
        write(f"report: {paths['report']}")
    return SweepOutcome(tuple(done), tuple(r.name for r in skipped), tuple(failed))


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0] if text else ''}".rstrip(": ")


def _traceback(err: BaseException) -> str:
    return "".join(traceback.format_exception(type(err), err, err.__traceback__))
