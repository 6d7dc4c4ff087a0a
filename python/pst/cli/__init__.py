"""The `pst` command: `pst collect`, `pst teleop`, `pst info`, `pst lambda`, `pst coverage`,
`pst import`, `pst export`, `pst serve`, `pst sweep`, `pst report`, `pst rescore` (also `python -m pst`).

One module per group of commands (`data`, `teleop`, `analysis`, `interop`, `serve`, `sweep`); each subcommand is one
`add_<name>(subparsers)` function that declares its options and sets `run` to the function that
executes it, and adding a subcommand means adding one such function to `SUBCOMMANDS`. Argument
values parse in `pst.cli.args`; errors end as one line (`pst.cli.errors.report_errors`, which
`train.py` uses too).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from pst import __version__
from pst.cli.analysis import add_coverage, add_lambda
from pst.cli.data import add_collect, add_info
from pst.cli.errors import DEBUG_ENV, debug_requested, report_errors
from pst.cli.interop import add_export_command, add_import_command
from pst.cli.serve import add_serve
from pst.cli.sweep import add_report, add_rescore, add_sweep
from pst.cli.teleop import add_teleop

SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    add_collect,
    add_teleop,
    add_info,
    add_lambda,
    add_coverage,
    add_serve,
    add_import_command,
    add_export_command,
    add_sweep,
    add_report,
    add_rescore,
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
