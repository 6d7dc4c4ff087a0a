"""The `pst` command: `pst collect`, `pst teleop`, `pst info` (also `python -m pst`).

Each subcommand is one `_add_<name>(subparsers)` function that declares its options and sets
`run` to the function that executes it; adding a subcommand means adding one such function
to `SUBCOMMANDS`.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from pst import __version__
from pst.tasks import TASK_NAMES


def _add_collect(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "collect",
        help="record scripted-expert demonstrations into an MCAP dataset",
        description="Run the task's scripted expert from seeded in-distribution starts and write every "
        "episode (successful or not; success is recorded) to an MCAP dataset.",
    )
    p.add_argument("--env", required=True, choices=TASK_NAMES, help="the task to collect demonstrations for")
    p.add_argument("--demos", type=int, default=None, help="number of episodes (default: the task's, 200 for rust-pusht)")
    p.add_argument("--out", type=Path, required=True, help="the dataset file to write (.mcap); replaced atomically")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial states and of the expert (default: 0)")
    p.set_defaults(run=_run_collect)


def _run_collect(args: argparse.Namespace) -> int:
    from pst.data.demos import collect_demos
    from pst.tasks import get_task

    task = get_task(args.env)
    n = task.n_demos if args.demos is None else args.demos
    if n < 1:
        raise ValueError(f"--demos: expected at least 1, got {n}")
    episodes = collect_demos(task, n, args.seed, args.out)
    path = Path(args.out)
    lengths = np.array([len(e) for e in episodes])
    successes = np.array([e.success for e in episodes])
    print(
        f"{task.name}: {len(episodes)} episodes, success {successes.mean():.1%} ({successes.sum()}/{len(episodes)}), "
        f"mean length {lengths.mean():.1f} steps (successful {lengths[successes].mean() if successes.any() else float('nan'):.1f})"
    )
    size = path.stat().st_size
    print(f"wrote {path} ({size / 1e6:.1f} MB)" if size >= 1e5 else f"wrote {path} ({size / 1e3:.1f} kB)")
    return 0


def _add_teleop(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "teleop",
        help="record human demonstrations with the mouse (pygame window)",
        description="Open a window on the env; the mouse position is the commanded agent position. An episode "
        "starts at the first mouse movement and ends at success, at the horizon, or with SPACE; then K keeps "
        "it and D discards it. Q or closing the window writes the kept episodes and exits.",
    )
    p.add_argument("--env", default="rust-pusht", choices=("rust-pusht",), help="the task (default: rust-pusht)")
    p.add_argument("--out", type=Path, required=True, help="the dataset file to write (.mcap); replaced atomically")
    p.add_argument("--seed", type=int, default=0, help="seed of the in-distribution initial states (default: 0)")
    p.add_argument("--window", type=int, default=750, help="window side in screen pixels (default: 750)")
    p.add_argument("--fps", type=float, default=10.0, help="control steps per second of wall time (default: 10, the env's rate)")
    p.set_defaults(run=_run_teleop)


def _run_teleop(args: argparse.Namespace) -> int:
    from pst.teleop import TeleopConfig, teleop

    result = teleop(args.out, TeleopConfig(env=args.env, seed=args.seed, window=args.window, fps=args.fps))
    print(f"kept {result.kept} of {result.finished} finished episodes; wrote {result.path}")
    return 0


def _add_info(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "info",
        help="print a dataset's metadata and a per-episode summary",
        description="Read an MCAP dataset (checking every CRC) and print its metadata and one line per episode.",
    )
    p.add_argument("dataset", type=Path, help="the dataset file (.mcap)")
    p.add_argument("--lam", type=_radii, default=None, metavar="λ[,λ...]",
                   help="T2 radii to report the clipped share of demonstrated states for "
                        "(default: the dataset task's λ)")  # fmt: skip
    p.set_defaults(run=_run_info)


def _radii(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated radii, got {text!r}") from None
    if not values or any(not np.isfinite(v) or v <= 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected positive radii, got {text!r}")
    return values


def _run_info(args: argparse.Namespace) -> int:
    from pst.data.dataset import read_dataset

    data = read_dataset(args.dataset)
    m, layout = data.metadata, data.metadata.layout
    print(f"{args.dataset}: pst dataset v{m.format_version}, written by pst {m.pst_version}")
    print(f"  task      {m.task}   source {m.source}   seed {m.seed}")
    print(f"  params    {m.params}")
    print(f"  pose      {layout.pose}   dt {layout.dt} s")
    print(f"  entities  {', '.join(layout.entities) or '-'}   targets {', '.join(layout.targets) or '-'}   "
          f"extras {', '.join(layout.extras) or '-'}")
    print(f"  action    {', '.join(layout.actions)}   init {', '.join(layout.init)}")
    episodes = data.episodes
    if not episodes:
        print("  no episodes")
        return 0
    lengths = np.array([len(e) for e in episodes])
    successes = np.array([e.success for e in episodes])
    print(f"  {len(episodes)} episodes, {lengths.sum()} steps, success {successes.mean():.1%}, "
          f"mean length {lengths.mean():.1f}")
    _print_locality(episodes, layout, args.lam if args.lam is not None else _task_lam(m.task))
    print(f"  {'episode':>7} {'length':>6} {'success':>7} {'final reward':>12}  init ({', '.join(layout.init)})")
    for i, e in enumerate(episodes):
        init = ", ".join(f"{v:.4g}" for v in e.init)
        print(f"  {i:>7} {len(e):>6} {str(e.success):>7} {e.rewards[-1]:>12.4g}  {init}")
    return 0


def _task_lam(task: str) -> tuple[float, ...]:
    from pst.tasks import get_task

    return (float(get_task(task).default_lam),) if task in TASK_NAMES else ()


def _print_locality(episodes, layout, lams: tuple[float, ...]) -> None:
    """Percentiles of every entity's and target's distance from the EE, and the share beyond
    each λ: the states whose position T2 would move onto its ball."""
    from pst.transforms.locality import ee_distances
    from pst.transforms.observation import Observation

    dist = ee_distances(Observation.concatenate([e.obs for e in episodes]), layout.entities, layout.targets)
    cols = [f"beyond λ={lam:g}" for lam in lams]
    width = max(len(n) for n in dist.names)
    print("  distance from the EE over all steps (T2 clips what lies beyond λ):")
    print(f"  {'':>{width}} {'p50':>8} {'p90':>8} {'p99':>8} {'max':>8}" + "".join(f"  {c}" for c in cols))
    shares = [dist.beyond(lam) for lam in lams]
    for i, name in enumerate(dist.names):
        p50, p90, p99, top = np.percentile(dist.distances[:, i], [50, 90, 99, 100])
        cells = "".join(f"  {100 * s[i]:>{len(c) - 1}.1f}%" for s, c in zip(shares, cols))
        print(f"  {name:>{width}} {p50:>8.4g} {p90:>8.4g} {p99:>8.4g} {top:>8.4g}{cells}")


SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (_add_collect, _add_teleop, _add_info)


def build_parser() -> argparse.ArgumentParser:
    """The `pst` argument parser with every subcommand of `SUBCOMMANDS`."""
    parser = argparse.ArgumentParser(
        prog="pst", description="pst: problem space transformations for out-of-distribution generalisation in BC."
    )
    parser.add_argument("--version", action="version", version=f"pst {__version__}", help="print the version and exit")
    subparsers = parser.add_subparsers(title="commands", metavar="COMMAND", required=True)
    for add in SUBCOMMANDS:
        add(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the `pst` command with `argv` (default: `sys.argv[1:]`); returns the exit status.

    A `ValueError` (bad input, an unreadable dataset) is reported on stderr as one line
    with exit status 2, not as a traceback.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except ValueError as err:
        print(f"pst: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # `pst info ... | head`: the reader left; say nothing more, and keep Python's exit-time
        # flush from raising again on the closed pipe.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
