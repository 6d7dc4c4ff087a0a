"""`pst serve`: a trained policy answering a robot process over ZeroMQ (pst.deploy)."""

from __future__ import annotations

import argparse
import ipaddress
import sys
from pathlib import Path
from typing import get_args

from pst.deploy import DEFAULT_PORT, PolicyRunner, curve_keys, serve
from pst.device import PRECISIONS
from pst.policies.config import Sampler


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        # `*`, an interface or a host name: possibly every interface.
        return False


def add_serve(subparsers: argparse._SubParsersAction) -> None:
    """The `pst serve` subcommand."""
    p = subparsers.add_parser(
        "serve",
        help="serve a trained policy to a robot process over ZeroMQ (REQ/REP, JSON)",
        description="Load a checkpoint into a PolicyRunner and answer info/reset/act requests on a ZeroMQ REP "
        "socket, one robot per server; the message schema is in docs/DEPLOY.md.",
    )
    p.add_argument("checkpoint", type=Path, help="the training run's checkpoint (last.pt)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help="TCP port (default: %(default)s)")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to bind (default: %(default)s, this machine only); anything else warns unless --curve",
    )
    p.add_argument(
        "--curve",
        type=Path,
        default=None,
        metavar="KEYDIR",
        help="encrypt and authenticate with ZeroMQ CURVE: KEYDIR/server.key_secret is the server's key, "
        "KEYDIR/clients/*.key the clients admitted (pst.deploy.create_curve_keys writes them; docs/DEPLOY.md)",
    )
    p.add_argument("--device", default="auto", help="auto, cpu, cuda or cuda:N (default: %(default)s)")
    p.add_argument(
        "--num-inference-steps",
        type=int,
        default=None,
        metavar="N",
        help="denoising steps of a diffusion policy (default: the checkpoint's)",
    )
    p.add_argument(
        "--sampler",
        choices=get_args(Sampler),
        default=None,
        help="a diffusion policy's sampler (default: the checkpoint's)",
    )
    p.add_argument("--precision", choices=PRECISIONS, default=None, help="inference precision (default: the run's)")
    p.set_defaults(run=_run_serve)


def _run_serve(args: argparse.Namespace) -> int:
    if not 1 <= args.port <= 65535:
        raise ValueError(f"--port: expected 1..65535, got {args.port}")
    if not args.checkpoint.is_file():
        raise ValueError(f"checkpoint: {args.checkpoint} is not a file; give a training run's last.pt")
    if args.curve is not None:
        curve_keys(args.curve)  # before the checkpoint loads: a mistake costs no wait
    elif not _is_loopback(args.host):
        print(
            f"pst serve: warning: --host {args.host} is not loopback: any machine that reaches port {args.port} "
            "can drive the robot, unauthenticated and unencrypted; bind 127.0.0.1 and tunnel (ssh -L), "
            "or use --curve (docs/DEPLOY.md)",
            file=sys.stderr,
            flush=True,
        )
    runner = PolicyRunner(
        args.checkpoint,
        device=args.device,
        num_inference_steps=args.num_inference_steps,
        sampler=args.sampler,
        precision=args.precision,
    )
    info = runner.info()
    address = f"tcp://{args.host}:{args.port}"
    sampling = f", {info['sampler']} {info['num_inference_steps']} steps" if info["sampler"] else ""
    print(
        f"serving {args.checkpoint} ({info['policy']} in {info['space']}{sampling}, {info['device']}) on {address}"
        f"{' (CURVE)' if args.curve is not None else ''}; observation: ee {info['pose']}, entities "
        f"{info['entities']}, targets {info['targets']}, extras {info['extras']}; Ctrl-C stops",
        flush=True,
    )
    answered = serve(runner, address, curve=args.curve)
    summary = runner.latency.summary()
    print(f"stopped after {answered} requests; act p50 {summary['p50_ms']:.2f} ms, p99 {summary['p99_ms']:.2f} ms")
    return 0
