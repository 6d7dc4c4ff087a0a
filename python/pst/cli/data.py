"""`pst collect` and `pst info`: record a task's expert demonstrations, and read a dataset back."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pst.cli.args import radii, seed_value, writable
from pst.cli.errors import UsageError
from pst.tasks import TASK_NAMES

if TYPE_CHECKING:
    from pst.data.dataset import Dataset, Layout
    from pst.data.episode import Episode


def add_collect(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "collect",
        help="record scripted-expert demonstrations into an MCAP dataset",
        description="Run the task's scripted expert from seeded in-distribution starts and write every "
        "episode (successful or not; success is recorded) to an MCAP dataset.",
    )
    p.add_argument("--env", required=True, choices=TASK_NAMES, help="the task to collect demonstrations for")
    p.add_argument("--demos", type=int, default=None, help="number of episodes (default: the task's paper count)")
    p.add_argument("--out", type=Path, required=True, help="the dataset file to write (.mcap); replaced atomically")
    p.add_argument(
        "--seed", type=seed_value, default=0, help="seed of the initial states and of the expert (default: 0)"
    )
    p.set_defaults(run=_run_collect)


def _run_collect(args: argparse.Namespace) -> int:
    from pst.tasks import get_task

    task = get_task(args.env)
    n = task.spec.n_demos if args.demos is None else args.demos
    if n < 1:
        raise UsageError(f"--demos: expected at least 1, got {n}")
    writable(args.out)
    episodes = task.record_demos(n, args.seed, args.out)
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


def add_info(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "info",
        help="print a dataset's metadata and a per-episode summary",
        description="Read an MCAP dataset (checking every CRC) and print its metadata and one line per episode.",
    )
    p.add_argument("dataset", type=Path, help="the dataset file (.mcap)")
    p.add_argument(
        "--lam",
        type=radii,
        default=None,
        metavar="λ[,λ...]",
        help="T2 radii to report the clipped share of demonstrated states for " "(default: the dataset task's λ)",
    )
    p.set_defaults(run=_run_info)


def read_dataset_arg(path: Path) -> Dataset:
    """The dataset of the `dataset` argument, read with every CRC checked."""
    from pst.data.dataset import read_dataset

    if not path.is_file():
        what = "is a directory" if path.is_dir() else "does not exist"
        raise UsageError(f"dataset: {path} {what}; give the path of a .mcap dataset")
    return read_dataset(path)


def _run_info(args: argparse.Namespace) -> int:
    data = read_dataset_arg(args.dataset)
    m, layout = data.metadata, data.metadata.layout
    print(f"{args.dataset}: pst dataset v{m.format_version}, written by pst {m.pst_version}")
    print(f"  task      {m.task}   source {m.source}   seed {m.seed}")
    print(f"  params    {m.params}")
    print(f"  pose      {layout.pose}   dt {layout.dt} s")
    print(
        f"  entities  {', '.join(layout.entities) or '-'}   targets {', '.join(layout.targets) or '-'}   "
        f"extras {', '.join(layout.extras) or '-'}"
    )
    print(f"  action    {', '.join(layout.actions)}   init {', '.join(layout.init)}")
    episodes = data.episodes
    if not episodes:
        print("  no episodes")
        return 0
    lengths = np.array([len(e) for e in episodes])
    successes = np.array([e.success for e in episodes])
    print(
        f"  {len(episodes)} episodes, {lengths.sum()} steps, success {successes.mean():.1%}, "
        f"mean length {lengths.mean():.1f}"
    )
    _print_locality(episodes, layout, args.lam if args.lam is not None else task_lam(m.task))
    print(f"  {'episode':>7} {'length':>6} {'success':>7} {'final reward':>12}  init ({', '.join(layout.init)})")
    for i, e in enumerate(episodes):
        init = ", ".join(f"{v:.4g}" for v in e.init)
        print(f"  {i:>7} {len(e):>6} {str(e.success):>7} {e.rewards[-1]:>12.4g}  {init}")
    return 0


def task_lam(task: str) -> tuple[float, ...]:
    from pst.tasks import get_task

    return (get_task(task).spec.default_lam,) if task in TASK_NAMES else ()


def _print_locality(episodes: Sequence[Episode], layout: Layout, lams: tuple[float, ...]) -> None:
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
