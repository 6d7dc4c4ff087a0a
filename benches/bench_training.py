"""Training speed of both policies at the paper's sizes, and the share of the problem-space
transforms in it, in one process and run.

Each policy trains through `pst.train.train` itself (the real loop: batches, optimiser, LR
schedule, EMA) in T2 on PushT-shaped synthetic episodes (SE(2) point EE, one block, one
goal). Steps/s comes from the median epoch between the first one and the last one, so neither
warm-up nor the final checkpoint counts. CPU time (all threads of this process) is printed
next to wall time, since on a machine shared with other jobs wall time swings with their load.
The transforms are applied once per run to the whole dataset (`make_dataset`); their share is
reported against one epoch of training on the full dataset and against the paper's whole run.

The baseline, in the same process and interleaved with the training epochs: a bare PyTorch
loop (the same policy, optimiser and batch size on pre-normalised random tensors: forward,
backward, step, nothing else), so that the ratio shows what the loop itself adds.

Run: `python benches/bench_training.py` (defaults fit a few minutes on 2 CPU cores;
`--dp-steps` can be raised on a GPU).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from dataclasses import replace

import numpy as np
import torch
from pst.data.episode import Episode
from pst.data.windows import make_dataset
from pst.device import autocast
from pst.policies import make_policy
from pst.run.config import make_run_config
from pst.tasks import get_task
from pst.train import TrainConfig, paper_config, resolve_device, train
from pst.transforms.observation import Observation
from pst.transforms.problem_space import ProblemSpace


def pusht_episodes(n: int, length: int, seed: int) -> list[Episode]:
    """Random-walk EE, a slowly drifting block, the fixed goal; values in PushT's pixels."""
    rng = np.random.default_rng(seed)
    eps = []
    for _ in range(n):
        ee = np.zeros((length, 3))
        ee[:, :2] = rng.uniform(50, 450, 2) + np.cumsum(rng.normal(0, 5, (length, 2)), axis=0)
        block = np.concatenate(
            [
                rng.uniform(100, 400, 2) + np.cumsum(rng.normal(0, 1, (length, 2)), 0),
                rng.uniform(-np.pi, np.pi, (length, 1)),
            ],
            -1,
        )
        obs = Observation(
            ee, block[:, None], np.broadcast_to([[256.0, 256.0]], (length, 1, 2)).copy(), np.zeros((length, 0))
        )
        actions = np.roll(ee[:, :2], -1, axis=0)
        eps.append(Episode(obs, actions, np.zeros(length), block[0].copy(), False))
    return eps


def space_for(history: int, chunk: int) -> ProblemSpace:
    return ProblemSpace(
        kind="T2",
        dim=2,
        frame="translation",
        action="absolute",
        entity_names=("block",),
        target_names=("goal",),
        lam=150.0,
        history=history,
        chunk=chunk,
    )


def now() -> tuple[float, float]:
    """Wall time and this process's CPU time (all threads), in seconds."""
    return time.perf_counter(), time.process_time()


class BareLoop:
    """Forward, backward and optimiser step alone: the same policy, optimiser and batch size
    on fixed pre-normalised random tensors, at a precision (`fp32`, `bf16`), optionally with the
    denoiser compiled by `torch.compile`."""

    def __init__(
        self, cfg: TrainConfig, space: ProblemSpace, device: str, precision: str = "fp32", compiled: bool = False
    ):
        torch.manual_seed(0)
        self.policy = make_policy(cfg.policy, space.input_dim, space.action_dim).to(device).train()
        if compiled:
            self.policy.model = torch.compile(self.policy.model)
        self.opt = self.policy.make_optimizer()
        self.x = torch.randn(cfg.batch_size, space.input_dim, device=device)
        self.y = torch.rand(cfg.batch_size, space.chunk, space.action_dim, device=device) * 2 - 1
        self.device = device
        self.autocast = lambda: autocast(torch.device(device), precision)
        self.run(2)

    def run(self, steps: int) -> tuple[float, float]:
        """Wall and CPU seconds of `steps` steps."""
        t0 = now()
        for _ in range(steps):
            with self.autocast():
                loss, _ = self.policy({"x": self.x, "y": self.y})
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            self.opt.step()
        if self.device.startswith("cuda"):
            torch.cuda.synchronize()
        t1 = now()
        return t1[0] - t0[0], t1[1] - t0[1]


def bench(name: str, cfg: TrainConfig, episodes: list[Episode], steps: int, device: str) -> None:
    space = space_for(cfg.policy.history, cfg.policy.chunk)
    # The transform cost on the whole dataset, as a run pays it once.
    transform_s = min(make_dataset(episodes, space).transform_s for _ in range(3))
    n_full = sum(len(e) for e in episodes)
    steps_full = math.ceil(n_full / cfg.batch_size)

    # Train on a prefix of the dataset with `per_epoch` batches, so that a few short epochs
    # cover the timed steps; the step cost does not depend on the dataset size. Exactly
    # `per_epoch` full batches: a partial last batch would flatter the per-step time.
    if n_full < cfg.batch_size:
        raise ValueError(f"episodes: {n_full} windows, fewer than one batch of {cfg.batch_size}")
    per_epoch = max(1, min(n_full // cfg.batch_size, steps // 9))
    epochs = math.ceil(steps / per_epoch) + 2
    need = per_epoch * cfg.batch_size
    subset, total = [], 0
    for e in episodes:
        if total >= need:
            break
        k = min(len(e), need - total)
        subset.append(Episode(e.obs[:k], e.actions[:k], e.rewards[:k], e.init, e.success))
        total += k

    # After each training epoch the callback runs the bare loop for as many steps, so that
    # both see the same load of a shared machine; epoch k's time runs from the end of the
    # callback after epoch k - 1 to the callback after epoch k. Epoch 1 (warm-up) and the
    # last epoch (its checkpoint) are not timed.
    bare = BareLoop(cfg, space, device)
    train_t: list[tuple[float, float]] = []
    bare_t: list[tuple[float, float]] = []
    epoch_start = [now()]

    def on_epoch_end(done: int, loss: float) -> None:
        end = now()
        if 2 <= done < epochs:
            train_t.append((end[0] - epoch_start[0][0], end[1] - epoch_start[0][1]))
        if done < epochs - 1:
            bare_t.append(bare.run(per_epoch))
        epoch_start[0] = now()

    run = replace(cfg, epochs=epochs, checkpoint_every=10**9)
    with tempfile.TemporaryDirectory() as out:
        res = train(run, subset, space, out, seed=0, device=device, progress=False, on_epoch_end=on_epoch_end)
    if res.n_samples != need:
        raise RuntimeError(f"trained on {res.n_samples} windows, expected {need}")
    wall, cpu = np.median(np.array(train_t), axis=0) / per_epoch
    bare_wall, bare_cpu = np.median(np.array(bare_t), axis=0) / per_epoch
    epoch_s = steps_full * wall
    run_s = epoch_s * cfg.epochs
    n_params = sum(p.numel() for p in bare.policy.parameters())
    print(
        f"{name}: {n_params:,} parameters, batch {cfg.batch_size}, {len(train_t)} x {per_epoch} steps timed, interleaved"
    )
    print(
        f"  pst.train.train   {1 / wall:8.2f} steps/s   wall {1e3 * wall:8.1f} ms/step   CPU {1e3 * cpu:8.1f} ms/step"
    )
    print(
        f"  bare torch loop   {1 / bare_wall:8.2f} steps/s   wall {1e3 * bare_wall:8.1f} ms/step   CPU {1e3 * bare_cpu:8.1f} ms/step"
    )
    print(f"  ratio train/bare  wall {wall / bare_wall:.3f}, CPU {cpu / bare_cpu:.3f} (per step)")
    print(
        f"  full dataset      {n_full} windows = {steps_full} steps/epoch = {epoch_s:.1f} s/epoch; "
        f"whole run ({cfg.epochs} epochs) = {run_s / 3600:.2f} h"
    )
    print(
        f"  transforms (T2)   {transform_s * 1e3:.1f} ms once per run = {100 * transform_s / (transform_s + epoch_s):.3f}% "
        f"of one epoch, {100 * transform_s / (transform_s + run_s):.5f}% of the whole run"
    )


def bench_precision(name: str, cfg: TrainConfig, steps: int, device: str, compiled: bool) -> None:
    """Steps/s of the bare loop in fp32, under bf16 autocast and (optionally) compiled bf16,
    interleaved in rounds so that every variant sees the same machine load."""
    space = space_for(cfg.policy.history, cfg.policy.chunk)
    variants = {"fp32": BareLoop(cfg, space, device, "fp32"), "bf16": BareLoop(cfg, space, device, "bf16")}
    if compiled:
        variants["bf16 compiled"] = BareLoop(cfg, space, device, "bf16", compiled=True)
        variants["fp32 compiled"] = BareLoop(cfg, space, device, "fp32", compiled=True)
    per_round = max(1, steps // 5)
    wall: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(5):
        for key, loop in variants.items():
            wall[key].append(loop.run(per_round)[0] / per_round)
    base = float(np.median(wall["fp32"]))
    print(f"{name}: batch {cfg.batch_size}, 5 interleaved rounds x {per_round} steps, median wall per step")
    for key, times in wall.items():
        t = float(np.median(times))
        print(f"  {key:<14} {1 / t:8.2f} steps/s   {1e3 * t:8.1f} ms/step   {base / t:5.2f}x fp32")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mlp-steps", type=int, default=45, help="MLP optimiser steps timed (batch 1024)")
    ap.add_argument("--dp-steps", type=int, default=3, help="Diffusion Policy optimiser steps timed (batch 256)")
    ap.add_argument("--precision-steps", type=int, default=10, help="steps per variant of the fp32/bf16 comparison")
    ap.add_argument("--compile", action="store_true", help="also time torch.compile'd denoisers (minutes to compile)")
    ap.add_argument("--episodes", type=int, default=200, help="synthetic demonstrations (the paper: 200)")
    ap.add_argument("--length", type=int, default=150, help="steps per demonstration")
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    ap.add_argument("--device", default="auto", help="auto, cpu or cuda")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    device = str(resolve_device(args.device))
    episodes = pusht_episodes(args.episodes, args.length, seed=0)
    print(
        f"device {device}, {torch.get_num_threads()} threads, torch {torch.__version__}; "
        f"{args.episodes} episodes x {args.length} steps, PushT-shaped, T2 (lambda = 150 px); "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    bench("MLP (5 x 512)", paper_config("mlp", get_task("rust-pusht")), episodes, args.mlp_steps, device)
    bench(
        "Diffusion Policy (8 layers, width 256)",
        paper_config("diffusion", get_task("rust-pusht")),
        episodes,
        args.dp_steps,
        device,
    )
    default_dp = make_run_config("rust-pusht", "diffusion").train
    bench("Diffusion Policy, default profile", default_dp, episodes, 45, device)
    bench_precision(
        "DP precision, the paper's size (8 x 256)",
        paper_config("diffusion", get_task("rust-pusht")),
        args.precision_steps,
        device,
        args.compile,
    )
    bench_precision(
        "DP precision, default profile (4 x 64)", default_dp, 5 * args.precision_steps, device, args.compile
    )
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
