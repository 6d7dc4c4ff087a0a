"""What the MLP at `--profile paper` costs on this CPU, before its grid is started: per task, CPU
seconds per epoch of the paper's recipe (5 x 512, each task's batch and epochs from the paper's
table) through `pst.train.train`, one torch thread, against the default profile's epoch in the
same run (the baseline), and the projected CPU hours of one training and of the paper's grid
(its seeds x P, T1 and T2 at the paper's λ), training alone (evaluation comes on top).

Run: `python benches/bench_paper_profile.py [--epochs 3] [--tasks rust-pusht,...]`. The tasks'
expert demonstrations come from `data/` (the main job's cache), recorded there where missing
(not timed). The CPU's model and ISA head the output: a time means nothing without them.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("TQDM_DISABLE", "1")
import torch  # noqa: E402
from pst.device import cpu_info  # noqa: E402
from pst.run.config import make_run_config  # noqa: E402
from pst.tasks import get_task  # noqa: E402
from pst.train import paper_config, train  # noqa: E402


def seconds_per_epoch(cfg, episodes, space, epochs: int) -> float:
    """Median CPU seconds of an epoch after the first (which pays the data windows)."""
    marks: list[float] = []
    with tempfile.TemporaryDirectory() as out:
        train(replace(cfg, epochs=epochs + 1), episodes, space, Path(out), seed=0, device="cpu",
              progress=False, on_epoch_end=lambda done, loss: marks.append(time.process_time()))  # fmt: skip
    steps = sorted(b - a for a, b in zip(marks, marks[1:]))
    return steps[len(steps) // 2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--epochs", type=int, default=3, help="epochs timed per recipe (after a first, untimed)")
    ap.add_argument("--tasks", default="rust-pusht,metaworld-pickplace,metaworld-assembly")
    ap.add_argument("--data-dir", default="data")
    args = ap.parse_args()
    torch.set_num_threads(1)
    cpu = cpu_info()
    print(
        f"CPU: {cpu['model']}, ISA {cpu['isa']}, {cpu['cores']} cores; torch {torch.__version__}, 1 thread; "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    total = 0.0
    for name in args.tasks.split(","):
        task = get_task(name)
        n = task.spec.n_demos
        path = Path(args.data_dir) / f"{name}-{n}-0.mcap"
        path.parent.mkdir(parents=True, exist_ok=True)
        episodes = task.load_demos(n, 0, path) if path.exists() else task.record_demos(n, 0, path)
        samples = sum(len(e) for e in episodes)
        paper = paper_config("mlp", task)
        default = make_run_config(name, "mlp").train
        space = task.problem_space("T2", task.spec.default_lam, paper.policy.history, paper.policy.chunk)
        s_paper = seconds_per_epoch(paper, episodes, space, args.epochs)
        s_default = seconds_per_epoch(default, episodes, space, args.epochs)
        seeds = task.spec.paper["mlp"].seeds
        training_h = s_paper * paper.epochs / 3600
        grid_h = training_h * seeds * 3
        total += grid_h
        print(
            f"{name}: {samples} samples; paper (batch {paper.batch_size}) {s_paper:.2f} s/epoch, default "
            f"(batch {default.batch_size}) {s_default:.2f} s/epoch, ratio {s_paper / s_default:.2f}; "
            f"a paper training ({paper.epochs} epochs) {training_h:.2f} CPU h, the grid ({seeds} seeds x 3 spaces) "
            f"{grid_h:.1f} CPU h"
        )
    print(f"all tasks' grids: {total:.1f} CPU h of training ({total / os.cpu_count():.1f} h on {os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
