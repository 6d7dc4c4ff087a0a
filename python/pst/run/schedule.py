"""The trainings of a run: one after another in this process, or several at once on the process
pool (`pst.run.pool`), with one progress bar over all of them. A training may carry its
evaluation (`EvalJob`), which then runs where the training ran, right after it: on a pool the
first policies are scored while the last ones still train, instead of every core but one
idling through the last round of trainings and the evaluations waiting for the slowest."""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pst.fileio import write_json_atomic

if TYPE_CHECKING:
    from pst.data.episode import Episode
    from pst.eval.rollout import RolloutResult
    from pst.eval.sets import EvalSets
    from pst.tasks.base import Task
    from pst.train.config import TrainConfig
    from pst.transforms.problem_space import ProblemSpace


@dataclass(frozen=True)
class EvalJob:
    """The evaluation of one trained policy on the run's fixed starts.

    Attributes:
        task: the simulated task the policy is rolled out in.
        sets: the run's evaluation starts.
        ood_distance: `(n_id + n_ood,)` each start's distance from the ID manifold.
        seed: seeds the policy's sampling noise.
        policy: the policy class, as the episode records name it.
        out: where the per-episode records go (`eval/<tag>-seed<k>.json`).
        made_with: the versions of the code that scores it (the invocation's, read at its start:
            `pst.provenance.versions`), written beside the records and the training's own (its
            run.json's), so that a run resumed by other code still says which code made each of
            its results.
    """

    task: Task
    sets: EvalSets
    ood_distance: np.ndarray
    seed: int
    policy: str
    out: Path
    made_with: Mapping[str, str]


@dataclass(frozen=True)
class TrainJob:
    """One training of the run: its directory tag, seed, problem space (with its λ) and run
    directory, and the evaluation that follows it (None: none)."""

    tag: str
    seed: int
    space: ProblemSpace
    out_dir: Path
    evaluate: EvalJob | None = None


def evaluate_checkpoint(
    checkpoint: Path, task: Task, sets: EvalSets, device: str, seed: int, progress: bool = True
) -> RolloutResult:
    """Roll out the agent of `checkpoint` on the whole evaluation set at once; `seed` drives
    any sampling noise of the policy."""
    from pst.eval.rollout import rollout
    from pst.train import Agent

    agent = Agent.from_checkpoint(checkpoint, device=device, seed=seed)
    env = task.make_batch_env(sets.inits)
    try:
        return rollout(agent, env, task.spec.horizon, progress=progress)
    finally:
        env.close()


def _train_and_evaluate(
    train_cfg: TrainConfig,
    episodes: list[Episode],
    job: TrainJob,
    device: str,
    progress: bool,
    on_epoch_end: Callable[[int, float], None] | None = None,
) -> Path:
    """Train (or resume) `job`, then run its evaluation if it has one; its final checkpoint."""
    from pst.train import train

    trained = train(
        train_cfg,
        episodes,
        job.space,
        job.out_dir,
        seed=job.seed,
        device=device,
        progress=progress,
        on_epoch_end=on_epoch_end,
    )
    checkpoint = trained.checkpoint
    if job.evaluate is not None:
        trained_with = json.loads(trained.run_json.read_text())["versions"]
        score(job.evaluate, checkpoint, job.space.kind, job.space.lam, job.seed, trained_with, device, progress)
    return checkpoint


def score(
    ev: EvalJob,
    checkpoint: Path,
    space: str,
    lam: float | None,
    seed: int,
    trained_with: Mapping[str, str],
    device: str,
    progress: bool,
) -> None:
    """Roll out `checkpoint` (training seed `seed` in `space` at `lam`) on `ev`'s starts and write
    its per-episode records to `ev.out`, beside the versions that scored and that trained it."""
    from pst.eval.records import episode_records

    result = evaluate_checkpoint(checkpoint, ev.task, ev.sets, device, seed=ev.seed, progress=progress)
    records = episode_records(result, ev.sets, ev.ood_distance, space=space, lam=lam, policy=ev.policy, seed=seed)
    payload = {"space": space, "lam": lam, "seed": seed, "versions": dict(ev.made_with),
               "trained_with": dict(trained_with), "rollout_s": result.seconds, "episodes": records}  # fmt: skip
    write_json_atomic(ev.out, payload)


def worker_threads(workers: int) -> int:
    """Torch threads of each of `workers` trainings run at once: the cores shared out, at least 1."""
    return max(1, (os.cpu_count() or 1) // workers)


def _train_in_worker(train_cfg: TrainConfig, episodes: list[Episode], job: TrainJob, device: str) -> Path:
    from pst.run.pool import send

    def report(done: int, loss: float) -> None:
        send((job.tag, job.seed, done))

    return _train_and_evaluate(train_cfg, episodes, job, device, progress=False, on_epoch_end=report)


def _finished(out_dir: Path) -> bool:
    """Whether the training in `out_dir` ran to its end (its run.json says so)."""
    from pst.train import RUN_JSON_NAME

    try:
        return bool(json.loads((out_dir / RUN_JSON_NAME).read_text()).get("status") == "finished")
    except (OSError, ValueError):
        return False


def train_all(
    train_cfg: TrainConfig,
    episodes: list[Episode],
    jobs: list[TrainJob],
    *,
    device: str,
    workers: int,
    log: Callable[[str], object] = print,
    progress: bool = True,
) -> dict[tuple[str, int], Path]:
    """Run (or resume) every training, each followed by its evaluation if it has one;
    `(tag, seed)` to its final checkpoint.

    With `workers` > 1, that many trainings run at once, each in a process of its own with
    `worker_threads(workers)` torch threads, and one bar counts the epochs of all of them
    (`progress`: the bars are shown). Each
    training is seeded on its own, so the results do not depend on the order or the overlap
    (only on the thread count, through floating-point summation order).
    """
    from tqdm.auto import tqdm

    from pst.run.pool import NotRun, ProcessPool

    checkpoints: dict[tuple[str, int], Path] = {}
    if workers <= 1 or len(jobs) <= 1:
        for job in tqdm(jobs, desc="train", unit="policy", dynamic_ncols=True, disable=not progress):
            log(f"train: {train_cfg.policy.type} in {job.tag}, seed {job.seed}")
            # An interrupted training resumes from its last checkpoint; a finished one returns at once.
            checkpoints[(job.tag, job.seed)] = _train_and_evaluate(train_cfg, episodes, job, device, progress)
        return checkpoints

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
    with ProcessPool(workers, threads) as pool:

        def drain() -> None:
            for tag, seed, done in pool.messages():
                bar.update(done - seen[(tag, seed)])
                seen[(tag, seed)] = done

        pending = {pool.submit(_train_in_worker, train_cfg, list(episodes), job, device): job for job in jobs}
        while pending:
            finished = pool.wait(list(pending), timeout=1.0)
            drain()
            for future, checkpoint, err in finished:
                job = pending.pop(future)
                if isinstance(err, NotRun):
                    # Stopped by another training's dead worker: it resumes from its checkpoint.
                    pending[pool.submit(_train_in_worker, train_cfg, list(episodes), job, device)] = job
                    continue
                if err is not None:
                    raise err
                checkpoints[(job.tag, job.seed)] = checkpoint
                log(f"train: {train_cfg.policy.type} in {job.tag}, seed {job.seed} finished")
        drain()
    bar.close()
    return checkpoints
