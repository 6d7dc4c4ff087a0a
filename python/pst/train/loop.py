"""The one training loop, for every policy and problem space.

    episodes --windows--> obs histories, action chunks --space--> x (N, D_in), y (N, T_A, D_out)
    --normaliser fitted on x, y--> mini-batches --> policy.forward -> loss --> optimiser, LR
    schedule (per batch), EMA --> atomic checkpoint every `checkpoint_every` epochs and at the end.

A run directory holds `last.pt` (the checkpoint), `prev.pt` (the one before it) and
`run.json` (config, seed, versions, losses, timings). Calling `train` again on the same
directory resumes from `last.pt`, or from `prev.pt` if `last.pt` is damaged (see
`pst.train.checkpoint.load_resumable`). On CPU the resumed run ends bit-identical to one
that was never interrupted (every RNG, the optimiser, the LR schedule and the EMA are
restored; batches are drawn from a generator of their own whose state is saved too). On
CUDA, kernels may be non-deterministic, so a resumed run matches only to floating-point
tolerance.
"""

from __future__ import annotations

import hashlib
import math
import random
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from tqdm.auto import tqdm

from pst.data.episode import Episode
from pst.data.windows import WindowDataset, make_dataset
from pst.device import autocast, cpu_summary, resolve_device, resolve_precision
from pst.fileio import write_json_atomic
from pst.policies import Normalizer, make_policy
from pst.provenance import versions
from pst.train.checkpoint import CHECKPOINT_FORMAT, PREVIOUS_NAME, load_resumable, save_checkpoint
from pst.train.config import TrainConfig
from pst.train.ema import EMA

if TYPE_CHECKING:
    from pst.transforms.problem_space import ProblemSpace

CHECKPOINT_NAME = "last.pt"
RUN_JSON_NAME = "run.json"


@dataclass(frozen=True)
class TrainResult:
    """What a call to `train` did.

    Attributes:
        checkpoint: the final checkpoint (`<out_dir>/last.pt`).
        run_json: the run record (`<out_dir>/run.json`).
        epochs: epochs completed in all, resumed ones included.
        losses: `(epochs,)` mean training loss per epoch (normalised space).
        resumed_from: epochs already done when this call started (0 for a fresh run).
        n_samples: N, training windows.
        steps: optimiser steps taken by this call.
        transform_s: seconds spent in the problem-space transforms of the dataset.
        train_s: seconds of this call's epochs (batches, optimiser, checkpoints).
    """

    checkpoint: Path
    run_json: Path
    epochs: int
    losses: tuple[float, ...]
    resumed_from: int
    n_samples: int
    steps: int
    transform_s: float
    train_s: float


def seed_everything(seed: int) -> None:
    """Seed Python's, NumPy's and torch's (CPU and CUDA) global generators."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def dataset_fingerprint(data: WindowDataset) -> str:
    """SHA-256 of the transformed inputs and targets (shapes and float64 bytes)."""
    h = hashlib.sha256()
    for a in (data.x, data.y):
        a = np.ascontiguousarray(a, dtype=np.float64)
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def train(
    config: TrainConfig,
    episodes: Sequence[Episode],
    space: ProblemSpace,
    out_dir: str | Path,
    *,
    seed: int,
    device: str = "auto",
    progress: bool = True,
    on_epoch_end: Callable[[int, float], None] | None = None,
) -> TrainResult:
    """Train `config.policy` on `episodes` mapped into `space` (see `_train`).

    With L2 weight decay, weights and Adam moments drift into float32 denormals over the epochs,
    and each denormal operation is slow on x86 CPUs: measured here, an MLP step went from 31 ms
    to 134 ms by epoch 90. Training therefore flushes denormals to zero, which changes nothing a
    policy can express, and restores IEEE behaviour when it returns: the flag is global processor
    state, and code run after training in the same process (hypothesis's float strategies among
    it) relies on subnormals.
    """
    torch.set_flush_denormal(True)
    try:
        return _train(
            config, episodes, space, out_dir, seed=seed, device=device, progress=progress, on_epoch_end=on_epoch_end
        )
    finally:
        torch.set_flush_denormal(False)


def _train(
    config: TrainConfig,
    episodes: Sequence[Episode],
    space: ProblemSpace,
    out_dir: str | Path,
    *,
    seed: int,
    device: str,
    progress: bool,
    on_epoch_end: Callable[[int, float], None] | None,
) -> TrainResult:
    """Train `config.policy` on `episodes` mapped into `space`; resume if `out_dir` holds a
    checkpoint of the same run.

    Args:
        config: the run; `config.policy.history` / `.chunk` must equal `space.history` / `.chunk`.
        episodes: world-frame demonstrations.
        space: the problem space (P, T1 or T2) the policy learns in; saved in the checkpoint.
        out_dir: the run directory; created if missing.
        seed: seeds Python, NumPy, torch and the batch order.
        device: `auto` (CUDA if available), `cpu`, `cuda`, `cuda:1`, ...
        progress: show a tqdm bar over epochs with the loss.
        on_epoch_end: called as `on_epoch_end(epochs_completed, mean_loss)` after each epoch
            (and after its checkpoint, if one is due).

    Raises:
        ValueError: mismatched history/chunk, or `out_dir` holds a checkpoint of another run
            (different config, space, seed or dataset).
        RuntimeError: the loss became NaN or infinite.
    """
    pcfg = config.policy
    if (pcfg.history, pcfg.chunk) != (space.history, space.chunk):
        raise ValueError(
            f"space: history, chunk = {space.history}, {space.chunk} but the policy config has {pcfg.history}, {pcfg.chunk}"
        )
    if getattr(space, "n_points", 0) != pcfg.cloud_points:
        raise ValueError(
            f"space: {getattr(space, 'n_points', 0)} cloud points per step, but the policy config has "
            f"cloud_points={pcfg.cloud_points}"
        )
    dev = resolve_device(device)
    precision = resolve_precision(config.precision, dev)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ckpt_path, json_path = out_dir / CHECKPOINT_NAME, out_dir / RUN_JSON_NAME
    seed_everything(seed)

    t0 = time.perf_counter()
    data = make_dataset(episodes, space)
    fingerprint = dataset_fingerprint(data)
    x_norm = Normalizer.fit(data.x, pcfg.normalization, space.input_pools())
    y_norm = Normalizer.fit(data.y, pcfg.normalization)
    x = x_norm.normalize(torch.from_numpy(data.x).float()).to(dev)
    y = y_norm.normalize(torch.from_numpy(data.y).float()).to(dev)
    n, d_in, d_out = x.shape[0], x.shape[1], y.shape[2]

    policy = make_policy(pcfg, d_in, d_out).to(dev)
    optimizer = policy.make_optimizer()
    steps_per_epoch = math.ceil(n / config.batch_size)
    total_steps = steps_per_epoch * config.epochs
    warmup = min(pcfg.warmup_steps, total_steps // 10)
    # Imported here: diffusers takes seconds to import, and a checkpoint that only acts
    # (pst.deploy, Agent) imports this module without training.
    from diffusers.optimization import get_constant_schedule_with_warmup, get_cosine_schedule_with_warmup

    if pcfg.lr_schedule == "cosine":
        scheduler = get_cosine_schedule_with_warmup(optimizer, warmup, total_steps)
    else:
        scheduler = get_constant_schedule_with_warmup(optimizer, warmup)
    ema = EMA(policy, pcfg.ema_power, pcfg.ema_max_decay) if pcfg.ema else None
    shuffle = torch.Generator().manual_seed(seed)

    identity = {
        "train_config": config.to_dict(),
        "space": space.to_dict(),
        "seed": seed,
        "dataset_sha256": fingerprint,
    }
    losses: list[float] = []
    start = 0
    made_with = versions()
    # A damaged last.pt falls back to prev.pt, else the run starts again; both are logged.
    state = load_resumable(ckpt_path, ckpt_path.with_name(PREVIOUS_NAME), map_location=dev)
    if state is not None:
        for key, value in identity.items():
            if state[key] != value:
                raise ValueError(f"out_dir: {ckpt_path} belongs to another run (its {key} differs); use a new out_dir")
        policy.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["lr_scheduler"])
        if ema is not None:
            ema.load_state_dict(state["ema"])
        _set_rng(state["rng"], shuffle)
        start, losses = int(state["epoch"]), list(state["losses"])
        if start >= config.epochs:  # finished before: its record names the code that trained it
            made_with = state["versions"]

    record = {
        **identity,
        "versions": made_with,
        "device": str(dev),
        # The CPU the timings below come from (it feeds a GPU too).
        "cpu": cpu_summary(),
        "precision": precision,
        "dims": {"d_in": d_in, "d_out": d_out},
        "feature_names": list(data.feature_names),
        "n_episodes": len(episodes),
        "n_samples": n,
        "steps_per_epoch": steps_per_epoch,
        "warmup_steps": warmup,
        "resumed_from": start,
    }

    def checkpoint(epoch: int) -> None:
        save_checkpoint(
            {
                "format": CHECKPOINT_FORMAT,
                **identity,
                "dims": {"d_in": d_in, "d_out": d_out},
                "feature_names": list(data.feature_names),
                "normalizer": {"x": x_norm.state_dict(), "y": y_norm.state_dict()},
                "model": policy.state_dict(),
                "ema": ema.state_dict() if ema is not None else None,
                "optimizer": optimizer.state_dict(),
                "lr_scheduler": scheduler.state_dict(),
                "rng": _get_rng(shuffle),
                "epoch": epoch,
                "losses": list(losses),
                "versions": made_with,
            },
            ckpt_path,
            previous=ckpt_path.with_name(PREVIOUS_NAME),
        )

    transform_s = data.transform_s
    t_train = time.perf_counter()
    write_json_atomic(json_path, {**record, "status": "running", "epochs_completed": start, "losses": losses})
    bar = tqdm(
        range(start, config.epochs),
        initial=start,
        total=config.epochs,
        desc=f"train {pcfg.type} {space.kind}",
        disable=not progress,
        unit="epoch",
    )
    steps = 0
    for epoch in bar:
        policy.train()
        perm = torch.randperm(n, generator=shuffle).to(dev)
        total = torch.zeros((), device=dev)
        for i in range(0, n, config.batch_size):
            idx = perm[i : i + config.batch_size]
            with autocast(dev, precision):
                loss, _ = policy({"x": x[idx], "y": y[idx]})
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            scheduler.step()
            if ema is not None:
                ema.update(policy)
            total += loss.detach() * len(idx)
            steps += 1
        mean = float(total) / n
        if not math.isfinite(mean):
            raise RuntimeError(f"training diverged: mean loss {mean} in epoch {epoch + 1}")
        losses.append(mean)
        bar.set_postfix(loss=f"{mean:.4g}")
        done = epoch + 1
        if done % config.checkpoint_every == 0 or done == config.epochs:
            checkpoint(done)
        if on_epoch_end is not None:
            on_epoch_end(done, mean)
    bar.close()
    train_s = time.perf_counter() - t_train
    write_json_atomic(
        json_path,
        {
            **record,
            "status": "finished",
            "epochs_completed": config.epochs,
            "losses": losses,
            "timing": {"setup_s": t_train - t0, "transform_s": transform_s, "train_s": train_s, "steps": steps},
        },
    )
    return TrainResult(
        checkpoint=ckpt_path,
        run_json=json_path,
        epochs=config.epochs,
        losses=tuple(losses),
        resumed_from=start,
        n_samples=n,
        steps=steps,
        transform_s=transform_s,
        train_s=train_s,
    )


def _get_rng(shuffle: torch.Generator) -> dict:
    np_state: Any = np.random.get_state()  # the legacy tuple: (name, keys, pos, has_gauss, cached)
    return {
        "python": random.getstate(),
        "numpy": {
            "keys": torch.from_numpy(np_state[1].astype(np.int64)),
            "pos": int(np_state[2]),
            "has_gauss": int(np_state[3]),
            "cached_gaussian": float(np_state[4]),
        },
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        "shuffle": shuffle.get_state(),
    }


def _set_rng(state: dict, shuffle: torch.Generator) -> None:
    random.setstate(state["python"])
    np_state = state["numpy"]
    np.random.set_state(
        (
            "MT19937",
            np_state["keys"].numpy().astype(np.uint32),
            np_state["pos"],
            np_state["has_gauss"],
            np_state["cached_gaussian"],
        )
    )
    torch.set_rng_state(state["torch"].cpu())
    if state["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([s.cpu() for s in state["cuda"]])
    shuffle.set_state(state["shuffle"].cpu())
