#!/usr/bin/env python
"""The main job: collect (or reuse) expert demonstrations, train one policy class in the
problem spaces P, T1 and T2, evaluate each on the same fixed ID and OOD starts, and write a
report (results.json, report.md, figures) into one run directory.

    python train.py --env rust-pusht                 # quick profile, 11-17 min on 2 AVX-512 cores, 13.4 on AVX2
    python train.py --env rust-pusht --profile paper # the paper's hyperparameters and seeds
    python train.py --spaces T2 --lam 50,100,150,300 # a λ ablation of T2
    python train.py --lam 150                        # T2 at a given λ (default: auto, pst lambda)
    python train.py --data my_demos.mcap             # your own dataset (teleop, ROS 2 bag, LeRobot)
    python train.py --obs points                     # P, T1, T2 on the sensor's point clouds

Re-running a command with the same --out resumes it.
"""

from __future__ import annotations

import argparse
import inspect
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, get_args

if TYPE_CHECKING:
    from pst.run.config import RunConfig


def _resolved(env: str, field: Callable[[RunConfig], object]) -> str:
    """What `field` of a run on `env` resolves to in each profile and policy, e.g.
    `default: mlp 90, diffusion 120; paper: mlp 1200, diffusion 5010`."""
    from pst.policies.config import POLICIES
    from pst.run.config import make_run_config
    from pst.train.config import PROFILES

    return "; ".join(
        f"{profile}: " + ", ".join(f"{policy} {field(make_run_config(env, policy, profile))}" for policy in POLICIES)
        for profile in PROFILES
    )


def build_parser() -> argparse.ArgumentParser:
    """The options of `make_run_config`, their defaults and choices taken from it, its Literals
    and, for the sizes, what they resolve to on the default task."""
    from pst.cli.args import lam_values, seed_value, seeds, space_names
    from pst.policies.config import POLICIES
    from pst.run.config import DEVICES, OBS, make_run_config
    from pst.tasks import TASK_NAMES, get_task
    from pst.train.config import PROFILES
    from pst.transforms.point_clouds import BallMode, PushTSensor

    sensor = PushTSensor()

    default = {name: p.default for name, p in inspect.signature(make_run_config).parameters.items()}
    env = default["env"]
    spec = get_task(env).spec
    p = argparse.ArgumentParser(
        prog="train.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--env", default=env, choices=TASK_NAMES, help="the task (default: %(default)s)")
    p.add_argument(
        "--policy",
        default=default["policy"],
        choices=tuple(POLICIES),
        help="MLP BC or transformer Diffusion Policy (default: %(default)s)",
    )
    p.add_argument(
        "--spaces",
        type=space_names,
        default=default["spaces"],
        metavar=",".join(default["spaces"]),
        help=f"problem spaces to train and compare (default: {','.join(default['spaces'])})",
    )
    p.add_argument(
        "--lam",
        type=lam_values,
        default=None,
        metavar="λ[,λ...]",
        help="T2's projection radius in the task's unit; auto: chosen from the run's demonstrations "
        f"before training (pst lambda). Default: auto; with --profile paper the paper's (on {env}, "
        f"{spec.default_lam:g}); "
        "several values, e.g. auto,50,150,300, make a λ ablation",
    )
    p.add_argument(
        "--seeds",
        type=seeds,
        default=None,
        metavar="N|S,S,...",
        help="training seeds per space: a count N (seeds 0..N-1), a list, or ranges such as 0-7 (default: the profile's; "
        f"on {env}, {_resolved(env, lambda c: len(c.seeds))})",
    )
    p.add_argument(
        "--epochs",
        type=int,
        default=None,
        help=f"training epochs (default: the profile's; on {env}, {_resolved(env, lambda c: c.train.epochs)})",
    )
    p.add_argument(
        "--device",
        default=default["device"],
        choices=DEVICES,
        help="torch device; auto uses CUDA when available (default: %(default)s)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="run directory (default: runs/<env>-<policy>-<time>); the same --out resumes a run",
    )
    p.add_argument(
        "--profile",
        default=default["profile"],
        choices=PROFILES,
        help="default: a quick profile for a 2-core CPU; paper: the paper's hyperparameters, "
        "epochs and seed counts (default: %(default)s)",
    )
    p.add_argument(
        "--data",
        type=Path,
        default=None,
        metavar="FILE.mcap",
        help="train on this pst dataset (pst teleop, pst import) instead of collecting expert demonstrations; "
        "its layout decides the problem spaces; evaluation runs when its task is a simulated one (--env "
        "comes from the dataset), and is skipped otherwise",
    )
    small = p.add_argument_group(
        "run sizes (for small test runs; defaults: the task's paper counts, unless the profile names its own)"
    )
    small.add_argument(
        "--demos", type=int, default=None, help=f"expert demonstrations to collect ({env}: {spec.n_demos})"
    )
    small.add_argument("--eval-id", type=int, default=None, help=f"ID evaluation starts ({env}: {spec.n_eval_id})")
    small.add_argument("--eval-ood", type=int, default=None, help=f"OOD evaluation starts ({env}: {spec.n_eval_ood})")
    small.add_argument(
        "--data-dir", default=default["data_dir"], help="cache of demonstration datasets (default: %(default)s)"
    )
    seeds = p.add_argument_group("data and starts (other demonstrations or evaluation starts than the defaults)")
    seeds.add_argument(
        "--demo-seed",
        type=seed_value,
        default=default["demo_seed"],
        help="seed of the collected demonstrations (cached as <data-dir>/<env>-<demos>-<seed>.mcap; "
        "default: %(default)s)",
    )
    seeds.add_argument(
        "--eval-seed",
        type=seed_value,
        default=default["eval_seed"],
        help="seed of the fixed ID and OOD evaluation starts (default: %(default)s)",
    )
    clouds = p.add_argument_group("point clouds (--obs points: the sensor's cloud in place of the objects' poses)")
    clouds.add_argument(
        "--obs",
        default=default["obs"],
        choices=OBS,
        help="what the policy observes besides the EE: the objects' poses, or the task's sensor cloud "
        "(docs/POINT_CLOUDS.md; default: %(default)s)",
    )
    clouds.add_argument("--points", type=int, default=None, help=f"slots per cloud (default: {sensor.n_points})")
    clouds.add_argument(
        "--noise", type=float, default=None, help=f"sensor noise, std per coordinate in px (default: {sensor.noise:g})"
    )
    clouds.add_argument(
        "--dropout", type=float, default=None, help=f"probability a point is lost (default: {sensor.dropout:g})"
    )
    clouds.add_argument(
        "--ball",
        default=default["ball"],
        choices=get_args(BallMode),
        help="how T2 brings a cloud to the λ-ball: project points beyond λ onto it, or crop them "
        "(default: %(default)s)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="trainings at once on a CPU, one process each (default: the profile's; "
        f"on {env}, {_resolved(env, lambda c: c.workers)}); always 1 on CUDA",
    )
    p.add_argument(
        "--debug", action="store_true", help="show the traceback of an error instead of one line (also: PST_DEBUG=1)"
    )
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    args = parser.parse_args(argv)
    from pst.run import job
    from pst.run.config import make_run_config

    if args.data is not None and any(a == "--env" or a.startswith("--env=") for a in argv):
        parser.error("--env: a --data run takes its task from the dataset")
    if args.data is not None and not args.data.is_file():
        parser.error(f"--data: {args.data} is not a file; give a pst dataset (.mcap)")
    try:
        cfg = make_run_config(
            args.env,
            args.policy,
            args.profile,
            spaces=args.spaces,
            lams=args.lam,
            seeds=args.seeds,
            epochs=args.epochs,
            demos=args.demos,
            eval_id=args.eval_id,
            eval_ood=args.eval_ood,
            demo_seed=args.demo_seed,
            eval_seed=args.eval_seed,
            device=args.device,
            data_dir=args.data_dir,
            workers=args.workers,
            data=None if args.data is None else str(args.data),
            obs=args.obs,
            points=args.points,
            noise=args.noise,
            dropout=args.dropout,
            ball=args.ball,
        )
    except ValueError as e:
        parser.error(str(e))
    from pst.cli.errors import debug_requested, report_errors

    out = args.out or Path("runs") / f"{cfg.env}-{args.policy}-{time.strftime('%Y%m%d-%H%M%S')}"
    command = shlex.join(["python", "train.py", *argv])
    print(f"run directory: {out}")

    def work() -> int:
        results = job.run(cfg, out, command=command)
        print(job.summary_screen(results, out))
        return 0

    # One line on stderr per mistake (exit 2) or failure (exit 1); --debug shows the traceback.
    paths = {"--out": out, "--data-dir": args.data_dir, "--data": args.data}
    return report_errors("train.py", work, paths=paths, debug=debug_requested(args.debug))


if __name__ == "__main__":
    sys.exit(main())
