"""Latency of `PolicyRunner.act`, one robot at control rate, against the deployment targets:
the MLP at the paper's size p99 <= 2 ms, the Diffusion Policy at the default profile's size with
DDIM 16 steps p99 <= 100 ms (inside PushT's 10 Hz control period).

Each policy is briefly trained on PushT demonstrations in T2 (its weights do not change its cost),
then drives one PushT episode per repetition through the runner, one `act` per env step, as a
robot's control loop would; the env's own time is not counted. p50/p99 are over every call, and
over the calls that ran the network (the others pop a queued action of the chunk). Beside the
wall time, the CPU time of the calling thread (`time.thread_time`; torch runs on it with one
thread) separates the runner's own cost from the waits of a loaded machine's scheduler.

    python benches/bench_deploy.py [--steps 200] [--repeats 2] [--threads 1] [--device cpu]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from pst.deploy import PolicyRunner
from pst.policies import DiffusionConfig, MLPConfig
from pst.tasks import get_task
from pst.tasks.spec import QUICK
from pst.train import TrainConfig, train

TARGETS_MS = {"mlp": 2.0, "diffusion": 100.0}
"""p99 targets per act() call (issue 14)."""


def _bench(name: str, checkpoint: Path, task, steps: int, repeats: int, device: str, **sampling) -> None:
    t0 = time.perf_counter()
    runner = PolicyRunner(checkpoint, device=device, **sampling)
    load_s = time.perf_counter() - t0
    inits = task.sample_initial_states("id", repeats, 0)
    cpu = []
    for init in inits:
        env = task.make_batch_env(init[None])
        runner.reset()
        obs = env.reset()
        for _ in range(steps):
            start = time.thread_time()
            action = runner.act(obs[0])
            cpu.append(time.thread_time() - start)
            obs, _, _ = env.step(action[None])
        env.close()
    s = runner.latency.summary()
    cpu_p50, cpu_p99 = 1e3 * np.percentile(cpu, [50, 99])
    target = TARGETS_MS[runner.info()["policy"]]
    verdict = "meets" if s["p99_ms"] <= target else "misses"
    print(f"{name}: target p99 <= {target:g} ms per act(); wall p99 {verdict} it (load + warm-up {load_s:.2f} s)")
    print(
        f"  wall  act p50 {s['p50_ms']:8.3f} ms  p99 {s['p99_ms']:8.3f} ms  max {s['max_ms']:8.2f} ms   "
        f"inference calls ({s['inference_calls']}/{s['calls']}) p50 {s['inference_p50_ms']:8.3f} ms  "
        f"p99 {s['inference_p99_ms']:8.3f} ms"
    )
    print(f"  CPU   act p50 {cpu_p50:8.3f} ms  p99 {cpu_p99:8.3f} ms")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=200, help="act() calls per episode")
    p.add_argument("--repeats", type=int, default=2, help="episodes per policy, from different ID starts")
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads (a robot process uses one core)")
    p.add_argument("--device", default="cpu", help="cpu, cuda, auto")
    p.add_argument("--demos", type=int, default=10, help="demonstrations of the brief training")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    task = get_task("rust-pusht")
    demos = task.collect_demos(args.demos, 0)
    dp = replace(DiffusionConfig(), **QUICK["diffusion"].policy)
    policies = {"mlp": MLPConfig(), "diffusion": dp}
    print(
        f"PolicyRunner.act on {args.device}, {args.threads} torch thread(s), {args.repeats} PushT episodes x "
        f"{args.steps} steps per policy, T2"
    )
    with tempfile.TemporaryDirectory() as tmp:
        checkpoints = {}
        for kind, config in policies.items():
            space = task.problem_space("T2", None, config.history, config.chunk)
            run = TrainConfig(policy=config, epochs=1, batch_size=256)
            checkpoints[kind] = train(run, demos, space, Path(tmp) / kind, seed=0, device="cpu", progress=False)
        mlp = MLPConfig()
        _bench(
            f"MLP {mlp.hidden_layers}x{mlp.hidden_dim} (paper)",
            checkpoints["mlp"].checkpoint,
            task,
            args.steps,
            args.repeats,
            args.device,
        )
        for steps in (dp.num_inference_steps, 16):
            _bench(
                f"DP {dp.n_layers}x{dp.d_model} (default), DDIM {steps}",
                checkpoints["diffusion"].checkpoint,
                task,
                args.steps,
                args.repeats,
                args.device,
                sampler="ddim",
                num_inference_steps=steps,
            )


if __name__ == "__main__":
    main()
