"""What `pst sweep` costs over running its trainings one by one, and how many trainings at once
keep this machine busiest.

A small real grid (rust-pusht, MLP, P and T1, two seeds: four trainings and evaluations) runs
three times, each into a fresh directory:

  baseline   each run's `pst.run.job.run` called one after another in this process (the
             demonstrations collected once, as the sweep does), `--threads` torch threads
  sweep 1x2  `run_sweep` with one worker process of `--threads` threads: the same work plus the
             sweep's scheduling, index, worker start and closing report
  sweep 2x1  `run_sweep` with two worker processes of one thread each

The overhead is split into what a sweep pays once (starting its worker: a new Python importing
torch; its closing report) and what it pays per run (the rest), so that it can be read off for
a grid of any size: a paper grid has tens of runs of minutes each. On a shared machine the wall
times of the same run differ by more than the overhead; CPU seconds (the sweep's own process,
which only schedules, against its workers') are printed too, as they depend far less on the load.

    python benches/bench_sweep.py [--demos 50] [--epochs 20] [--eval-id 20] [--eval-ood 40] [--threads 2]
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--demos", type=int, default=50)
    p.add_argument("--epochs", type=int, default=20)
    p.add_argument("--eval-id", type=int, default=20)
    p.add_argument("--eval-ood", type=int, default=40)
    p.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="torch threads of the 1-job runs")
    args = p.parse_args()

    import torch
    from pst.cli.sweep import parse_spec
    from pst.run import job, sweep

    spec = parse_spec(
        {
            "env": "rust-pusht",
            "spaces": "P,T1",
            "seeds": "0-1",
            "epochs": args.epochs,
            "demos": args.demos,
            "eval-id": args.eval_id,
            "eval-ood": args.eval_ood,
        }
    )
    quiet = lambda *_: None  # noqa: E731
    print(
        f"rust-pusht MLP, P and T1 x 2 seeds = 4 runs: {args.demos} demos, {args.epochs} epochs, "
        f"{args.eval_id} + {args.eval_ood} starts; {os.cpu_count()} cores, torch {torch.__version__}; "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        root = Path(tmp)
        data = root / "data"
        # The demonstrations once, before any timing: every variant reads the same cached file.
        runs = sweep.prepare(sweep.expand(spec, data, device="cpu"), log=quiet)

        torch.set_num_threads(args.threads)
        cpu0 = resource.getrusage(resource.RUSAGE_SELF)
        t0 = time.perf_counter()
        per_run = []
        for r, cfg in runs:
            t = time.perf_counter()
            job.run(cfg, root / "baseline" / r.name, log=quiet, progress=False, report=False)
            per_run.append(time.perf_counter() - t)
        baseline = time.perf_counter() - t0
        baseline_cpu = _cpu(resource.getrusage(resource.RUSAGE_SELF)) - _cpu(cpu0)
        print(
            f"  baseline   {baseline:7.1f} s  (runs: {', '.join(f'{s:.1f}' for s in per_run)} s), "
            f"CPU {baseline_cpu:.1f} s"
        )

        def timed_sweep(name: str, workers: int, threads: int) -> tuple[float, float]:
            out = root / name
            me, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
            t = time.perf_counter()
            sweep.run_sweep(
                spec, out, workers=workers, threads=threads, device="cpu", data_dir=data, log=quiet, progress=False,
                report=False,
            )  # fmt: skip
            runs_done = time.perf_counter() - t
            main_cpu = _cpu(resource.getrusage(resource.RUSAGE_SELF)) - _cpu(me)
            worker_cpu = _cpu(resource.getrusage(resource.RUSAGE_CHILDREN)) - _cpu(children)
            print(
                f"  {name}  CPU: sweep process {main_cpu:.2f} s (collection check, scheduling, index), "
                f"workers {worker_cpu:.1f} s = {worker_cpu / baseline_cpu:.3f} x baseline's"
            )
            t = time.perf_counter()
            from pst.eval.report import report_runs

            report_runs([out / "runs"], out)
            return runs_done, time.perf_counter() - t

        one, report_s = timed_sweep("sweep-1x2", 1, args.threads)
        # The worker start: a fresh interpreter importing torch and pst, as each pool worker does.
        import subprocess
        import sys

        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import torch, pst.run.job"], check=True)
        start_s = time.perf_counter() - t
        per_run_s = (one - start_s - baseline) / len(runs)
        print(f"  sweep 1x{args.threads}  {one:7.1f} s  + report {report_s:.1f} s")
        print(
            f"  overhead   {one + report_s - baseline:+.1f} s = {100 * (one + report_s - baseline) / baseline:+.1f}% "
            f"of this grid: once {start_s:.1f} s (worker start) + {report_s:.1f} s (report); "
            f"per run {per_run_s:+.2f} s = {100 * per_run_s / (baseline / len(runs)):+.2f}% of a run"
        )
        two, _ = timed_sweep("sweep-2x1", 2, 1)
        print(f"  sweep 2x1  {two:7.1f} s")
        print(
            f"  throughput 2 jobs x 1 thread / 1 job x {args.threads} threads = {one / two:.2f} "
            f"({3600 * len(runs) / two:.0f} vs {3600 * len(runs) / one:.0f} runs/h)"
        )
        print(f"load average at the end {os.getloadavg()[0]:.1f}")


def _cpu(usage: resource.struct_rusage) -> float:
    return usage.ru_utime + usage.ru_stime


if __name__ == "__main__":
    main()
