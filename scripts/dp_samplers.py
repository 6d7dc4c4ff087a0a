#!/usr/bin/env python
"""DDPM against DDIM on one trained Diffusion Policy: ID/OOD success and final reward, and the
evaluation's wall time, for each sampler and step count, on the same fixed validation starts and
seeds (never the evaluation starts: this chooses the sampler the published runs use).

The checkpoint's own DDPM noise schedule is kept; only the inference sampler and its number of
steps change (a model trained with 100 DDPM steps can be sampled with DDIM at fewer steps).

    python scripts/dp_samplers.py runs/dp-default/train/T2/seed0/last.pt --out docs/runs/dp-samplers.json
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import get_args


def parse_variants(text: str) -> list[tuple[str, int]]:
    """`ddpm:100,ddim:8` as `[("ddpm", 100), ("ddim", 8)]`; a ValueError says what is wrong."""
    from pst.policies.config import Sampler

    variants = []
    for spec in text.split(","):
        sampler, sep, steps = spec.strip().partition(":")
        if sampler not in get_args(Sampler) or not sep or not steps.isdigit() or int(steps) < 1:
            raise ValueError(
                f"--variants: expected sampler:steps with sampler in {get_args(Sampler)} and steps >= 1, got {spec!r}"
            )
        variants.append((sampler, int(steps)))
    return variants


def main() -> None:
    from pst.eval.sets import VALIDATION_SEED, check_not_eval_seed

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("--variants", default="ddpm:100,ddim:16,ddim:8", help="sampler:steps, comma-separated")
    ap.add_argument("--n-id", type=int, default=100, help="ID validation starts")
    ap.add_argument("--n-ood", type=int, default=100, help="OOD validation starts")
    ap.add_argument(
        "--starts-seed",
        type=int,
        default=VALIDATION_SEED,
        help="seed of the validation starts (not the evaluation seed)",
    )
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default: 1, one core)")
    ap.add_argument("--out", type=Path, default=None, help="write the table as JSON here")
    args = ap.parse_args()
    try:
        check_not_eval_seed(args.starts_seed, "--starts-seed")
        variants = parse_variants(args.variants)
    except ValueError as e:
        ap.error(str(e))

    import torch
    from pst.eval.rollout import rollout
    from pst.eval.sets import make_validation_sets
    from pst.fileio import write_json_atomic
    from pst.tasks import get_task
    from pst.train import Agent

    torch.set_num_threads(args.threads)
    task = get_task("rust-pusht")
    sets = make_validation_sets(task, args.n_id, args.n_ood, args.starts_seed)
    splits = sets.splits
    rows = []
    for sampler, steps in variants:
        agent = Agent.from_checkpoint(
            args.checkpoint, device="cpu", seed=args.starts_seed, num_inference_steps=steps, sampler=sampler
        )
        env = task.make_batch_env(sets.inits)
        t0 = time.perf_counter()
        res = rollout(agent, env, task.spec.horizon, progress=True)
        wall = time.perf_counter() - t0
        env.close()
        row = {"sampler": sampler, "steps": steps, "eval_s": wall, "threads": torch.get_num_threads()}
        for split in ("id", "ood"):
            m = splits == split
            row[split] = {
                "n": int(m.sum()),
                "success": float(res.success[m].mean()),
                "final_reward": float(res.final_reward[m].mean()),
            }
        rows.append(row)
        print(
            f"{sampler.upper()} {steps:>3} steps: ID success {row['id']['success']:.2f} reward {row['id']['final_reward']:7.1f} | "
            f"OOD success {row['ood']['success']:.2f} reward {row['ood']['final_reward']:7.1f} | {wall:6.1f} s",
            flush=True,
        )
        if args.out:  # after every variant, atomically: an interruption keeps the ones finished
            table = {"checkpoint": str(args.checkpoint), "n_id": args.n_id, "n_ood": args.n_ood}
            write_json_atomic(args.out, {**table, "starts_seed": args.starts_seed, "rows": rows})
    if args.out:
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
