"""`pst sweep`, `pst report` and `pst rescore`: a grid of runs from flags or a spec file, the report of any
set of runs, and finished runs scored again on a second draw of evaluation starts."""

from __future__ import annotations

import argparse
import dataclasses
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from pst.cli.args import integers, lam_values, names, one_of, positive, seeds, writable
from pst.cli.errors import UsageError
from pst.eval.sets import EVAL_SEED
from pst.policies.config import POLICIES
from pst.run.config import DEVICES, SPACES
from pst.run.sweep import SweepSpec
from pst.train.config import PROFILES


def _spec_parsers() -> dict[str, Callable[[str], Any]]:
    from pst.tasks import TASK_NAMES

    return {
        "env": names(TASK_NAMES),
        "policy": names(tuple(POLICIES)),
        "spaces": names(SPACES),
        "seeds": seeds,
        "lam": lam_values,
        "demo_seed": integers,
        "eval_seed": integers,
        "profile": one_of(PROFILES),
        "epochs": positive,
        "demos": positive,
        "eval_id": positive,
        "eval_ood": positive,
    }


SPEC_KEYS = tuple(f.name for f in dataclasses.fields(SweepSpec))


def parse_spec(values: Mapping[str, Any], *, env_names: tuple[str, ...] | None = None) -> SweepSpec:
    """A `pst.run.sweep.SweepSpec` from flag values or a spec file's table: each value a string as on the
    command line (`"0-7"`, `"P,T2"`), a number, or a list of them. Keys are the flags' names with
    `-` or `_`. `env_names`: the task names accepted (default: `pst.tasks.TASK_NAMES`)."""
    parsers = _spec_parsers()
    if env_names is not None:
        parsers["env"] = names(env_names)
    fields: dict[str, Any] = {}
    for key, value in values.items():
        name = key.replace("-", "_")
        if name not in parsers:
            raise ValueError(
                f"{key}: not a sweep key; expected one of {', '.join(k.replace('_', '-') for k in SPEC_KEYS)}"
            )
        if isinstance(value, bool) or not isinstance(value, (str, int, float, list)):
            raise ValueError(f"{key}: expected a string, a number or a list, got {value!r}")
        text = ",".join(str(v) for v in value) if isinstance(value, list) else str(value)
        try:
            fields[name] = parsers[name](text)
        except ValueError as err:
            raise ValueError(f"{key}: {err}") from None
    if "env" not in fields:
        raise ValueError("env: a sweep needs at least one task (--env, or env in the spec file)")
    return SweepSpec(**fields)


def read_spec_file(path: str | os.PathLike) -> dict[str, Any]:
    """The table of a TOML spec file (`pst sweep SPEC.toml`), its keys the flags' names."""
    import tomllib

    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"spec: {path} is not a TOML file ({err})") from None


def add_sweep(subparsers: argparse._SubParsersAction) -> None:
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
        ("--eval-seed", f"seeds of the evaluation starts (default: {EVAL_SEED})"),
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

    from pst.run import sweep
    from pst.run.index import status_text

    if args.status is not None:
        print(status_text(args.status))
        return 0
    values = read_spec_file(args.spec) if args.spec is not None else {}
    for key in SPEC_KEYS:
        given = getattr(args, key)
        if given is not None:
            values[key] = given
    spec = parse_spec(values)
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


def add_report(subparsers: argparse._SubParsersAction) -> None:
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
    writable(out / "report.md")
    written = report_runs(args.runs, out)
    print(f"wrote {written['report']}, {written['claims'].name} and the figures in {out}")
    return 0


def add_rescore(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "rescore",
        help="score finished runs again on a second draw of evaluation starts (no training)",
        description="Roll out every trained policy of each run again on evaluation starts drawn with another "
        "seed (the same samplers and sizes), without training, into OUT/<run name>: a second draw of starts, "
        "which `pst report` groups as another experiment and the paper's claims give each verdict on. A run "
        "directory of train.py, or a sweep directory (each of its finished runs). Resumable: policies already "
        "scored in OUT are kept.",
    )
    p.add_argument("runs", nargs="+", type=Path, help="finished run directories or sweep directories")
    p.add_argument("--eval-seed", type=int, required=True, help="seed of the new draw of evaluation starts")
    p.add_argument("--out", type=Path, required=True, help="directory of the rescored runs (one per run)")
    p.add_argument("--device", choices=DEVICES, default="auto", help="device of the rollouts (default: auto)")
    p.set_defaults(run=_run_rescore)


def _run_rescore(args: argparse.Namespace) -> int:
    import shlex
    import sys

    from pst.run.rescore import rescore, run_directories

    if args.eval_seed == EVAL_SEED:
        raise UsageError(f"--eval-seed: {EVAL_SEED} is the default evaluation seed; the second draw needs another")
    runs = run_directories(args.runs)
    command = shlex.join(["pst", *sys.argv[1:]])
    for run_dir in runs:
        writable(args.out / run_dir.name / "results.json")
        results = rescore(run_dir, args.eval_seed, args.out / run_dir.name, device=args.device, command=command)
        print(f"{run_dir.name}: {len(results['episodes'])} episodes on seed {args.eval_seed}")
    print(f"rescored {len(runs)} run(s) into {args.out}")
    return 0
