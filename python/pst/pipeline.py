"""The main job behind `train.py`: collect (or reuse) demonstrations, train one policy class in
each problem space and seed, evaluate every trained policy on the same fixed ID/OOD starts,
and write the report.

A run directory holds everything a run produces and is enough to resume it::

    run_config.json     the resolved configuration (a resumed run must match it)
    eval_sets.npz       the fixed evaluation starts
    train/<tag>/seed<k>/ checkpoints of one training (tag: P, T1, T2 or T2-lam<λ>)
    eval/<tag>-seed<k>.json  per-episode records of one evaluation
    results.json, report.md, binned.png, heatmaps.png[, lambda_ablation.png]

Re-running the same command with the same `--out` skips finished trainings and evaluations and
resumes an interrupted training from its last checkpoint.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, get_args

import numpy as np

from pst.eval.records import episode_records, summary
from pst.eval.report import reward_digits, write_report
from pst.eval.rollout import rollout
from pst.eval.sets import EvalSets, load_or_make_eval_sets
from pst.fileio import read_json, write_json_atomic
from pst.policies.config import config_from_dict
from pst.tasks.base import Task
from pst.tasks.spec import QUICK
from pst.train.config import PolicyType, TrainConfig, paper_config
from pst.transforms.locality import AUTO_LAM
from pst.transforms.problem_space import Kind

if TYPE_CHECKING:
    from pst.transforms.problem_space import ProblemSpace

Profile = Literal["default", "paper"]
"""`default`: the quick profile (`QUICK`, or the task's own); `paper`: the paper's recipe."""
Device = Literal["auto", "cpu", "cuda"]
SPACES: tuple[Kind, ...] = get_args(Kind)
POLICIES: tuple[PolicyType, ...] = get_args(PolicyType)
PROFILES: tuple[Profile, ...] = get_args(Profile)
DEVICES: tuple[Device, ...] = get_args(Device)


@dataclass(frozen=True)
class RunConfig:
    """Everything one run of the main job depends on; stored as run_config.json in the run directory.

    Attributes:
        env: the task (`pst.tasks.TASK_NAMES`).
        policy: the policy class trained in every space.
        profile: where the defaults of the other fields came from.
        spaces: problem spaces to train and compare.
        lams: T2's λ values (task units); several make a λ ablation. `auto` (`AUTO_LAM`) stands
            for the λ of the demonstrations until `resolve_lam` replaces it.
        seeds: training seeds, the same for every space.
        train: the training configuration shared by every space and seed.
        demos: expert demonstrations collected (seeded by `demo_seed`).
        eval_id, eval_ood: sizes of the fixed evaluation sets (seeded by `eval_seed`).
        n_ood_bins: equal-width OOD distance bins of the binned figure.
        device: torch device for training and evaluation (`auto`: CUDA when available).
        data_dir: where demonstration datasets are cached, shared across runs.
        workers: trainings run at once on a CPU (one process each); 1 on CUDA.
        auto_lam: the λ that `auto` resolved to; None when no λ was `auto`.
        data: a pst dataset trained on in place of the task's expert demonstrations
            (`train.py --data`), every episode of it; None: the demonstrations are collected.
    """

    env: str
    policy: PolicyType
    profile: Profile
    spaces: tuple[Kind, ...]
    lams: tuple[float | str, ...]
    seeds: tuple[int, ...]
    train: TrainConfig
    demos: int
    eval_id: int
    eval_ood: int
    demo_seed: int = 0
    eval_seed: int = 1000
    n_ood_bins: int = 5
    device: Device = "auto"
    data_dir: str = "data"
    workers: int = 1
    auto_lam: float | None = None
    data: str | None = None

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["train"] = self.train.to_dict()
        return d

    def jobs(self) -> list[tuple[Kind, float | None, int]]:
        """`(space, lam, seed)` of every training, λ None outside T2."""
        if AUTO_LAM in self.lams:
            raise ValueError("lams: 'auto' is not resolved yet; resolve_lam replaces it with the demonstrations' λ")
        variants = [(s, lam) for s in self.spaces for lam in (self.lams if s == "T2" else (None,))]
        return [(s, lam, seed) for s, lam in variants for seed in self.seeds]

    def tag(self, space: Kind, lam: float | None) -> str:
        """Directory name of a space: `T2-lam150` when the run ablates λ, else the space."""
        return f"{space}-lam{lam:g}" if lam is not None and len(self.lams) > 1 else space


def make_run_config(
    env: str = "rust-pusht",
    policy: PolicyType = "mlp",
    profile: Profile = "default",
    *,
    spaces: tuple[str, ...] = SPACES,
    lams: tuple[float | str, ...] | None = None,
    seeds: tuple[int, ...] | None = None,
    epochs: int | None = None,
    demos: int | None = None,
    eval_id: int | None = None,
    eval_ood: int | None = None,
    demo_seed: int = 0,
    eval_seed: int = 1000,
    device: Device = "auto",
    data_dir: str = "data",
    workers: int | None = None,
    task: Task | None = None,
    base: TrainConfig | None = None,
    data: str | None = None,
) -> RunConfig:
    """Resolve a run from a profile and explicit overrides (None: the profile's value).

    `base` is the training configuration the profile starts from: by default the paper's for
    `policy` on the task (`pst.train.paper_config`); `task` defaults to `pst.tasks.get_task(env)`.
    The `paper` profile takes the seeds and sizes of the task's paper recipe and spec; `default`
    the task's own quick profile of `policy` (`TaskSpec.quick`), else the policy's (`QUICK`).
    `demo_seed` seeds the collected demonstrations, `eval_seed` the fixed evaluation starts
    (and, plus the training seed, the policy's sampling noise at evaluation).

    `data` trains on that dataset: its task (`pst.tasks.recorded.dataset_task`) replaces `env`
    and `task`, and every episode of it is a demonstration. A dataset of a task pst does not
    simulate (a `RecordedTask`) takes the policy config's defaults and the default profile; the
    paper has no recipe for it.
    """
    from pst.tasks import get_task
    from pst.tasks.recorded import RecordedTask, dataset_task

    n_data = None
    if data is not None:
        if demos is not None:
            raise ValueError("demos: a --data run trains on every episode of its dataset")
        task, dataset = dataset_task(data)
        env, n_data = task.name, len(dataset.episodes)

    if policy not in POLICIES:
        raise ValueError(f"policy: expected one of {', '.join(POLICIES)}, got {policy!r}")
    if profile not in PROFILES:
        raise ValueError(f"profile: expected one of {', '.join(PROFILES)}, got {profile!r}")
    if device not in DEVICES:
        raise ValueError(f"device: expected one of {', '.join(DEVICES)}, got {device!r}")
    bad = [s for s in spaces if s not in SPACES]
    if bad or not spaces or len(set(spaces)) != len(spaces):
        raise ValueError(f"spaces: expected distinct names from {', '.join(SPACES)}, got {', '.join(spaces) or 'none'}")
    task = task if task is not None else get_task(env)
    if task.name != env:
        raise ValueError(f"task: named {task.name!r}, but env is {env!r}")
    spec = task.spec
    if not lams:
        # The default profile chooses T2's λ from the demonstrations (`choose_lam`); the paper's
        # profile keeps the paper's λ, the task's own.
        lams = (AUTO_LAM,) if profile == "default" and "T2" in spaces else (spec.default_lam,)
    lams = tuple(x if x == AUTO_LAM else float(x) for x in lams)
    if len(set(lams)) != len(lams):
        raise ValueError(f"lam: expected distinct values, got {lams}")
    if len(lams) > 1 and "T2" not in spaces:
        raise ValueError("lam: several λ values only make sense with T2 in --spaces")

    if base is None and isinstance(task, RecordedTask):
        if profile == "paper":
            raise ValueError(f"profile: the paper has no recipe for {task.name!r} (a recorded dataset); use 'default'")
        # The profile below sets the epochs and batch size; the network is the policy config's default.
        base = TrainConfig(policy=config_from_dict({"type": policy}), epochs=1, batch_size=1)
    train = base if base is not None else paper_config(policy, task)
    if train.policy.type != policy:
        raise ValueError(f"base: a {train.policy.type} configuration, but policy is {policy!r}")
    # T2 with each λ, built now: the problem space's own check of λ, before any work is done.
    for lam in lams:
        if lam != AUTO_LAM:
            task.problem_space("T2", lam, train.policy.history, train.policy.chunk)
    n_eval_id, n_eval_ood = spec.n_eval_id, spec.n_eval_ood
    n_workers = 1
    if profile == "paper":
        n_seeds, n_demos = spec.paper[policy].seeds, spec.n_demos
    else:
        quick = spec.quick.get(policy, QUICK[policy])
        train = dataclasses.replace(
            train,
            epochs=quick.epochs,
            batch_size=quick.batch_size,
            precision=quick.precision,
            checkpoint_every=quick.checkpoint_every or train.checkpoint_every,
            policy=dataclasses.replace(train.policy, **quick.policy),
        )
        n_seeds, n_demos, n_workers = quick.seeds, quick.demos or spec.n_demos, quick.workers
        n_eval_id, n_eval_ood = quick.eval_id or n_eval_id, quick.eval_ood or n_eval_ood
    if epochs is not None:
        train = dataclasses.replace(train, epochs=epochs, checkpoint_every=min(train.checkpoint_every, epochs))
    seeds = tuple(int(s) for s in seeds) if seeds is not None else tuple(range(n_seeds))
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise ValueError(f"seeds: expected distinct non-negative seeds, got {seeds}")
    for name, value in (("demo_seed", demo_seed), ("eval_seed", eval_seed)):
        if value < 0:
            raise ValueError(f"{name}: expected a non-negative integer, got {value}")
    if data is not None and demo_seed != 0:
        raise ValueError("demo_seed: a --data run trains on its dataset; no demonstrations are collected")
    cfg = RunConfig(
        env=env,
        policy=policy,
        profile=profile,
        spaces=tuple(spaces),  # type: ignore[arg-type]
        lams=lams,
        seeds=seeds,
        train=train,
        demos=n_data if n_data is not None else demos if demos is not None else n_demos,
        eval_id=eval_id if eval_id is not None else n_eval_id,
        eval_ood=eval_ood if eval_ood is not None else n_eval_ood,
        demo_seed=demo_seed,
        eval_seed=eval_seed,
        device=device,
        data_dir=data_dir,
        workers=workers if workers is not None else n_workers,
        data=data,
    )
    for name in ("demos", "eval_id", "eval_ood", "workers"):
        if getattr(cfg, name) < 1:
            raise ValueError(f"{name}: expected >= 1, got {getattr(cfg, name)}")
    return cfg


def versions() -> dict[str, str]:
    """Versions of pst, torch, numpy and Python, the platform and pst's git commit, as recorded
    in results.json."""
    from pst.train.checkpoint import versions as train_versions

    return {**train_versions(), "platform": platform.platform(), "git": git_commit()}


def git_commit() -> str:
    """The commit of the git checkout pst runs from, `+dirty` when its tracked files have
    uncommitted changes; outside a checkout, the commit of the `git archive` it was exported
    from (`<commit> (archive)`), else `unknown` (an installed wheel).

    A checkout counts only if it tracks this file: a wheel installed under some other repository
    (pyenv's own checkout holds its site-packages) must not report that repository's commit."""
    import subprocess

    from pst._archive_commit import COMMIT

    here = Path(__file__).parent

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(here), *args], capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()

    try:
        git("ls-files", "--error-unmatch", Path(__file__).name)
        commit = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return "unknown" if COMMIT.startswith("$") else f"{COMMIT} (archive)"
    return commit + ("+dirty" if dirty else "")


def dataset_path(cfg: RunConfig) -> Path:
    """The run's demonstrations: its `data`, else their cache `<data_dir>/<env>-<demos>-<demo_seed>.mcap`."""
    if cfg.data is not None:
        return Path(cfg.data)
    return Path(cfg.data_dir) / f"{cfg.env}-{cfg.demos}-{cfg.demo_seed}.mcap"


def collect_or_load(cfg: RunConfig, task: Task, log=print) -> list:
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


def resolve_lam(cfg: RunConfig, episodes: list, task: Task) -> tuple[RunConfig, dict[str, Any] | None]:
    """`cfg` with `auto` in its λ values replaced by `choose_lam` of the run's demonstrations
    `episodes`, and the record of that choice for results.json (the statistic, the share of
    demonstrated steps each name has clipped at the chosen λ and at the task's own λ); `cfg`
    and None when no λ is `auto`."""
    if AUTO_LAM not in cfg.lams:
        return cfg, None
    from pst.transforms.locality import choose_lam, episode_distances

    dist = episode_distances(episodes, task.layout.entities, task.layout.targets)
    choice = choose_lam(dist)
    lams = tuple(dict.fromkeys(choice.lam if x == AUTO_LAM else x for x in cfg.lams))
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


def evaluate_checkpoint(checkpoint: Path, task: Task, sets: EvalSets, device: str, seed: int, progress: bool = True):
    """Roll out the agent of `checkpoint` on the whole evaluation set at once; `seed` drives
    any sampling noise of the policy. Returns a `RolloutResult`."""
    from pst.train import Agent

    agent = Agent.from_checkpoint(checkpoint, device=device, seed=seed)
    env = task.make_batch_env(sets.inits)
    try:
        return rollout(agent, env, task.spec.horizon, progress=progress)
    finally:
        env.close()


@dataclass(frozen=True)
class TrainJob:
    """One training of the run: its directory tag, seed, problem space and run directory."""

    tag: str
    seed: int
    space: ProblemSpace
    out_dir: Path


_progress_queue = None


def _init_worker(queue, threads: int) -> None:
    global _progress_queue
    import torch

    _progress_queue = queue
    torch.set_num_threads(threads)


def _train_in_worker(train_cfg: TrainConfig, episodes: list, job: TrainJob, device: str) -> Path:
    from pst.train import train

    def report(done: int, loss: float) -> None:
        _progress_queue.put((job.tag, job.seed, done))

    return train(
        train_cfg, episodes, job.space, job.out_dir, seed=job.seed, device=device, progress=False, on_epoch_end=report
    ).checkpoint


def _finished(out_dir: Path) -> bool:
    """Whether the training in `out_dir` ran to its end (its run.json says so)."""
    from pst.train import RUN_JSON_NAME

    try:
        return json.loads((out_dir / RUN_JSON_NAME).read_text()).get("status") == "finished"
    except (OSError, ValueError):
        return False


def worker_threads(workers: int) -> int:
    """Torch threads of each of `workers` trainings run at once: the cores shared out, at least 1."""
    import os

    return max(1, (os.cpu_count() or 1) // workers)


def train_all(
    train_cfg: TrainConfig,
    episodes: list,
    jobs: list[TrainJob],
    *,
    device: str,
    workers: int,
    log=print,
    progress: bool = True,
) -> dict[tuple[str, int], Path]:
    """Run (or resume) every training; `(tag, seed)` to its final checkpoint.

    With `workers` > 1, that many trainings run at once, each in a process of its own with
    `worker_threads(workers)` torch threads, and one bar counts the epochs of all of them
    (`progress`: the bars are shown). Each
    training is seeded on its own, so the results do not depend on the order or the overlap
    (only on the thread count, through floating-point summation order).
    """
    from tqdm.auto import tqdm

    from pst.train import train

    checkpoints: dict[tuple[str, int], Path] = {}
    if workers <= 1 or len(jobs) <= 1:
        for job in tqdm(jobs, desc="train", unit="policy", dynamic_ncols=True, disable=not progress):
            log(f"train: {train_cfg.policy.type} in {job.tag}, seed {job.seed}")
            # An interrupted training resumes from its last checkpoint; a finished one returns at once.
            result = train(train_cfg, episodes, job.space, job.out_dir, seed=job.seed, device=device, progress=progress)
            checkpoints[(job.tag, job.seed)] = result.checkpoint
        return checkpoints

    import multiprocessing
    import queue as queue_module
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    # spawn: a forked child would inherit torch's OpenMP thread pool in an undefined state.
    ctx = multiprocessing.get_context("spawn")
    epochs_done = ctx.Queue()
    threads = worker_threads(workers)
    # A training finished before this call reports no epochs; count it as done from the start.
    seen = {(job.tag, job.seed): train_cfg.epochs if _finished(job.out_dir) else 0 for job in jobs}
    log(f"train: {len(jobs)} {train_cfg.policy.type} trainings, {workers} at once ({threads} torch thread(s) each)")
    bar = tqdm(
        total=len(jobs) * train_cfg.epochs,
        initial=sum(seen.values()),
        desc=f"train x{workers}",
        unit="epoch",
        dynamic_ncols=True,
        disable=not progress,
    )

    def drain() -> None:
        while True:
            try:
                tag, seed, done = epochs_done.get_nowait()
            except queue_module.Empty:
                return
            bar.update(done - seen[(tag, seed)])
            seen[(tag, seed)] = done

    with ProcessPoolExecutor(
        workers, mp_context=ctx, initializer=_init_worker, initargs=(epochs_done, threads)
    ) as pool:
        pending = {pool.submit(_train_in_worker, train_cfg, list(episodes), job, device): job for job in jobs}
        while pending:
            finished, _ = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
            drain()
            for future in finished:
                job = pending.pop(future)
                checkpoints[(job.tag, job.seed)] = future.result()
                log(f"train: {train_cfg.policy.type} in {job.tag}, seed {job.seed} finished")
    drain()
    bar.close()
    return checkpoints


def run(
    cfg: RunConfig,
    out: str | Path,
    *,
    task: Task | None = None,
    command: str = "",
    log=print,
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
    from tqdm.auto import tqdm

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
            task.problem_space(kind, lam, cfg.train.policy.history, cfg.train.policy.chunk),
            train_dir(tag, seed),
        )
        for kind, lam, seed, tag in todo
    ]
    workers = 1 if resolve_device(cfg.device).type == "cuda" else cfg.workers
    checkpoints = train_all(
        cfg.train, episodes, trainings, device=cfg.device, workers=workers, log=log, progress=progress
    )
    timings["train"] = time.perf_counter() - t0
    if not simulated:
        return _trained_only(cfg, run_dir, task, checkpoints, lam_choice, command, timings, log)

    t0 = time.perf_counter()
    for space_kind, lam, seed, tag in tqdm(
        todo, desc="evaluate", unit="policy", dynamic_ncols=True, disable=not progress
    ):
        result = evaluate_checkpoint(
            checkpoints[(tag, seed)], task, sets, cfg.device, seed=cfg.eval_seed + seed, progress=progress
        )
        records = episode_records(result, sets, ood_distance, space=space_kind, lam=lam, policy=cfg.policy, seed=seed)
        write_json_atomic(
            eval_path(tag, seed),
            {"space": space_kind, "lam": lam, "seed": seed, "rollout_s": result.seconds, "episodes": records},
        )
    timings["evaluate"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    records = [r for _, _, seed, tag in jobs for r in json.loads(eval_path(tag, seed).read_text())["episodes"]]
    results: dict[str, Any] = {
        "command": command,
        "config": {**cfg.to_dict(), "epochs": cfg.train.epochs},
        "seeds": list(cfg.seeds),
        "versions": versions(),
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


def _trained_only(
    cfg: RunConfig,
    run_dir: Path,
    task: Task,
    checkpoints: dict[tuple[str, int], Path],
    lam_choice: dict[str, Any] | None,
    command: str,
    timings: dict[str, float],
    log,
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
        "versions": versions(),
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
