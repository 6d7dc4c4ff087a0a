"""`pst lambda` and `pst coverage`: what the demonstrations say before any training, T2's λ and
how many evaluation states they cover in each problem space."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pst.cli.args import lam_values, quantile, seed_value, space_names, writable
from pst.cli.data import read_dataset_arg, task_lam
from pst.cli.errors import UsageError
from pst.eval.sets import EVAL_SEED, VALIDATION_SEED
from pst.run.config import SPACES, resolve_auto, variants
from pst.tasks import TASK_NAMES
from pst.transforms.locality import AUTO_LAM

if TYPE_CHECKING:
    from pst.data.dataset import Dataset


def _demonstrations(args: argparse.Namespace) -> Dataset:
    """The dataset's episodes and layout, refusing what no λ or coverage can be measured on."""
    data = read_dataset_arg(args.dataset)
    layout = data.metadata.layout
    if not data.episodes:
        raise UsageError(f"dataset: {args.dataset} holds no episodes; give a dataset of demonstrations")
    if not layout.entities and not layout.targets:
        raise UsageError(
            f"dataset: {args.dataset} names no entities and no targets ({data.metadata.task}): "
            "T2 has nothing to project"
        )
    return data


def add_lambda(subparsers: argparse._SubParsersAction) -> None:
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
        type=quantile,
        default=DEFAULT_QUANTILE,
        help="the quantile q of each name's distances (default: %(default)s)",
    )
    p.add_argument(
        "--json", action="store_true", help="print one JSON object (key `lam`: the chosen λ) and nothing else"
    )
    p.add_argument(
        "--plot", type=Path, default=None, metavar="FILE", help="write the clipped share against λ as a PNG figure"
    )
    p.add_argument(
        "--obs",
        choices=("state", "points"),
        default="state",
        help="points: the distances of each class's farthest cloud point from the EE, as train.py --obs points "
        "chooses λ (docs/POINT_CLOUDS.md; default: %(default)s)",
    )
    p.add_argument("--points", type=int, default=None, help="--obs points: slots per cloud (default: train.py's)")
    p.add_argument("--noise", type=float, default=None, help="--obs points: sensor noise, px (default: train.py's)")
    p.add_argument("--dropout", type=float, default=None, help="--obs points: lost points' share (default: train.py's)")
    p.set_defaults(run=_run_lambda)


def _run_lambda(args: argparse.Namespace) -> int:
    import json

    from pst.transforms.locality import choose_lam, episode_distances, lam_grid, plot_clipped_curve

    if args.plot is not None:
        writable(args.plot)
    data = _demonstrations(args)
    m, layout = data.metadata, data.metadata.layout
    if args.obs == "points" or (args.points, args.noise, args.dropout) != (None, None, None):
        from pst.run.config import make_run_config
        from pst.tasks import get_task
        from pst.transforms.point_clouds import PointCloudSpace, cloud_distances

        try:
            # Refuses cloud options without --obs points, as train.py does.
            cfg = make_run_config(m.task, obs=args.obs, points=args.points, noise=args.noise, dropout=args.dropout)
        except ValueError as err:
            raise UsageError(str(err)) from None
        space = cfg.sensor_space(get_task(m.task))
        assert isinstance(space, PointCloudSpace)
        dist = cloud_distances(space, data.episodes)
    else:
        dist = episode_distances(data.episodes, layout.entities, layout.targets)
    choice = choose_lam(dist, args.quantile)
    own_lam = task_lam(m.task)
    reference = own_lam[0] if own_lam else None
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
        row = "".join(f"  {100 * s:>{max(len(n), 6) - 1}.1f}%" for n, s in zip(dist.names, dist.beyond(lam)))
        print(f"  {lam:>8.4g}" + row)
    if args.plot is not None:
        print(f"wrote {args.plot}")
    return 0


def add_coverage(subparsers: argparse._SubParsersAction) -> None:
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
        default=SPACES,
        metavar=",".join(SPACES),
        help=f"problem spaces to compare (default: {','.join(SPACES)})",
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
        default=VALIDATION_SEED,
        help="seed of the sampled starts (default: %(default)s, the validation starts: a space chosen from this "
        f"measure is not chosen on the evaluation starts, {EVAL_SEED}, whose numbers are published)",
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
        writable(args.plot)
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
        lams = resolve_auto(lams, auto)
    lams = tuple(sorted(set(lams)))
    report = coverage(task, data.episodes, variants(args.spaces, lams), sets, states=args.states, n_ood_bins=args.bins)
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
    gaps = report.states == "expert"
    print(
        f"  {'space':<{width}}{'radius':>7}  {'ID':>6}  {'OOD':>6}   OOD bins at {bin_names}   inconsistency"
        + ("   action gap ID / OOD" if gaps else "")
    )
    for c in report.spaces:
        shares = result["bins"]["uncovered"][c.label][1:]
        bins = "  ".join(f"{100 * v:>4.0f}%" if v is not None else "    -" for v in shares)
        gap = f"   {report.gap(c, 'id'):.3f} / {report.gap(c, 'ood'):.3f}" if gaps else ""
        print(
            f"  {c.label:<{width}}{c.radius:>7.3f}  {100 * report.share(c, 'id'):>5.1f}%  "
            f"{100 * report.share(c, 'ood'):>5.1f}%   {bins}   {c.inconsistency:.3f}{gap}"
        )
    print(
        "  (uncovered: share of a start's states farther from every demonstrated state than the space's radius, "
        "mean over the starts"
        + (
            "; action gap: the nearest demonstrations' action against the expert's along its episode, in the "
            "demonstrated actions' std, mean over the starts: pst.eval.coverage.action_gap)"
            if gaps
            else ")"
        )
    )
    if args.plot is not None:
        print(f"wrote {args.plot}")
    return 0
