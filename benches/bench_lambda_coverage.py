"""Wall and CPU time of `pst lambda` and `pst coverage` on a PushT dataset with the task's 500
evaluation starts (100 ID + 400 OOD): each command whole, as a user runs it (a fresh process,
imports included), and its phases in this process.

The CPU seconds of the child processes are given next to the wall seconds: on a machine shared
with other jobs the wall time grows with the load, the CPU time much less.

    python benches/bench_lambda_coverage.py [--dataset data/rust-pusht-200-0.mcap] [--lam auto,150,300]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def timed_command(argv: list[str]) -> tuple[float, float]:
    """Wall and CPU (user + system) seconds of `python -m pst ARGV` in a child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "pst", *argv], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--dataset",
        type=Path,
        default=Path("data/rust-pusht-200-0.mcap"),
        help="a PushT dataset (default: %(default)s; `pst collect --env rust-pusht --out ...` makes one)",
    )
    p.add_argument("--lam", default="auto,150,300", help="T2's λ values for coverage (default: %(default)s)")
    args = p.parse_args()

    from pst.data.dataset import read_dataset
    from pst.eval.coverage import coverage, evaluation_states
    from pst.eval.sets import make_eval_sets
    from pst.tasks import get_task
    from pst.transforms.locality import choose_lam, episode_distances

    print(f"{args.dataset}, load average {os.getloadavg()[0]:.1f}, {os.cpu_count()} CPUs")
    with tempfile.TemporaryDirectory() as tmp:
        figure = str(Path(tmp) / "f.png")
        rows = [
            ("pst lambda --json", ["lambda", str(args.dataset), "--json"]),
            ("pst lambda --plot", ["lambda", str(args.dataset), "--plot", figure]),
            ("pst coverage (expert states)", ["coverage", str(args.dataset), "--lam", args.lam, "--json"]),
            (
                "pst coverage --states initial",
                ["coverage", str(args.dataset), "--lam", args.lam, "--states", "initial", "--json"],
            ),
            ("pst coverage --plot", ["coverage", str(args.dataset), "--lam", args.lam, "--json", "--plot", figure]),
        ]
        print("whole commands (fresh process)      wall s    CPU s")
        for name, argv in rows:
            wall, cpu = timed_command(argv)
            print(f"  {name:<32} {wall:>8.2f} {cpu:>8.2f}")

    print("phases (this process)                wall s")
    t0 = time.perf_counter()
    data = read_dataset(args.dataset)
    t1 = time.perf_counter()
    layout = data.metadata.layout
    choice = choose_lam(episode_distances(data.episodes, layout.entities, layout.targets))
    t2 = time.perf_counter()
    task = get_task(data.metadata.task)
    sets = make_eval_sets(task, task.spec.n_eval_id, task.spec.n_eval_ood, 1000)
    t3 = time.perf_counter()
    states = evaluation_states(task, sets, "expert")
    t4 = time.perf_counter()
    lams = sorted({choice.lam if x == "auto" else float(x) for x in args.lam.split(",")})
    variants = [("P", None), ("T1", None)] + [("T2", lam) for lam in lams]
    t5 = time.perf_counter()
    coverage(task, data.episodes, variants, sets, states="initial")
    t6 = time.perf_counter()
    report = coverage(task, data.episodes, variants, sets, states="expert")
    t7 = time.perf_counter()
    steps = sum(len(e) for e in data.episodes)
    print(f"  read the dataset ({len(data.episodes)} episodes, {steps} steps) {t1 - t0:>6.2f}")
    print(f"  λ statistic (λ = {choice.lam:g})            {t2 - t1:>8.2f}")
    print(f"  sample the {len(sets.inits)} evaluation starts        {t3 - t2:>8.2f}")
    print(f"  expert from every start ({len(states.start)} states)  {t4 - t3:>6.2f}")
    print(f"  coverage, {len(variants)} spaces, initial states      {t6 - t5:>8.2f}")
    print(f"  coverage, {len(variants)} spaces, expert states       {t7 - t6:>8.2f}  (expert included)")
    print("  uncovered OOD: " + ", ".join(f"{k} {100 * v:.1f}%" for k, v in report.to_dict()["uncovered"].items()))


if __name__ == "__main__":
    main()
