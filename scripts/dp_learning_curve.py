#!/usr/bin/env python
"""Learning curve of the Diffusion Policy on PushT: ID success against optimiser steps.

Trains one DP through `pst.train.train` (the real loop) on the task's expert demonstrations
and, every `--eval-every` epochs, rolls out the checkpoint's EMA policy on a fixed set of
validation starts (`--eval-id` ID and `--eval-ood` OOD, from `--starts-seed`, the same for every
variant; never the evaluation starts, whose numbers are published). One JSON line per evaluation goes to `--log`;
the variants of a study are separate invocations with their own `--tag`, and
`--plot` draws every variant of the logs into one figure.

    python scripts/dp_learning_curve.py --tag L4-D128-b256-sample-lr1e-3 --layers 4 --width 128 \
        --batch 256 --prediction sample --lr 1e-3 --epochs 60 --eval-every 10 --log curve.jsonl
    python scripts/dp_learning_curve.py --plot curve.jsonl --out docs/figures/dp-learning-curve.png
    python scripts/dp_learning_curve.py --table curve.jsonl
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path


def train_and_log(args: argparse.Namespace) -> None:
    import torch
    from pst.eval.sets import make_validation_sets
    from pst.run.schedule import evaluate_checkpoint
    from pst.tasks import get_task
    from pst.train import TrainConfig, paper_config, train

    torch.set_num_threads(args.threads)
    task = get_task("rust-pusht")
    demos_path = Path(args.data_dir) / f"rust-pusht-{args.demos}-0.mcap"
    episodes = (
        task.load_demos(args.demos, 0, demos_path)
        if demos_path.exists()
        else task.record_demos(args.demos, 0, demos_path)
    )
    sets = make_validation_sets(task, args.eval_id, max(args.eval_ood, 1), args.starts_seed)
    if args.eval_ood == 0:
        sets = replace(sets, ood=sets.ood[:0])
    base = paper_config("diffusion", task).policy
    policy = replace(
        base,
        n_layers=args.layers,
        d_model=args.width,
        n_heads=args.heads,
        attn_dropout=args.dropout,
        prediction_type=args.prediction,
        lr=args.lr,
        warmup_steps=args.warmup,
        num_train_timesteps=args.train_timesteps,
        num_inference_steps=args.inference_steps,
        sampler="ddim",
        normalization=args.normalization,
        clip_sample=args.normalization == "minmax",
        ema=not args.no_ema,
        weight_decay=args.weight_decay,
        n_cond_layers=args.cond_layers,
    )
    cfg = TrainConfig(
        policy=policy,
        epochs=args.epochs,
        batch_size=args.batch,
        checkpoint_every=args.eval_every,
        precision=args.precision,
    )
    space = task.problem_space(args.space, None, policy.history, policy.chunk)
    out = Path(args.runs) / args.tag
    log = Path(args.log)
    t_start = time.perf_counter()

    def on_epoch_end(done: int, loss: float) -> None:
        if done % args.eval_every:
            return
        t0 = time.perf_counter()
        res = evaluate_checkpoint(out / "last.pt", task, sets, "cpu", seed=args.starts_seed)
        rec = {
            "tag": args.tag,
            "space": args.space,
            "epoch": done,
            "steps": done * steps_per_epoch,
            "loss": loss,
            "starts_seed": args.starts_seed,
            **{
                f"{split}_{key}": float(getattr(res, key)[sets.splits == split].mean())
                for split in ("id", "ood")[: 1 + bool(args.eval_ood)]
                for key in ("success", "final_reward")
            },
            "eval_s": time.perf_counter() - t0,
            "wall_s": time.perf_counter() - t_start,
            "config": {
                "layers": args.layers,
                "width": args.width,
                "batch": args.batch,
                "lr": args.lr,
                "prediction": args.prediction,
                "warmup": args.warmup,
                "dropout": args.dropout,
                "train_timesteps": args.train_timesteps,
                "inference_steps": args.inference_steps,
                "precision": args.precision,
                "normalization": args.normalization,
                "ema": not args.no_ema,
                "weight_decay": args.weight_decay,
                "cond_layers": args.cond_layers,
            },
        }
        with log.open("a") as f:
            f.write(json.dumps(rec) + "\n")
        print(json.dumps(rec), flush=True)

    n_windows = sum(len(e) for e in episodes)
    steps_per_epoch = -(-n_windows // args.batch)
    train(cfg, episodes, space, out, seed=args.seed, device="cpu", progress=False, on_epoch_end=on_epoch_end)


def table(logs: list[Path]) -> None:
    """One line per evaluation of every log: tag, epoch, steps, then ID and OOD success and mean
    final reward (OOD where the log has it)."""
    print(
        f"{'tag':14s}{'epoch':>6s}{'steps':>7s}{'ID success':>12s}{'ID reward':>11s}{'OOD success':>13s}{'OOD reward':>12s}"
    )
    for log in logs:
        for r in (json.loads(line) for line in log.read_text().splitlines() if line.strip()):
            ood = (
                f"{r['ood_success']:>13.3f}{r['ood_final_reward']:>12.1f}"
                if "ood_success" in r
                else f"{'-':>13s}{'-':>12s}"
            )
            print(
                f"{r['tag']:14s}{r['epoch']:>6d}{r['steps']:>7d}{r['id_success']:>12.2f}{r['id_final_reward']:>11.1f}{ood}"
            )


def plot(logs: list[Path], out: Path, title: str) -> None:
    """Every variant (tag) of `logs` against optimiser steps: ID success and ID final reward, and
    OOD success where the logs have it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(line) for log in logs for line in log.read_text().splitlines() if line.strip()]
    with_ood = all("ood_success" in r for r in rows)
    columns = [("id_success", "ID success"), ("id_final_reward", "ID final reward (px)")]
    columns += [("ood_success", "OOD success")] * with_ood
    fig, axes = plt.subplots(1, len(columns), figsize=(5.5 * len(columns), 4))
    for tag in dict.fromkeys(r["tag"] for r in rows):
        mine = sorted((r for r in rows if r["tag"] == tag), key=lambda r: r["steps"])
        for ax, (key, _) in zip(axes, columns):
            value = [r.get(key, r.get("id_reward")) for r in mine]
            ax.plot([r["steps"] for r in mine], value, marker="o", markersize=3, label=tag)
    for ax, (key, label) in zip(axes, columns):
        ax.set_ylabel(f"{label} (fixed starts)")
        if key.endswith("success"):
            ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("optimiser steps")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


def main() -> None:
    from pst.eval.sets import VALIDATION_SEED, check_not_eval_seed

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plot", type=Path, nargs="+", help="draw the curves of these logs and exit")
    ap.add_argument(
        "--title", default="Diffusion Policy on PushT: learning curves on validation starts", help="the figure's title"
    )
    ap.add_argument("--table", type=Path, nargs="+", help="print the evaluations of these logs as a table and exit")
    ap.add_argument("--out", type=Path, default=Path("dp-learning-curve.png"))
    ap.add_argument("--tag")
    ap.add_argument("--space", default="T2")
    ap.add_argument("--layers", type=int, default=4)
    ap.add_argument("--width", type=int, default=128)
    ap.add_argument("--heads", type=int, default=4)
    ap.add_argument("--cond-layers", type=int, default=0, help="transformer encoder layers over the condition tokens")
    ap.add_argument("--dropout", type=float, default=0.0)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--weight-decay", type=float, default=0.1, help="AdamW's, on linear weights")
    ap.add_argument("--prediction", default="sample", choices=("epsilon", "sample"))
    ap.add_argument("--train-timesteps", type=int, default=100)
    ap.add_argument("--inference-steps", type=int, default=8)
    ap.add_argument("--precision", default="auto", choices=("auto", "fp32", "bf16"))
    ap.add_argument(
        "--normalization",
        default="minmax",
        choices=("minmax", "standard"),
        help="of inputs and action targets; standard turns the sampler's clipping to [-1, 1] off",
    )
    ap.add_argument("--no-ema", action="store_true", help="evaluate the trained weights, not their EMA")
    ap.add_argument("--epochs", type=int, default=60)
    ap.add_argument("--eval-every", type=int, default=10)
    ap.add_argument("--eval-id", type=int, default=50, help="ID validation starts")
    ap.add_argument("--eval-ood", type=int, default=0, help="OOD validation starts (0: ID only)")
    ap.add_argument(
        "--starts-seed",
        type=int,
        default=VALIDATION_SEED,
        help="seed of the validation starts (not the evaluation seed)",
    )
    ap.add_argument("--demos", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--data-dir", default="data")
    ap.add_argument("--runs", default="runs/dp-curve")
    ap.add_argument("--log", type=Path, default=Path("runs/dp-curve/curve.jsonl"))
    args = ap.parse_args()
    if args.table:
        table(args.table)
        return
    if args.plot:
        plot(args.plot, args.out, args.title)
        return
    if not args.tag:
        ap.error("--tag is required when training")
    try:
        check_not_eval_seed(args.starts_seed, "--starts-seed")
    except ValueError as e:
        ap.error(str(e))
    args.log.parent.mkdir(parents=True, exist_ok=True)
    train_and_log(args)


if __name__ == "__main__":
    main()
