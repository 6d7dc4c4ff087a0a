"""The `pst` command: `pst collect`, `pst teleop`, `pst info`, `pst lambda`, `pst coverage`,
`pst import`, `pst export`, `pst serve`, `pst sweep`, `pst report` (also `python -m pst`).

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
from typing import get_args

import numpy as np

from pst import __version__
from pst.data.interop import add_export_command, add_import_command
from pst.deploy import add_serve_command
from pst.tasks import TASK_NAMES, TeleopEnv
from pst.transforms.locality import AUTO_LAM
from pst.transforms.problem_space import Kind

DEBUG_ENV = "PST_DEBUG"
"""Set to 1 to see the traceback of an error (as `--debug` does)."""


def seed_value(text: str) -> int:
    """A seed argument (here and in train.py): an integer in [0, 2**64), as the Rust side takes it."""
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
    _writable("--out", args.out)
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


def _add_teleop(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "teleop",
        help="record human demonstrations with the mouse (pygame window)",
        description="Open a window on the env; the mouse position is the commanded agent position (aloha-pusht: "
        "the pusher's, at the point of the table under the pointer). An episode "
        "starts at the first mouse movement and ends at success, at the horizon, or with SPACE; then K keeps "
        "it and D discards it. Q or closing the window writes the kept episodes and exits.",
    )
    p.add_argument("--env", default="rust-pusht", choices=get_args(TeleopEnv), help="the task (default: %(default)s)")
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        help="the dataset file to write (.mcap); an existing file is kept unless --force",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an existing --out (a session that keeps no episode never replaces it)",
    )
    p.add_argument("--seed", type=seed_value, default=0, help="seed of the in-distribution initial states (default: 0)")
    p.add_argument("--window", type=int, default=750, help="window side in screen pixels (default: 750)")
    p.add_argument(
        "--fps", type=float, default=10.0, help="control steps per second of wall time (default: 10, the env's rate)"
    )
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
    p.add_argument(
        "--lam",
        type=_radii,
        default=None,
        metavar="λ[,λ...]",
        help="T2 radii to report the clipped share of demonstrated states for " "(default: the dataset task's λ)",
    )
    p.set_defaults(run=_run_info)


def _radii(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated radii, got {text!r}") from None
    if not values or any(not np.isfinite(v) or v <= 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected positive radii, got {text!r}")
    return values


def _read_dataset_arg(path: Path):
    """The dataset of the `dataset` argument, read with every CRC checked."""
    from pst.data.dataset import read_dataset

    if not path.is_file():
        what = "is a directory" if path.is_dir() else "does not exist"
        raise UsageError(f"dataset: {path} {what}; give the path of a .mcap dataset")
    return read_dataset(path)


def _run_info(args: argparse.Namespace) -> int:
    data = _read_dataset_arg(args.dataset)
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
    _print_locality(episodes, layout, args.lam if args.lam is not None else _task_lam(m.task))
    print(f"  {'episode':>7} {'length':>6} {'success':>7} {'final reward':>12}  init ({', '.join(layout.init)})")
    for i, e in enumerate(episodes):
        init = ", ".join(f"{v:.4g}" for v in e.init)
        print(f"  {i:>7} {len(e):>6} {str(e.success):>7} {e.rewards[-1]:>12.4g}  {init}")
    return 0


def _task_lam(task: str) -> tuple[float, ...]:
    from pst.tasks import get_task

    return (get_task(task).spec.default_lam,) if task in TASK_NAMES else ()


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


def _quantile(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}") from None
    if not 0 < value <= 1:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}")
    return value


def _demonstrations(args: argparse.Namespace):
    """The dataset's episodes and layout, refusing what no λ or coverage can be measured on."""
    data = _read_dataset_arg(args.dataset)
    layout = data.metadata.layout
    if not data.episodes:
        raise UsageError(f"dataset: {args.dataset} holds no episodes; give a dataset of demonstrations")
    if not layout.entities and not layout.targets:
        raise UsageError(
            f"dataset: {args.dataset} names no entities and no targets ({data.metadata.task}): "
            "T2 has nothing to project"
        )
    return data


def _add_lambda(subparsers: argparse._SubParsersAction) -> None:
    from pst.transforms.locality import DEFAULT_QUANTILE

    p = subparsers.add_parser(
        "lambda",
        help="choose T2's λ from a dataset of demonstrations alone",
        description="Print T2's λ for a dataset: the q quantile of each entity's and each target's distance "
        "from the EE over all demonstrated steps, the largest over the names, rounded up to 3 significant "
        "digits (docs/PROBLEM_SPACES.md, 'Choosing λ'); and the share of demonstrated steps T2 clips at each λ. "
        "Reads nothing but the dataset.",
    )
    p.add_argument("dataset", type=Path, help="the dataset file (.mcap)")
    p.add_argument(
        "--quantile",
        type=_quantile,
        default=DEFAULT_QUANTILE,
        help="the quantile q of each name's distances (default: %(default)s)",
    )
    p.add_argument(
        "--json", action="store_true", help="print one JSON object (key `lam`: the chosen λ) and nothing else"
    )
    p.add_argument(
        "--plot", type=Path, default=None, metavar="FILE", help="write the clipped share against λ as a PNG figure"
    )
    p.set_defaults(run=_run_lambda)


def _run_lambda(args: argparse.Namespace) -> int:
    import json

    from pst.transforms.locality import choose_lam, episode_distances, lam_grid, plot_clipped_curve

    if args.plot is not None:
        _writable("--plot", args.plot)
    data = _demonstrations(args)
    m, layout = data.metadata, data.metadata.layout
    dist = episode_distances(data.episodes, layout.entities, layout.targets)
    choice = choose_lam(dist, args.quantile)
    task_lam = _task_lam(m.task)
    reference = task_lam[0] if task_lam else None
    top = dist.distances.max(axis=0)
    grid = lam_grid(dist, 50)
    curve = np.stack([dist.beyond(lam) for lam in grid])
    if args.plot is not None:
        plot_clipped_curve(dist, choice, args.plot, f"{m.task}: {len(data.episodes)} demonstrations", reference)
    if args.json:
        payload = {
            "dataset": str(args.dataset),
            "task": m.task,
            **choice.to_dict(),
            "n_episodes": len(data.episodes),
            "max": {n: float(v) for n, v in zip(dist.names, top)},
            "task_lam": reference,
            "clipped_at_task_lam": None
            if reference is None
            else {n: float(v) for n, v in zip(dist.names, dist.beyond(reference))},
            "curve": {"lam": grid.tolist(), "clipped": {n: curve[:, i].tolist() for i, n in enumerate(dist.names)}},
            "plot": None if args.plot is None else str(args.plot),
        }
        print(json.dumps(payload))
        return 0
    print(f"{args.dataset}: {m.task}, {len(data.episodes)} episodes, {choice.n_steps} steps")
    print(f"λ = {choice.lam:g}: {choice.describe()}")
    width = max(len(n) for n in dist.names)
    cols = [f"clipped at λ={choice.lam:g}"] + ([f"at the task's λ={reference:g}"] if reference else [])
    q = f"q{choice.quantile:g}"
    print(f"  {'':>{width}} {q:>8} {'max':>8}" + "".join(f"  {c}" for c in cols))
    shares = [choice.clipped] + ([dist.beyond(reference)] if reference else [])
    for i, name in enumerate(dist.names):
        cells = "".join(f"  {100 * s[i]:>{len(c) - 1}.1f}%" for s, c in zip(shares, cols))
        print(f"  {name:>{width}} {choice.quantiles[i]:>8.4g} {top[i]:>8.4g}{cells}")
    print("share of demonstrated steps clipped, by λ:")
    print(f"  {'λ':>8}" + "".join(f"  {n:>{max(len(n), 6)}}" for n in dist.names))
    for lam in lam_grid(dist, 10):
        cells = (f"  {100 * s:>{max(len(n), 6) - 1}.1f}%" for n, s in zip(dist.names, dist.beyond(lam)))
        print(f"  {lam:>8.4g}" + "".join(cells))
    if args.plot is not None:
        print(f"wrote {args.plot}")
    return 0


def space_names(text: str) -> tuple[str, ...]:
    """A `--spaces` argument (here and in train.py): distinct problem-space kinds, comma-separated."""
    names = tuple(x.strip() for x in text.split(",") if x.strip())
    known = get_args(Kind)
    if not names or any(n not in known for n in names) or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"expected distinct names from {', '.join(known)}, got {text!r}")
    return names


def lam_values(text: str) -> tuple[float | str, ...]:
    """A `--lam` argument (here and in train.py): comma-separated positive radii, and `auto`
    (the demonstrations' λ, `pst lambda`) at most once among them."""
    parts = [x.strip() for x in text.split(",") if x.strip()]
    if not parts or parts.count(AUTO_LAM) > 1:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated positive radii and at most one 'auto', got {text!r}"
        )
    return tuple(x if x == AUTO_LAM else _radii(x)[0] for x in parts)


def _add_coverage(subparsers: argparse._SubParsersAction) -> None:
    from pst.eval.coverage import RADIUS_QUANTILE, STATES

    p = subparsers.add_parser(
        "coverage",
        help="how many evaluation states the demonstrations cover, per problem space (before training)",
        description="Transform the demonstrated states and the evaluation starts' states into each problem "
        "space, standardise them with the demonstrations' statistics, and report the share of evaluation "
        "states farther from every demonstrated state than a radius calibrated on held-out demonstrations "
        f"(the {RADIUS_QUANTILE:g} quantile of their nearest-neighbour distances), per OOD bin and split "
        "(pst.eval.coverage).",
    )
    p.add_argument("dataset", type=Path, help="the dataset file (.mcap)")
    p.add_argument(
        "--spaces",
        type=space_names,
        default=get_args(Kind),
        metavar=",".join(get_args(Kind)),
        help=f"problem spaces to compare (default: {','.join(get_args(Kind))})",
    )
    p.add_argument(
        "--lam",
        type=lam_values,
        default=None,
        metavar="λ[,λ...]",
        help="T2's λ values; 'auto' is `pst lambda`'s (default: auto, as train.py's default profile)",
    )
    p.add_argument(
        "--states",
        choices=STATES,
        default="expert",
        help="the states of each start: those the task's scripted expert visits from it, or only "
        "its initial state (default: %(default)s)",
    )
    p.add_argument(
        "--eval-sets",
        type=Path,
        default=None,
        metavar="FILE",
        help="the evaluation starts (a run's eval_sets.npz); default: the task's ID and OOD "
        "sets sampled from --eval-seed, as train.py samples them",
    )
    p.add_argument(
        "--eval-seed",
        type=seed_value,
        default=1000,
        help="seed of the sampled evaluation starts (default: %(default)s)",
    )
    p.add_argument("--bins", type=int, default=5, help="equal-width OOD bins, as in binned.png (default: %(default)s)")
    p.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object (key `uncovered`: each space's uncovered OOD share) and nothing else",
    )
    p.add_argument(
        "--plot",
        type=Path,
        default=None,
        metavar="FILE",
        help="write the uncovered share per OOD bin as a PNG figure (binned.png's axes)",
    )
    p.set_defaults(run=_run_coverage)


def _run_coverage(args: argparse.Namespace) -> int:
    import json

    from pst.eval.coverage import coverage, plot_coverage
    from pst.eval.sets import EvalSets, make_eval_sets
    from pst.tasks import get_task
    from pst.transforms.locality import choose_lam, episode_distances

    if args.bins < 1:
        raise UsageError(f"--bins: expected at least 1, got {args.bins}")
    if args.plot is not None:
        _writable("--plot", args.plot)
    data = _demonstrations(args)
    m, layout = data.metadata, data.metadata.layout
    if m.task not in TASK_NAMES:
        raise UsageError(
            f"dataset: {args.dataset} holds episodes of {m.task!r}, not of a task pst knows "
            f"({', '.join(TASK_NAMES)}); coverage needs the task's evaluation starts"
        )
    task = get_task(m.task)
    if (layout.pose, layout.entities, layout.targets) != (task.layout.pose, task.layout.entities, task.layout.targets):
        raise UsageError(f"dataset: {args.dataset} has another layout than the task {task.name} has now")
    if args.eval_sets is not None:
        sets = EvalSets.load(args.eval_sets)
        if sets.task != task.name:
            raise UsageError(f"--eval-sets: {args.eval_sets} holds starts of {sets.task}, not of {task.name}")
    else:
        sets = make_eval_sets(task, task.spec.n_eval_id, task.spec.n_eval_ood, args.eval_seed)
    lams = args.lam if args.lam is not None else (AUTO_LAM,)
    auto = None
    if AUTO_LAM in lams:
        auto = choose_lam(episode_distances(data.episodes, layout.entities, layout.targets)).lam
        lams = tuple(auto if x == AUTO_LAM else x for x in lams)
    lams = tuple(sorted(set(lams)))
    variants = [(s, lam) for s in args.spaces for lam in (lams if s == "T2" else (None,))]
    report = coverage(task, data.episodes, variants, sets, states=args.states, n_ood_bins=args.bins)
    if args.plot is not None:
        plot_coverage(report, args.plot, f"{task.name}: {len(data.episodes)} demonstrations")
    result = report.to_dict()
    if args.json:
        print(
            json.dumps(
                {
                    "dataset": str(args.dataset),
                    "task": task.name,
                    "auto_lam": auto,
                    "eval_sets": {"seed": sets.seed, "n_id": len(sets.id), "n_ood": len(sets.ood)},
                    **result,
                    "plot": None if args.plot is None else str(args.plot),
                }
            )
        )
        return 0
    print(
        f"{args.dataset}: {task.name}, {len(data.episodes)} demonstrations; {len(sets.id)} ID + {len(sets.ood)} OOD "
        f"starts (seed {sets.seed}), {report.n_states} {report.states} states"
        + (f"; auto λ = {auto:g}" if auto is not None else "")
    )
    centres = result["bins"]["centres"][1:]
    width = max(len(c.label) for c in report.spaces) + 2
    bin_names = ", ".join(f"{c:.2f}" for c in centres)
    print(f"  {'space':<{width}}{'radius':>7}  {'ID':>6}  {'OOD':>6}   OOD bins at {bin_names}   inconsistency")
    for c in report.spaces:
        shares = result["bins"]["uncovered"][c.label][1:]
        bins = "  ".join(f"{100 * v:>4.0f}%" if v is not None else "    -" for v in shares)
        print(
            f"  {c.label:<{width}}{c.radius:>7.3f}  {100 * report.share(c, 'id'):>5.1f}%  "
            f"{100 * report.share(c, 'ood'):>5.1f}%   {bins}   {c.inconsistency:.3f}"
        )
    print(
        "  (uncovered: share of a start's states farther from every demonstrated state than the space's radius, "
        "mean over the starts)"
    )
    if args.plot is not None:
        print(f"wrote {args.plot}")
    return 0


def _add_sweep(subparsers: argparse._SubParsersAction) -> None:
    from pst.pipeline import DEVICES

    p = subparsers.add_parser(
        "sweep",
        help="run a grid of trainings and evaluations (train.py's flags with lists), resumable",
        description="Expand train.py's flags, each a comma list (seeds also as ranges, 0-7), into one run per "
        "task, policy, space, λ, seed, demonstration seed and evaluation seed; each run is one training and "
        "its evaluation in its own directory under --out. Re-running the same command skips finished runs "
        "and resumes interrupted ones; a run that fails is tried once more, then reported, while the others "
        "go on. Runs on a local process pool, or on Ray with --ray. Ends with `pst report` of the sweep "
        "(docs/SWEEPS.md).",
    )
    p.add_argument(
        "spec",
        nargs="?",
        type=Path,
        default=None,
        help="a TOML spec file whose keys are the grid flags below (env = ['rust-pusht'], seeds = '0-7'); "
        "flags given on the command line override it",
    )
    p.add_argument("--out", type=Path, default=None, help="the sweep directory (required unless --status)")
    p.add_argument(
        "--status", type=Path, default=None, metavar="DIR", help="list the runs of the sweep in DIR by state and exit"
    )
    grid = p.add_argument_group("the grid (as train.py's flags; comma lists; None: each policy's profile)")
    for flag, what in (
        ("--env", "tasks"),
        ("--policy", "policy classes (default: mlp)"),
        ("--spaces", "problem spaces (default: P,T1,T2)"),
        ("--seeds", "training seeds: a count N (0..N-1), a list, or ranges such as 0-7"),
        ("--lam", "T2's λ values, auto among them (default: the profile's)"),
        ("--demo-seed", "seeds of the demonstrations (default: 0)"),
        ("--eval-seed", "seeds of the evaluation starts (default: 1000)"),
        ("--profile", "default or paper, one value (default: default)"),
        ("--epochs", "training epochs, one value"),
        ("--demos", "demonstrations, one value"),
        ("--eval-id", "ID evaluation starts, one value"),
        ("--eval-ood", "OOD evaluation starts, one value"),
    ):
        grid.add_argument(flag, default=None, help=what)
    where = p.add_argument_group("where it runs (not part of a run's identity)")
    where.add_argument("--device", default="auto", choices=DEVICES, help="torch device (default: %(default)s)")
    where.add_argument(
        "--workers", type=int, default=None, help="process pool: runs at once (default: one per core; 1 on CUDA)"
    )
    where.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch threads per run (default: the cores shared among the workers; 1 per Ray task)",
    )
    where.add_argument(
        "--ray",
        default=None,
        metavar="auto|ADDRESS",
        help="run on Ray instead: auto joins the local Ray or starts one, ADDRESS joins that cluster "
        "(--out on a file system every node sees)",
    )
    where.add_argument(
        "--data-dir", type=Path, default=None, help="cache of demonstration datasets (default: OUT/data)"
    )
    p.add_argument("--list", action="store_true", help="print the runs the grid expands to and exit")
    p.set_defaults(run=_run_sweep)


def _run_sweep(args: argparse.Namespace) -> int:
    import shlex

    from pst import sweep

    if args.status is not None:
        print(sweep.status_text(args.status))
        return 0
    values = sweep.read_spec_file(args.spec) if args.spec is not None else {}
    for key in sweep.SPEC_KEYS:
        given = getattr(args, key)
        if given is not None:
            values[key] = given
    spec = sweep.parse_spec(values)
    if args.out is None:
        raise UsageError("--out: give the sweep directory (or --status DIR to list one)")
    for name in ("workers", "threads"):
        if getattr(args, name) is not None and getattr(args, name) < 1:
            raise UsageError(f"--{name}: expected at least 1, got {getattr(args, name)}")
    data_dir = args.data_dir if args.data_dir is not None else args.out / "data"
    if args.list:
        runs = sweep.expand(spec, data_dir, device=args.device)
        for r in runs:
            print(r.name)
        print(f"{len(runs)} runs")
        return 0
    outcome = sweep.run_sweep(
        spec,
        args.out,
        ray=args.ray,
        workers=args.workers,
        threads=args.threads,
        device=args.device,
        data_dir=data_dir,
        command=shlex.join(["pst", *args.argv]),
    )
    return 1 if outcome.failed else 0


def _add_report(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "report",
        help="report any set of runs: statistics figure, heat maps, λ ablation, the paper's claims",
        description="Read every results.json under the given run directories, sweep directories or files, "
        "group the runs into experiments (one policy class on one task, dataset and set of starts), and write "
        "report.md with the paper's statistics figure (rows: policy classes, columns: tasks, lines: P/T1/T2, "
        "mean ± std across seeds per OOD bin), the heat maps and λ ablations, and the reproduction table of "
        "the paper's claims with 95% Welch intervals across seeds (claims.json too; docs/SWEEPS.md).",
    )
    p.add_argument("runs", nargs="+", type=Path, help="run or sweep directories, or results.json files")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="where to write the report (default: the directory, when only one is given)",
    )
    p.set_defaults(run=_run_report)


def _run_report(args: argparse.Namespace) -> int:
    from pst.eval.report import report_runs

    out = args.out
    if out is None:
        if len(args.runs) != 1 or not args.runs[0].is_dir():
            raise UsageError("--out: give the report's directory when reporting several runs")
        out = args.runs[0]
    _writable("--out", out / "report.md")
    written = report_runs(args.runs, out)
    print(f"wrote {written['report']}, {written['claims'].name} and the figures in {out}")
    return 0


SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    _add_collect,
    _add_teleop,
    _add_info,
    _add_lambda,
    _add_coverage,
    add_serve_command,
    add_import_command,
    add_export_command,
    _add_sweep,
    _add_report,
)


def build_parser() -> argparse.ArgumentParser:
    """The `pst` argument parser with every subcommand of `SUBCOMMANDS`."""
    parser = argparse.ArgumentParser(
        prog="pst", description="pst: problem space transformations for out-of-distribution generalisation in BC."
    )
    parser.add_argument("--version", action="version", version=f"pst {__version__}", help="print the version and exit")
    parser.add_argument(
        "--debug", action="store_true", help=f"show the traceback of an error instead of one line (also: {DEBUG_ENV}=1)"
    )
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


def report_errors(
    prog: str, work: Callable[[], int], *, paths: dict[str, object] | None = None, debug: bool = False
) -> int:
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
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.argv = argv  # the command line, as recorded by pst sweep
    paths = {
        name: getattr(args, name.lstrip("-").replace("-", "_"), None)
        for name in ("--out", "dataset", "--plot", "--eval-sets")
    }
    return report_errors("pst", lambda: args.run(args), paths=paths, debug=debug_requested(args.debug))
