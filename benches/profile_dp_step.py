"""Where a training step of the paper's Diffusion Policy (8 layers x 256, batch 256) spends its
time on this CPU, in fp32 and under bf16 autocast: torch.profiler's operators by self CPU time.

The step is bench_training.py's bare loop (forward, backward, AdamW step on fixed tensors), so
the table shows the network and optimiser alone. One torch thread, so that operator times add up
to the wall time of the step.

Run: `python benches/profile_dp_step.py [--steps 2] [--rows 15]`
"""

from __future__ import annotations

import argparse

import torch
from bench_training import BareLoop, space_for
from pst.tasks import get_task
from pst.train import paper_config


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2, help="profiled steps per precision (default: %(default)s)")
    ap.add_argument("--rows", type=int, default=15, help="operators listed per precision (default: %(default)s)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg = paper_config("diffusion", get_task("rust-pusht"))
    space = space_for(cfg.policy.history, cfg.policy.chunk)
    print(f"torch {torch.__version__}, 1 thread, paper DP (attention dropout {cfg.policy.attn_dropout}), batch 256")
    walls = {}
    for precision in ("fp32", "bf16"):
        loop = BareLoop(cfg, space, "cpu", precision)
        with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
            wall, _ = loop.run(args.steps)
        walls[precision] = wall / args.steps
        events = sorted(prof.key_averages(), key=lambda e: e.self_cpu_time_total, reverse=True)
        total = sum(e.self_cpu_time_total for e in events)
        print(f"\n{precision}: {walls[precision]:.2f} s/step (profiled)")
        for e in events[: args.rows]:
            share = 100 * e.self_cpu_time_total / total
            print(f"  {e.key:<32} {share:5.1f}%  {e.self_cpu_time_total / 1e6 / args.steps:6.3f} s/step  x{e.count}")
    print(f"\nbf16 / fp32 speed-up (profiled steps): {walls['fp32'] / walls['bf16']:.2f}x")


if __name__ == "__main__":
    main()
