"""`pst teleop`: record human demonstrations with the mouse."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import get_args

from pst.cli.args import seed_value, writable
from pst.cli.errors import UsageError
from pst.tasks import TeleopEnv


def add_teleop(subparsers: argparse._SubParsersAction) -> None:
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
    writable(args.out)
    result = teleop(args.out, config, force=args.force)
    if result.path is None:
        print(f"kept 0 of {result.finished} finished episodes; {args.out} left as it was")
    else:
        print(f"kept {result.kept} of {result.finished} finished episodes; wrote {result.path}")
    return 0
