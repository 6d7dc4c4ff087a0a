"""The `pst` command: `pst collect`, `pst teleop`, `pst info` (also `python -m pst`).

Each subcommand is one `_add_<name>(subparsers)` function that declares its options and sets
`run` to the function that executes it; adding a subcommand means adding one such function
to `SUBCOMMANDS`.

Mistakes are one line on stderr that names the argument or file and what to do, never a
traceback (`report_errors`, which `train.py` uses too): exit status 2 for a usage error (a
bad argument, a file whose content is not what it should be), 1 for a failure (a file that
cannot be read or written, no display, out of memory). `--debug` or `PST_DEBUG=1` shows the
traceback instead.
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from pst import __version__
from pst.tasks import TASK_NAMES

DEBUG_ENV = "PST_DEBUG"
"""Set to 1 to see the traceback of an error (as `--debug` does)."""


def _seed(text: str) -> int:
    """A seed argument: an integer in [0, 2**64), as the Rust side takes it."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 0 <= value < 2**64:
        raise argparse.ArgumentTypeError(f"expected an integer in [0, 2**64), got {text}")
    return value


def _writable(arg: str, path: Path) -> None:
    """Fail now, not after the work, when `path` cannot be written: create its directory and a
    probe file in it (permissions alone do not tell, e.g. for root or a read-only mount)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    probe = path.parent / f".{path.name}.{os.getpid()}.probe"
    try:
        probe.open("xb").close()
    except OSError as err:
        raise type(err)(err.errno, err.strerror, str(path)) from None
    probe.unlink()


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
    p.add_argument("--seed", type=_seed, default=0, help="seed of the initial states and of the expert (default: 0)")
    p.set_defaults(run=_run_collect)


def _run_collect(args: argparse.Namespace) -> int:
    from pst.data.demos import collect_demos
    from pst.tasks import get_task

    task = get_task(args.env)
    n = task.n_demos if args.demos is None else args.demos
    if n < 1:
        raise UsageError(f"--demos: expected at least 1, got {n}")
    _writable("--out", args.out)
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
    p.add_argument("--out", type=Path, required=True,
                   help="the dataset file to write (.mcap); an existing file is kept unless --force")  # fmt: skip
    p.add_argument("--force", action="store_true",
                   help="replace an existing --out (a session that keeps no episode never replaces it)")  # fmt: skip
    p.add_argument("--seed", type=_seed, default=0, help="seed of the in-distribution initial states (default: 0)")
    p.add_argument("--window", type=int, default=750, help="window side in screen pixels (default: 750)")
    p.add_argument("--fps", type=float, default=10.0, help="control steps per second of wall time (default: 10, the env's rate)")
    p.set_defaults(run=_run_teleop)


def _run_teleop(args: argparse.Namespace) -> int:
    from pst.teleop import TeleopConfig, teleop

    if args.out.exists() and not args.force:
        raise UsageError(f"--out: {args.out} already exists; choose another path, or pass --force to replace it")
    config = TeleopConfig(env=args.env, seed=args.seed, window=args.window, fps=args.fps)
    _writable("--out", args.out)
    result = teleop(args.out, config, force=args.force)
    if result.path is None:
        print(f"kept 0 of {result.finished} finished episodes; {args.out} left as it was")
    else:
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

    if not args.dataset.is_file():
        what = "is a directory" if args.dataset.is_dir() else "does not exist"
        raise UsageError(f"dataset: {args.dataset} {what}; give the path of a .mcap dataset")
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
    parser.add_argument("--debug", action="store_true",
                        help=f"show the traceback of an error instead of one line (also: {DEBUG_ENV}=1)")  # fmt: skip
    subparsers = parser.add_subparsers(title="commands", metavar="COMMAND", required=True)
    for add in SUBCOMMANDS:
        add(subparsers)
    return parser


class UsageError(ValueError):
    """A mistake in the command line itself: exit status 2."""


_HINTS = {
    errno.ENOENT: "check the path",
    errno.EACCES: "check its permissions, or choose another location",
    errno.EPERM: "check its permissions, or choose another location",
    errno.EROFS: "the file system is read-only; choose another location",
    errno.ENOSPC: "the disk is full; free some space or choose another location",
    errno.EISDIR: "give a file, not a directory",
    errno.ENOTDIR: "a part of the path is a file, not a directory",
}


def debug_requested(flag: bool = False) -> bool:
    """`--debug`, or `PST_DEBUG` set to anything but empty or 0."""
    return flag or os.environ.get(DEBUG_ENV, "") not in ("", "0")


def report_errors(prog: str, work: Callable[[], int], *, paths: dict[str, object] | None = None, debug: bool = False) -> int:
    """Run `work` and return its exit status; an error becomes one line on stderr.

    `paths` maps argument names (`--out`, `dataset`) to the paths they hold, so that an
    OSError about a file names the argument that gave it. Exit status: 2 for a ValueError (a
    bad argument, or a file whose content is wrong: the message names it), 1 for an OSError,
    MemoryError or RuntimeError (no display, training diverged), 130 for Ctrl-C. Any other
    exception is a bug: one line too, with the hint to re-run with --debug. With `debug`,
    every error propagates with its traceback.
    """
    by_path = {os.path.abspath(str(v)): k for k, v in (paths or {}).items() if v is not None}
    try:
        return work()
    except BrokenPipeError:
        # `pst info ... | head`: the reader left; say nothing more, and keep Python's exit-time
        # flush from raising again on the closed pipe.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as err:
        if debug:
            raise
        if isinstance(err, ValueError):
            message, status = str(err), 2
        elif isinstance(err, OSError) and err.filename is not None:
            arg = by_path.get(os.path.abspath(str(err.filename)))
            hint = _HINTS.get(err.errno or 0)
            message = f"{arg + ': ' if arg else ''}{err.filename}: {err.strerror or err}{'; ' + hint if hint else ''}"
            status = 1
        elif isinstance(err, (OSError, MemoryError, RuntimeError)):
            message, status = f"{err}" or type(err).__name__, 1
        else:
            message, status = f"unexpected {type(err).__name__}: {err} (re-run with --debug for the traceback)", 1
        print(f"{prog}: error: {message}", file=sys.stderr)
        return status
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


def main(argv: Sequence[str] | None = None) -> int:
    """Run the `pst` command with `argv` (default: `sys.argv[1:]`); returns the exit status
    (0, 2 for a usage error, 1 for a failure; see `report_errors`)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    paths = {name: getattr(args, name.lstrip("-").replace("-", "_"), None) for name in ("--out", "dataset")}
    return report_errors("pst", lambda: args.run(args), paths=paths, debug=debug_requested(args.debug))
