"""`pst sweep`: a grid of the main job, one training and its evaluation per run, on a local
process pool (default) or on Ray; every run is resumable and is skipped once finished.

A sweep directory::

    sweep.json        the index: the spec and each invocation (command, git commit, backend), and
                      per run its configuration, state, attempts (a failed first attempt's
                      error), versions and git commit
    data/             the demonstrations, one dataset per (task, count, demonstration seed), shared
    runs/<name>/      one run directory of `pst.pipeline.run` holding one space, λ and seed:
                      run_config.json, eval_sets.npz, train/, eval/, results.json;
                      running.json while a worker runs it, error.json once it failed twice
    report.md, *.png  `pst report` of every finished run, written at the end of each invocation
    sweep.lock        while an invocation runs (a second one in the same directory is refused)

A run is named `<env>-<policy>-<tag>-seed<k>-demo<d>-eval<e>`, its tag `P`, `T1`, `T2-lam<λ>` or
`T2-lamauto` (T2 at the λ of its demonstrations, `--lam auto`), so a name never depends on what
else the sweep holds: a grid grows by re-running with longer lists into the same directory.
"""

from __future__ import annotations

import contextlib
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

from pst.fileio import read_json, write_json_atomic
from pst.pipeline import (
    POLICIES,
    PROFILES,
    SPACES,
    Device,
    Profile,
    RunConfig,
    check_resumable,
    collect_or_load,
    dataset_path,
    git_commit,
    make_run_config,
    resolve_lam,
    worker_threads,
)
from pst.transforms.locality import AUTO_LAM

if TYPE_CHECKING:
    from pst.tasks.base import Task
    from pst.train.config import PolicyType, TrainConfig
    from pst.transforms.problem_space import Kind

INDEX = "sweep.json"
RUNNING = "running.json"
ERROR = "error.json"
LOCK = "sweep.lock"
RESULTS = "results.json"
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
    eval_seed: tuple[int, ...] = (1000,)
    profile: Profile = "default"
    epochs: int | None = None
    demos: int | None = None
    eval_id: int | None = None
    eval_ood: int | None = None

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(dataclasses.asdict(self)))


def _names(choices: tuple[str, ...]) -> Callable[[str], tuple[str, ...]]:
    def parse(text: str) -> tuple[str, ...]:
        names = tuple(x.strip() for x in text.split(",") if x.strip())
        bad = [n for n in names if n not in choices]
        if not names or bad or len(set(names)) != len(names):
            raise ValueError(f"expected distinct names from {', '.join(choices)}, got {text!r}")
        return names

    return parse


def _integers(text: str) -> tuple[int, ...]:
    """`3,5,9`, `0-7` (both ends included) or a mix: distinct non-negative integers."""
    values: list[int] = []
    for part in (x.strip() for x in text.split(",") if x.strip()):
        low, sep, high = part.partition("-")
        try:
            values += range(int(low), int(high) + 1) if sep else [int(part)]
        except ValueError:
            raise ValueError(f"expected integers or ranges like 0-7, got {text!r}") from None
    if not values or min(values) < 0 or len(set(values)) != len(values):
        raise ValueError(f"expected distinct non-negative integers, got {text!r}")
    return tuple(values)


def _seeds(text: str) -> tuple[int, ...]:
    """As train.py's `--seeds`: a count N (seeds 0..N-1), else a list or ranges."""
    values = _integers(text)
    if text.strip().isdigit():
        if values[0] < 1:
            raise ValueError(f"expected a seed count >= 1, a list or a range, got {text!r}")
        return tuple(range(values[0]))
    return values


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise ValueError(f"expected a positive integer, got {text!r}")
    return value


def _one_of(choices: tuple[str, ...]) -> Callable[[str], str]:
    def parse(text: str) -> str:
        if text not in choices:
            raise ValueError(f"expected one of {', '.join(choices)}, got {text!r}")
        return text

    return parse


def _spec_parsers() -> dict[str, Callable[[str], Any]]:
    from pst.cli import lam_values
    from pst.tasks import TASK_NAMES

    def lam(text: str) -> tuple[float | str, ...]:
        try:
            return lam_values(text)
        except Exception as err:  # argparse's ArgumentTypeError
            raise ValueError(str(err)) from None

    return {
        "env": _names(TASK_NAMES),
        "policy": _names(POLICIES),
        "spaces": _names(SPACES),
        "seeds": _seeds,
        "lam": lam,
        "demo_seed": _integers,
        "eval_seed": _integers,
        "profile": _one_of(PROFILES),
        "epochs": _positive,
        "demos": _positive,
        "eval_id": _positive,
        "eval_ood": _positive,
    }


SPEC_KEYS = tuple(f.name for f in dataclasses.fields(SweepSpec))


def parse_spec(values: Mapping[str, Any], *, env_names: tuple[str, ...] | None = None) -> SweepSpec:
    """A `SweepSpec` from flag values or a spec file's table: each value a string as on the
    command line (`"0-7"`, `"P,T2"`), a number, or a list of them. Keys are the flags' names with
    `-` or `_`. `env_names`: the task names accepted (default: `pst.tasks.TASK_NAMES`)."""
    parsers = _spec_parsers()
    if env_names is not None:
        parsers["env"] = _names(env_names)
    fields: dict[str, Any] = {}
    for key, value in values.items():
        name = key.replace("-", "_")
        if name not in parsers:
            raise ValueError(
                f"{key}: not a sweep key; expected one of {', '.join(k.replace('_', '-') for k in SPEC_KEYS)}"
            )
        if isinstance(value, bool) or not isinstance(value, (str, int, float, list)):
            raise ValueError(f"{key}: expected a string, a number or a list, got {value!r}")
        text = ",".join(str(v) for v in value) if isinstance(value, list) else str(value)
        try:
            fields[name] = parsers[name](text)
        except ValueError as err:
            raise ValueError(f"{key}: {err}") from None
    if "env" not in fields:
        raise ValueError("env: a sweep needs at least one task (--env, or env in the spec file)")
    return SweepSpec(**fields)


def read_spec_file(path: str | os.PathLike) -> dict[str, Any]:
    """The table of a TOML spec file (`pst sweep SPEC.toml`), its keys the flags' names."""
    import tomllib

    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"spec: {path} is not a TOML file ({err})") from None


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
                            tag = space if lam is None else f"T2-lam{lam if lam == AUTO_LAM else format(lam, 'g')}"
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
                                name = f"{env}-{policy}-{tag}-seed{seed}-demo{demo_seed}-eval{eval_seed}"
                                runs.append(SweepRun(name, cfg))
    return runs


def _task(cfg: RunConfig, tasks: Mapping[str, Task]) -> Task:
    from pst.tasks import get_task

    return tasks.get(cfg.env) or get_task(cfg.env)


def prepare(
    runs: list[SweepRun], *, tasks: Mapping[str, Task] | None = None, log=print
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
    """One run in a worker (a pool process or a Ray task): `pst.pipeline.run` without figures."""
    import torch

    from pst import pipeline

    torch.set_num_threads(threads)
    out = Path(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    marker = out / RUNNING
    write_json_atomic(marker, {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()})
    t0 = time.perf_counter()
    try:
        results = pipeline.run(cfg, out, task=task, command=command, log=lambda *_: None, progress=False, report=False)
    finally:
        marker.unlink(missing_ok=True)
    row = results["summary"][0]
    return {
        "seconds": time.perf_counter() - t0,
        "id": row["id"]["final_reward"]["mean"],
        "ood": row["ood"]["final_reward"]["mean"],
    }


class _ProcessPool:
    """Runs at once in `workers` spawned processes (a forked one would inherit torch's thread pool
    in an undefined state); a pool broken by a dead worker is replaced, its runs count as failed."""

    def __init__(self, workers: int):
        self.workers = workers
        self._start()

    def _start(self) -> None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))

    def submit(self, *args):
        from concurrent.futures.process import BrokenProcessPool

        try:
            return self.pool.submit(_run_one, *args)
        except BrokenProcessPool:
            self.pool.shutdown(wait=False, cancel_futures=True)
            self._start()
            return self.pool.submit(_run_one, *args)

    def wait(self, handles: list, timeout: float) -> list[tuple[Any, Any, BaseException | None]]:
        from concurrent.futures import FIRST_COMPLETED, wait

        done, _ = wait(handles, timeout=timeout, return_when=FIRST_COMPLETED)
        out = []
        for future in done:
            err = future.exception()
            out.append((future, None if err else future.result(), err))
        return out

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


class _Ray:
    """Each run a Ray task asking for `threads` CPUs and `gpus` GPUs; `address` `auto` joins the
    local Ray if one runs, else starts one; any other address joins that cluster. A Ray already
    initialised in this process (`ray.init` by the caller) is used as it is."""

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
        self.task = ray.remote(num_cpus=threads, num_gpus=gpus, max_retries=0)(_run_one)

    def submit(self, *args):
        return self.task.remote(*args)

    def wait(self, handles: list, timeout: float) -> list[tuple[Any, Any, BaseException | None]]:
        ready, _ = self.ray.wait(list(handles), num_returns=len(handles), timeout=timeout)
        out = []
        for ref in ready:
            try:
                out.append((ref, self.ray.get(ref), None))
            except self.ray.exceptions.RayTaskError as err:
                out.append((ref, None, err.cause if isinstance(err.cause, BaseException) else err))
            except self.ray.exceptions.RayError as err:  # a worker or node died
                out.append((ref, None, err))
        return out

    def close(self) -> None:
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


def _read_index(out: Path) -> dict[str, Any]:
    path = out / INDEX
    if not path.exists():
        return {"format": 1, "invocations": [], "runs": {}}
    return read_json(path, "sweep index", expect=dict, hint=f"delete it, or use another --out than {out}")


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
    log=print,
    progress: bool = True,
    report: bool = True,
) -> SweepOutcome:
    """Run (or resume) every run of `spec` into the sweep directory `out`.

    Runs whose results.json exists are skipped; the others run on a process pool of `workers`
    processes (default: one per core, 1 on CUDA) with `threads` torch threads each (default: the
    cores shared out, `pst.pipeline.worker_threads`), or, with `ray` (`auto` or a cluster's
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
    with _lock(out):
        return _run(runs, spec, out, ray, workers, threads, device, tasks, command, log, progress, report)


@contextlib.contextmanager
def _lock(out: Path):
    """Hold `out/sweep.lock` while a sweep runs there: two sweeps in one directory would run the
    same runs at once. A lock left by a process no longer alive on this host is taken over."""
    path = out / LOCK
    if path.exists():
        try:
            holder = json.loads(path.read_text())
        except (OSError, ValueError):
            holder = {}
        if holder.get("host") != socket.gethostname() or _alive(int(holder.get("pid", -1))):
            raise ValueError(
                f"out: a sweep (pid {holder.get('pid')} on {holder.get('host')}) is running in {out}; wait for it "
                f"(pst sweep --status {out}), or delete {path} if it is gone"
            )
    write_json_atomic(path, {"pid": os.getpid(), "host": socket.gethostname()})
    try:
        yield
    finally:
        path.unlink(missing_ok=True)


def _run(runs, spec, out, ray, workers, threads, device, tasks, command, log, progress, report) -> SweepOutcome:
    """`run_sweep` once its runs are resolved and checked and its directory locked."""
    from tqdm.auto import tqdm

    from pst.device import resolve_device

    cuda = resolve_device(device).type == "cuda"
    if ray is None:
        workers = workers or (1 if cuda else os.cpu_count() or 1)
        threads = threads or worker_threads(workers)
        backend: _ProcessPool | _Ray = _ProcessPool(workers)
        where = f"process pool: {workers} run(s) at once, {threads} torch thread(s) each"
    else:
        threads = threads or 1
        backend = _Ray(ray, threads, 1.0 if cuda else 0.0)
        where = f"Ray ({ray}): each run asks for {threads} CPU(s)" + (" and 1 GPU" if cuda else "")

    index = _read_index(out)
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

    def finished(r: SweepRun) -> bool:
        return (out / "runs" / r.name / RESULTS).exists()

    skipped = [r for r, _ in runs if finished(r)]
    todo = [(r, cfg) for r, cfg in runs if not finished(r)]
    for r in skipped:
        _mark_done(entries[r.name], out / "runs" / r.name)
    save()
    write = tqdm.write if progress else log
    write(f"sweep: {len(runs)} runs, {len(skipped)} finished before, {len(todo)} to run; {where}")
    bar = tqdm(
        total=len(runs), initial=len(skipped), desc="sweep", unit="run", dynamic_ncols=True, disable=not progress
    )

    def submit(r: SweepRun, cfg: RunConfig):
        run_dir = out / "runs" / r.name
        (run_dir / ERROR).unlink(missing_ok=True)
        entries[r.name]["attempts"] += 1
        entries[r.name]["state"] = "submitted"
        return backend.submit(cfg, str(run_dir), threads, tasks.get(cfg.env), f"{command}  # run {r.name}")

    done: list[str] = []
    failed: list[str] = []
    for r, _ in todo:
        entries[r.name]["attempts"] = 0  # counted per invocation: a re-run tries a failed run twice again
    try:
        pending = {submit(r, cfg): (r, cfg) for r, cfg in todo}
        save()
        while pending:
            for handle, value, err in backend.wait(list(pending), timeout=1.0):
                r, cfg = pending.pop(handle)
                entry = entries[r.name]
                if err is None:
                    _mark_done(entry, out / "runs" / r.name)
                    entry["seconds"] = value["seconds"]
                    done.append(r.name)
                    bar.update(1)
                    write(
                        f"[{len(skipped) + len(done)}/{len(runs)}] {r.name}: final reward ID {value['id']:.4g}, "
                        f"OOD {value['ood']:.4g} ({value['seconds']:.0f} s)"
                    )
                elif entry["attempts"] < ATTEMPTS:
                    # Kept in the index: a result that needed a second attempt says why.
                    entry.setdefault("failed_attempts", []).append(_one_line(err))
                    write(f"sweep: {r.name} failed ({_one_line(err)}); trying it once more")
                    pending[submit(r, cfg)] = (r, cfg)
                else:
                    entry.update(state="failed", error=_one_line(err))
                    write_json_atomic(
                        out / "runs" / r.name / ERROR,
                        {"error": _one_line(err), "attempts": entry["attempts"], "traceback": _traceback(err)},
                    )
                    failed.append(r.name)
                    bar.update(1)
                    count = len(skipped) + len(done) + len(failed)
                    write(f"[{count}/{len(runs)}] {r.name}: FAILED twice: {_one_line(err)}")
                save()
    finally:
        bar.close()
        backend.close()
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


def _mark_done(entry: dict[str, Any], run_dir: Path) -> None:
    results = json.loads((run_dir / RESULTS).read_text())
    entry.update(state="done", versions=results.get("versions"), git=results.get("versions", {}).get("git"))
    entry.pop("error", None)


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0] if text else ''}".rstrip(": ")


def _traceback(err: BaseException) -> str:
    return "".join(traceback.format_exception(type(err), err, err.__traceback__))


def sweep_status(out: str | os.PathLike) -> dict[str, list[str]]:
    """Each run of the sweep in `out` by state, read from its directory: `done` (results.json),
    `running` (running.json of a live worker, or of another host), `interrupted` (running.json of
    a worker no longer alive on this host), `failed` (error.json), `pending` (none of these)."""
    out = Path(out)
    if not (out / INDEX).exists():
        raise ValueError(f"out: {out} holds no sweep ({INDEX} not found)")
    index = _read_index(out)
    states: dict[str, list[str]] = {s: [] for s in ("done", "running", "interrupted", "failed", "pending")}
    host = socket.gethostname()
    for name in index["runs"]:
        run_dir = out / "runs" / name
        if (run_dir / RESULTS).exists():
            states["done"].append(name)
        elif (run_dir / RUNNING).exists():
            try:
                marker = json.loads((run_dir / RUNNING).read_text())
            except (OSError, ValueError):
                marker = {}
            alive = marker.get("host") != host or _alive(int(marker.get("pid", -1)))
            states["running" if alive else "interrupted"].append(name)
        elif (run_dir / ERROR).exists():
            states["failed"].append(name)
        else:
            states["pending"].append(name)
    return states


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def status_text(out: str | os.PathLike) -> str:
    """`pst sweep --status`: the counts per state, then each run that is not done or pending,
    a failed one with its error."""
    out = Path(out)
    states = sweep_status(out)
    total = sum(len(v) for v in states.values())
    lines = [f"{out}: {total} runs: " + ", ".join(f"{len(v)} {k}" for k, v in states.items())]
    for state in ("running", "interrupted", "failed"):
        for name in states[state]:
            detail = ""
            if state == "failed":
                detail = ": " + json.loads((out / "runs" / name / ERROR).read_text()).get("error", "")
            lines.append(f"  {state:<11} {name}{detail}")
    if states["interrupted"] or states["failed"] or states["pending"]:
        lines.append("re-run the sweep's command to run what is not done (it resumes from the checkpoints)")
    return "\n".join(lines)
