"""A trained policy in a robot's control loop: in process (`PolicyRunner`) or over a socket
(`pst serve`, `serve`, `RemotePolicy`).

`PolicyRunner` is the `Agent` of a checkpoint for one robot, called once per control step:
it keeps the last `T_X` observations (padding with the first one after `reset`, as training
windows and `pst.eval.rollout` do), runs the policy when its queue of actions is empty, queues
the `T_A,e` executed actions of the predicted chunk, and returns one world-frame action per
call. Step for step it takes the actions `pst.eval.rollout` takes on the same env.

Over the wire (ZeroMQ REQ/REP, one UTF-8 JSON object per message; docs/DEPLOY.md) a request
is one of::

    {"op": "info"}
    {"op": "reset"}
    {"op": "act", "observation": {"ee": [x, y, theta],
                                  "entities": {"block": [x, y, theta]},
                                  "targets": {"goal": [x, y]},
                                  "extras": {}}}

and the reply ``{"ok": true, ...}`` (`info`: the checkpoint's layout; `act`: ``"action": [...]``
and ``"latency_ms"``) or ``{"ok": false, "error": "...", "type": "ValueError"}``. The observation
is a dataset step's named form (docs/DATASETS.md). JSON floats are the shortest decimals that
parse back to the same float64, so a remote action is bit-identical to the in-process one.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pst.transforms.observation import Observation
from pst.transforms.problem_space import ProblemSpace
from pst.transforms.rotations import QUAT_TOL

LATENCY_WINDOW = 100_000
"""Calls `Latency` keeps (at 10 Hz, close to 3 hours); older ones are dropped."""


class Latency:
    """Wall time of `PolicyRunner.act` calls, the last `LATENCY_WINDOW` of them, in seconds.

    A call that runs the policy (the queue was empty) is an inference call; the others only pop
    a queued action. With `T_A,e = 8`, one call in 8 infers, so `p99` over all calls is about an
    inference's time and `p50` a pop's.
    """

    def __init__(self) -> None:
        self._all: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self._inference: deque[float] = deque(maxlen=LATENCY_WINDOW)

    def record(self, seconds: float, inferred: bool) -> None:
        self._all.append(seconds)
        if inferred:
            self._inference.append(seconds)

    def clear(self) -> None:
        self._all.clear()
        self._inference.clear()

    @property
    def calls(self) -> int:
        return len(self._all)

    @property
    def p50(self) -> float:
        """Median seconds per call; NaN before the first call."""
        return _percentile(self._all, 50)

    @property
    def p99(self) -> float:
        """99th-percentile seconds per call; NaN before the first call."""
        return _percentile(self._all, 99)

    def summary(self) -> dict[str, float | int]:
        """Milliseconds: p50, p99 and max over all calls and over the inference calls."""
        return {
            "calls": len(self._all),
            "p50_ms": 1e3 * self.p50,
            "p99_ms": 1e3 * self.p99,
            "max_ms": 1e3 * max(self._all, default=float("nan")),
            "inference_calls": len(self._inference),
            "inference_p50_ms": 1e3 * _percentile(self._inference, 50),
            "inference_p99_ms": 1e3 * _percentile(self._inference, 99),
        }


def _percentile(values: deque[float], q: float) -> float:
    return float(np.percentile(np.fromiter(values, float), q)) if values else float("nan")


def _names(space: ProblemSpace) -> dict[str, tuple[str, ...]]:
    return {"entities": space.entity_names, "targets": space.target_names, "extras": space.extra_names}


def _checked_field(name: str, value: Any, shape: tuple[int, ...], meaning: str) -> np.ndarray:
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected numbers of shape {shape} ({meaning}), got {value!r:.80}") from None
    if array.shape != shape:
        raise ValueError(f"{name}: expected shape {shape} ({meaning}), got {array.shape}")
    bad = ~np.isfinite(array)
    if bad.any():
        raise ValueError(f"{name}: non-finite value at index {tuple(int(i) for i in np.argwhere(bad)[0])}")
    return array


def check_observation(observation: Observation | Mapping[str, Any], space: ProblemSpace) -> Observation:
    """One robot's world-frame observation, checked against the layout of `space`.

    `observation` is an `Observation` without batch or time axes (`ee (P,)`, `entities (K, P)`,
    `targets (F, Q)`, `extras (E,)`) or a dataset step's named form: ``{"ee": [...],
    "entities": {name: pose}, "targets": {name: point}, "extras": {name: value}}`` (the last
    three may be left out when the layout has no such names).

    Raises:
        ValueError: naming the field: a missing or unknown name, a wrong number of entities,
            targets or extras, a pose or point of the wrong size, a non-finite value, or (SE(3))
            a quaternion whose norm is off 1 by more than the problem space's tolerance.
    """
    pose = "x, y, theta" if space.dim == 2 else "x, y, z, qw, qx, qy, qz"
    point = "x, y" if space.dim == 2 else "x, y, z"
    names = _names(space)
    # Per named group: the shape of one member and what its numbers are.
    members = {"entities": ((space.pose_dim,), pose), "targets": ((space.dim,), point), "extras": ((), "a scalar")}
    if isinstance(observation, Observation):
        groups = {}
        for group, (shape, meaning) in members.items():
            count = len(names[group])
            groups[group] = _checked_field(
                f"observation.{group}",
                getattr(observation, group),
                (count, *shape),
                f"{count} {group} {list(names[group])}" + (f" of {meaning}" if shape else ""),
            )
        ee = observation.ee
    elif isinstance(observation, Mapping):
        unknown = set(observation) - {"ee", *names}
        if unknown:
            raise ValueError(f"observation: unknown fields {sorted(unknown)}; expected ee, entities, targets, extras")
        if "ee" not in observation:
            raise ValueError(f"observation.ee: missing; expected the end-effector pose ({pose})")
        groups = {}
        for group, (shape, meaning) in members.items():
            given = observation.get(group, {})
            if not isinstance(given, Mapping):
                raise ValueError(f"observation.{group}: expected an object of names, got {type(given).__name__}")
            missing, extra = set(names[group]) - set(given), set(given) - set(names[group])
            if missing or extra:
                raise ValueError(
                    f"observation.{group}: expected the checkpoint's names {list(names[group])}"
                    + (f"; missing {sorted(missing)}" if missing else "")
                    + (f"; unknown {sorted(extra)}" if extra else "")
                )
            values = [_checked_field(f"observation.{group}[{n!r}]", given[n], shape, meaning) for n in names[group]]
            groups[group] = np.array(values, dtype=np.float64).reshape(len(values), *shape)
        ee = observation["ee"]
    else:
        raise ValueError(
            f"observation: expected a pst.transforms.Observation or a mapping, got {type(observation).__name__}"
        )
    obs = Observation(ee=_checked_field("observation.ee", ee, (space.pose_dim,), pose), **groups)
    if space.dim == 3:
        quats = [("observation.ee", obs.ee[3:])]
        quats += [(f"observation.entities[{n!r}]", p[3:]) for n, p in zip(space.entity_names, obs.entities)]
        for name, q in quats:
            norm = float(np.linalg.norm(q))
            if abs(norm - 1.0) > QUAT_TOL:
                raise ValueError(f"{name}: quaternion (qw, qx, qy, qz) has norm {norm:.6g}, expected 1")
    return obs


def _dummy_observation(space: ProblemSpace) -> Observation:
    """A valid observation of `space`'s layout: everything at the origin, unit quaternions."""
    pose = np.zeros(space.pose_dim)
    if space.dim == 3:
        pose[3] = 1.0
    return Observation(
        ee=pose,
        entities=np.tile(pose, (len(space.entity_names), 1)),
        targets=np.zeros((len(space.target_names), space.dim)),
        extras=np.zeros(len(space.extra_names)),
    )


class PolicyRunner:
    """One robot's policy at control rate: `act(observation) -> action`, both world frame.

    Attributes:
        agent: the checkpoint's `pst.train.Agent` (its space, normaliser, network, device).
        space: the problem space the policy was trained in; it fixes the observation layout.
        latency: wall time of every `act` call since construction (warm-up excluded).
    """

    def __init__(
        self,
        checkpoint: str | os.PathLike[str],
        *,
        device: str = "auto",
        num_inference_steps: int | None = None,
        sampler: str | None = None,
        precision: str | None = None,
        seed: int = 0,
    ):
        """Load `checkpoint` (a training run's `last.pt`) and run one inference to warm up.

        Args:
            device: `auto` (CUDA when available), `cpu`, `cuda`, `cuda:N`.
            num_inference_steps: denoising steps of a diffusion policy; None: the checkpoint's.
            sampler: `ddim` or `ddpm` for a diffusion policy; None: the checkpoint's.
            precision: `fp32`, `bf16` or `auto`; None: the run's training precision.
            seed: seeds a diffusion policy's sampling noise, restarted by every `reset`.
        """
        # Imported here so that `pst --help` does not load torch.
        from pst.train.agent import Agent

        self.checkpoint = Path(checkpoint)
        self.agent = Agent.from_checkpoint(
            checkpoint,
            device=device,
            seed=seed,
            precision=precision,
            num_inference_steps=num_inference_steps,
            sampler=sampler,
        )
        self.space = self.agent.space
        self._history: deque[Observation] = deque(maxlen=self.agent.history)
        self._queue: deque[np.ndarray] = deque()
        self.latency = Latency()
        # The first inference allocates and, on CUDA, compiles kernels: not inside a control step.
        dummy = _dummy_observation(self.space)
        self.agent.act(Observation.stack([dummy] * self.agent.history)[None])
        self.reset()

    @property
    def action_dim(self) -> int:
        """D_a: numbers per action (the EE command, then the action extras)."""
        return self.space.action_dim

    def info(self) -> dict[str, Any]:
        """The checkpoint's observation layout and execution parameters (JSON values)."""
        policy = self.agent.policy.config
        return {
            "checkpoint": str(self.checkpoint),
            "pose": "SE2" if self.space.dim == 2 else "SE3",
            "pose_dim": self.space.pose_dim,
            "point_dim": self.space.dim,
            **{group: list(names) for group, names in _names(self.space).items()},
            "action_dim": self.space.action_dim,
            "space": self.space.kind,
            "history": self.agent.history,
            "chunk": self.agent.chunk,
            "n_action_steps": self.agent.n_action_steps,
            "policy": policy.type,
            "sampler": getattr(policy, "sampler", None),
            "num_inference_steps": getattr(policy, "num_inference_steps", None),
            "device": str(self.agent.device),
            "precision": self.agent.precision,
        }

    def reset(self) -> None:
        """Start a new episode: forget the observations and queued actions, restart the noise."""
        self.agent.reset()
        self._history.clear()
        self._queue.clear()

    def act(self, observation: Observation | Mapping[str, Any]) -> np.ndarray:
        """The world-frame action `(D_a,)` (float64) to execute now, given this step's
        observation (see `check_observation` for its two forms)."""
        start = time.perf_counter()
        obs = check_observation(observation, self.space)
        if not self._history:
            self._history.extend([obs] * self.agent.history)
        else:
            self._history.append(obs)
        inferred = not self._queue
        if inferred:
            chunk = self.agent.act(Observation.stack(list(self._history))[None])
            self._queue.extend(chunk[0])
        action = self._queue.popleft()
        self.latency.record(time.perf_counter() - start, inferred)
        return action


# ---- the socket ------------------------------------------------------------------------

DEFAULT_PORT = 5555
POLL_MS = 100
"""How often `serve` checks its stop event while no request arrives."""


def _reply(runner: PolicyRunner, request: Any) -> dict[str, Any]:
    if not isinstance(request, dict) or request.get("op") not in ("info", "reset", "act"):
        raise ValueError('request: expected {"op": "info" | "reset" | "act", ...}')
    if request["op"] == "info":
        return {"ok": True, "info": runner.info()}
    if request["op"] == "reset":
        runner.reset()
        return {"ok": True}
    if "observation" not in request:
        raise ValueError("request: an act request needs an 'observation'")
    start = time.perf_counter()
    action = runner.act(request["observation"])
    return {"ok": True, "action": action.tolist(), "latency_ms": 1e3 * (time.perf_counter() - start)}


def serve(runner: PolicyRunner, address: str, *, stop: Any = None, ready: Any = None) -> int:
    """Answer requests on the ZeroMQ REP socket bound at `address` (e.g. ``tcp://127.0.0.1:5555``)
    until `stop` (a `threading.Event`) is set or Ctrl-C; returns the number of requests answered.

    A request the runner refuses gets ``{"ok": false, "error": ..., "type": "ValueError"}``; the
    server goes on. `ready`, an event, is set once the socket is bound.
    """
    import zmq

    context = zmq.Context.instance()
    socket = context.socket(zmq.REP)
    socket.setsockopt(zmq.LINGER, 0)
    answered = 0
    try:
        try:
            socket.bind(address)
        except zmq.ZMQError as err:
            raise OSError(err.errno, f"cannot bind {address}: {err}") from None
        if ready is not None:
            ready.set()
        while stop is None or not stop.is_set():
            if not socket.poll(POLL_MS):
                continue
            data = socket.recv()
            try:
                reply = _reply(runner, json.loads(data))
            except Exception as err:
                # The robot keeps its connection: every error is an answer, never a dead server.
                reply = {
                    "ok": False,
                    "error": str(err),
                    "type": "ValueError" if isinstance(err, ValueError) else "error",
                }
            socket.send(json.dumps(reply, allow_nan=False).encode())
            answered += 1
    except KeyboardInterrupt:
        pass
    finally:
        socket.close()
    return answered


class RemotePolicy:
    """A `pst serve` server as a policy: `reset()`, `act(observation) -> action`, as `PolicyRunner`.

    Raises `ValueError` with the server's message for a refused observation, `TimeoutError`
    when no reply comes within `timeout_s` (the socket is then reopened, so the next call can
    succeed), `RuntimeError` for any other failure on the server.
    """

    def __init__(self, address: str = f"tcp://127.0.0.1:{DEFAULT_PORT}", *, timeout_s: float = 5.0):
        import zmq

        if not (np.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"timeout_s: expected a positive number of seconds, got {timeout_s!r}")
        self.address = address
        self.timeout_s = float(timeout_s)
        self._zmq = zmq
        self._socket = None
        self.info: dict[str, Any] = self._request({"op": "info"})["info"]
        self.space_names = {group: tuple(self.info[group]) for group in ("entities", "targets", "extras")}

    def _connect(self) -> Any:
        zmq = self._zmq
        socket = zmq.Context.instance().socket(zmq.REQ)
        socket.setsockopt(zmq.LINGER, 0)
        socket.setsockopt(zmq.RCVTIMEO, round(1e3 * self.timeout_s))
        socket.setsockopt(zmq.SNDTIMEO, round(1e3 * self.timeout_s))
        socket.connect(self.address)
        return socket

    def _request(self, request: dict[str, Any]) -> dict[str, Any]:
        if self._socket is None:
            self._socket = self._connect()
        try:
            self._socket.send(json.dumps(request, allow_nan=False).encode())
            reply = json.loads(self._socket.recv())
        except self._zmq.Again:
            # A REQ socket that missed its reply cannot send again: start a fresh one.
            self.close()
            raise TimeoutError(
                f"{self.address}: no reply within {self.timeout_s:g} s; is `pst serve` running?"
            ) from None
        if not reply.get("ok"):
            error = ValueError if reply.get("type") == "ValueError" else RuntimeError
            raise error(reply.get("error", "the server refused the request"))
        return reply

    def reset(self) -> None:
        """Start a new episode on the server."""
        self._request({"op": "reset"})

    def act(self, observation: Observation | Mapping[str, Any]) -> np.ndarray:
        """The world-frame action `(D_a,)` the server's runner returns for `observation`."""
        if isinstance(observation, Observation):
            names = self.space_names
            observation = {
                "ee": np.asarray(observation.ee, dtype=np.float64).tolist(),
                **{g: dict(zip(names[g], np.asarray(getattr(observation, g), np.float64).tolist())) for g in names},
            }
        reply = self._request({"op": "act", "observation": observation})
        return np.asarray(reply["action"], dtype=np.float64)

    def close(self) -> None:
        if self._socket is not None:
            self._socket.close()
            self._socket = None

    def __enter__(self) -> RemotePolicy:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---- `pst serve` -----------------------------------------------------------------------


def add_serve_command(subparsers: argparse._SubParsersAction) -> None:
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
        help="address to bind; 0.0.0.0 serves every interface (default: %(default)s, this machine only)",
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
        choices=("ddim", "ddpm"),
        default=None,
        help="a diffusion policy's sampler (default: the checkpoint's)",
    )
    p.add_argument(
        "--precision", choices=("fp32", "bf16", "auto"), default=None, help="inference precision (default: the run's)"
    )
    p.set_defaults(run=_run_serve)


def _run_serve(args: argparse.Namespace) -> int:
    if not 1 <= args.port <= 65535:
        raise ValueError(f"--port: expected 1..65535, got {args.port}")
    if not args.checkpoint.is_file():
        raise ValueError(f"checkpoint: {args.checkpoint} is not a file; give a training run's last.pt")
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
        f"serving {args.checkpoint} ({info['policy']} in {info['space']}{sampling}, {info['device']}) on {address}; "
        f"observation: ee {info['pose']}, entities {info['entities']}, targets {info['targets']}, "
        f"extras {info['extras']}; Ctrl-C stops",
        flush=True,
    )
    answered = serve(runner, address)
    summary = runner.latency.summary()
    print(f"stopped after {answered} requests; act p50 {summary['p50_ms']:.2f} ms, p99 {summary['p99_ms']:.2f} ms")
    return 0
