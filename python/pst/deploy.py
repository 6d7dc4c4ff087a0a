"""A trained policy in a robot's control loop: in process (`PolicyRunner`) or over a socket
(`pst serve`, `serve`, `RemotePolicy`).

`PolicyRunner` is the `Agent` of a checkpoint for one robot, called once per control step:
it keeps the last `T_X` observations (padding with the first one after `reset`, as training
windows and `pst.eval.rollout` do), runs the policy when its queue of actions is empty, queues
the `T_A,e` executed actions of the predicted chunk, and returns one world-frame action per
call. Step for step it takes the actions `pst.eval.rollout` takes on the same env; a call it
refuses changes nothing.

Over the wire (ZeroMQ REQ/REP, one UTF-8 JSON object per single-frame message of at most
`MAX_REQUEST_BYTES`; docs/DEPLOY.md) a request is one of::

    {"op": "info"}
    {"op": "reset"}
    {"op": "act", "observation": {"ee": [x, y, theta],
                                  "entities": {"block": [x, y, theta]},
                                  "targets": {"goal": [x, y]},
                                  "extras": {}}}

optionally numbered, ``"client": "<id>", "seq": n``: the server keeps each client's last
numbered reply and answers a repeated `seq` from it instead of acting twice. The reply is
``{"ok": true, ...}`` (`info`: the checkpoint's layout; `act`: ``"action": [...]`` and
``"latency_ms"``) or ``{"ok": false, "error": "...", "type": "ValueError"}``. The observation
is a dataset step's named form (docs/DATASETS.md). JSON floats are the shortest decimals that
parse back to the same float64, so a remote action is bit-identical to the in-process one.
"""

from __future__ import annotations

import argparse
import errno
import hashlib
import ipaddress
import json
import os
import sys
import time
from collections import OrderedDict, deque
from collections.abc import Mapping
from dataclasses import dataclass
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


@dataclass(frozen=True)
class Layout:
    """What one observation holds, as a checkpoint expects it (`ProblemSpace`'s names, or a
    server's `info`).

    Attributes:
        dim: 2 (SE(2) poses `x, y, theta`, points `x, y`) or 3 (SE(3) poses `x, y, z, qw, qx,
            qy, qz`, points `x, y, z`).
        entities, targets, extras: the names, in the order of `Observation`'s rows.
    """

    dim: int
    entities: tuple[str, ...] = ()
    targets: tuple[str, ...] = ()
    extras: tuple[str, ...] = ()

    @property
    def pose_dim(self) -> int:
        return 3 if self.dim == 2 else 7

    @classmethod
    def of(cls, space: ProblemSpace | Layout) -> Layout:
        if isinstance(space, Layout):
            return space
        return cls(space.dim, space.entity_names, space.target_names, space.extra_names)

    def names(self) -> dict[str, tuple[str, ...]]:
        return {"entities": self.entities, "targets": self.targets, "extras": self.extras}


def _shown(value: Any, limit: int = 80) -> str:
    """`repr(value)` cut to `limit` characters: a message quotes its input, never all of it."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 3]}..."


def _shown_names(names: set[Any]) -> str:
    """Up to 5 of `names`, each cut short: an unknown name may be as long as the request."""
    shown = sorted(_shown(n, 40) for n in names)
    more = f" and {len(shown) - 5} more" if len(shown) > 5 else ""
    return f"[{', '.join(shown[:5])}]{more}"


def _checked_field(name: str, value: Any, shape: tuple[int, ...], meaning: str) -> np.ndarray:
    """`value` as float64 of `shape`. Only numbers are taken: a string or a bool is not one
    (numpy would read "1.5" as 1.5 and True as 1)."""
    expected = f"expected numbers of shape {shape} ({meaning})"
    if isinstance(value, np.ndarray) and value.dtype.kind in "iuf":
        items = value
    elif type(value) is list and all(type(v) is float for v in value):
        items = np.array(value, dtype=np.float64)  # the wire's form, the common case: no check per item
    else:
        try:
            items = np.array(value, dtype=object)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: {expected}, got {_shown(value)}") from None
        for item in items.flat:
            if isinstance(item, (bool, np.bool_)) or not isinstance(item, (int, float, np.integer, np.floating)):
                raise ValueError(f"{name}: {expected}, got {_shown(item)} in {_shown(value)}")
    if items.shape != shape:
        raise ValueError(f"{name}: expected shape {shape} ({meaning}), got {items.shape}")
    try:
        array = np.asarray(items, dtype=np.float64)
    except OverflowError:
        raise ValueError(f"{name}: an integer beyond float64's range in {_shown(value)}") from None
    bad = ~np.isfinite(array)
    if bad.any():
        raise ValueError(f"{name}: non-finite value at index {tuple(int(i) for i in np.argwhere(bad)[0])}")
    return array


def check_observation(observation: Observation | Mapping[str, Any], space: ProblemSpace | Layout) -> Observation:
    """One robot's world-frame observation, checked against the layout of `space`.

    `observation` is an `Observation` without batch or time axes (`ee (P,)`, `entities (K, P)`,
    `targets (F, Q)`, `extras (E,)`) or a dataset step's named form: ``{"ee": [...],
    "entities": {name: pose}, "targets": {name: point}, "extras": {name: value}}`` (the last
    three may be left out when the layout has no such names). Numbers are Python or numpy
    ints and floats, in lists or numpy arrays; strings and bools are not numbers.

    Raises:
        ValueError: naming the field: a missing or unknown name, a wrong number of entities,
            targets or extras, a pose or point of the wrong size, something not a number, an
            integer beyond float64, a non-finite value, or (SE(3)) a quaternion whose norm is
            off 1 by more than the problem space's tolerance.
    """
    layout = Layout.of(space)
    pose = "x, y, theta" if layout.dim == 2 else "x, y, z, qw, qx, qy, qz"
    point = "x, y" if layout.dim == 2 else "x, y, z"
    names = layout.names()
    # Per named group: the shape of one member and what its numbers are.
    members = {"entities": ((layout.pose_dim,), pose), "targets": ((layout.dim,), point), "extras": ((), "a scalar")}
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
            raise ValueError(
                f"observation: unknown fields {_shown_names(unknown)}; expected ee, entities, targets, extras"
            )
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
                    + (f"; unknown {_shown_names(extra)}" if extra else "")
                )
            values = [_checked_field(f"observation.{group}[{n!r}]", given[n], shape, meaning) for n in names[group]]
            groups[group] = np.array(values, dtype=np.float64).reshape(len(values), *shape)
        ee = observation["ee"]
    else:
        raise ValueError(
            f"observation: expected a pst.transforms.Observation or a mapping, got {type(observation).__name__}"
        )
    obs = Observation(ee=_checked_field("observation.ee", ee, (layout.pose_dim,), pose), **groups)
    if layout.dim == 3:
        quats = [("observation.ee", obs.ee[3:])]
        quats += [(f"observation.entities[{n!r}]", p[3:]) for n, p in zip(layout.entities, obs.entities)]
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
            # The file's name, not its path: a client has no business knowing the server's directories.
            "checkpoint": self.checkpoint.name,
            "pose": "SE2" if self.space.dim == 2 else "SE3",
            "pose_dim": self.space.pose_dim,
            "point_dim": self.space.dim,
            **{group: list(names) for group, names in Layout.of(self.space).names().items()},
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
        observation (see `check_observation` for its two forms).

        Raises:
            ValueError: the observation does not match the checkpoint's layout, or the problem
                space cannot take the history it would complete (a coordinate near 1e308
                overflows) or the policy's prediction for it (not finite). The runner is then as
                it was: history, queue, sampling noise and latency record.
        """
        start = time.perf_counter()
        obs = check_observation(observation, self.space)
        history = deque(self._history or [obs] * self.agent.history, maxlen=self.agent.history)
        if self._history:
            history.append(obs)
        window = Observation.stack(list(history))[None]
        inferred = not self._queue
        if inferred:
            noise = self.agent.noise_state()
            try:
                chunk = self.agent.act(window)[0]
            except BaseException:
                self.agent.set_noise_state(noise)
                raise
            self._queue.extend(chunk)
        else:
            # Checked now, although no inference needs it yet: an observation accepted into the
            # history that the next inference refused would make every act refused until a reset.
            self.space.transform_obs(window)
        self._history = history
        action = self._queue.popleft()
        self.latency.record(time.perf_counter() - start, inferred)
        return action


# ---- the socket ------------------------------------------------------------------------

DEFAULT_PORT = 5555
POLL_MS = 100
"""How often `serve` checks its stop event while no request arrives."""
MAX_REQUEST_BYTES = 1 << 20
"""The largest message (ZeroMQ frame) `serve` reads and `RemotePolicy` sends or reads: 1 MiB.
An `act` of an SE(3) layout with a thousand entities is about 160 kB. ZeroMQ closes the
connection of a peer that announces a larger frame before reading it (`ZMQ_MAXMSGSIZE`): that
client gets no reply, and the server's memory and other clients are untouched."""
MAX_ERROR_CHARS = 1000
"""An error reply's message is cut to this many characters: it never echoes a request back."""
REPLY_CACHE_CLIENTS = 64
"""Clients whose last numbered reply the server keeps (the least recently seen is forgotten)."""
MAX_CLIENT_CHARS = 64
MAX_TIMEOUT_S = (2**31 - 1) / 1e3
"""ZeroMQ's longest socket timeout: 2**31 - 1 ms, 24.8 days."""
_OPS = ("info", "reset", "act")
_FIELDS = ("op", "observation", "client", "seq")


def _error_reply(err: BaseException) -> dict[str, Any]:
    message = str(err) if isinstance(err, ValueError) else f"{type(err).__name__}: {err}"
    if len(message) > MAX_ERROR_CHARS:
        message = f"{message[:MAX_ERROR_CHARS]}... ({len(message) - MAX_ERROR_CHARS} more characters)"
    return {"ok": False, "error": message, "type": "ValueError" if isinstance(err, ValueError) else "error"}


def _encode(message: dict[str, Any]) -> bytes:
    return json.dumps(message, allow_nan=False).encode()


class _Answers:
    """The server's half of the protocol: a reply for every request, and each client's last
    numbered reply, so that a retried request is answered again instead of executed again."""

    def __init__(self, runner: PolicyRunner):
        self.runner = runner
        # client -> (seq, the request's canonical digest, the reply sent)
        self._last: OrderedDict[str, tuple[int, bytes, bytes]] = OrderedDict()

    def answer(self, frame: bytes, frames: int) -> bytes:
        """The reply to one request message, `frame` its first frame of `frames`."""
        try:
            if frames != 1:
                raise ValueError(f"request: expected one frame holding one JSON object, got {frames} frames")
            try:
                request = json.loads(frame)
            except (ValueError, RecursionError) as err:
                raise ValueError(f"request: not a UTF-8 JSON object ({_shown(str(err), 200)})") from None
            client, seq = self._numbering(request)
        except Exception as err:
            return _encode(_error_reply(err))
        if seq is None:
            return self._execute(request)
        digest = hashlib.sha256(json.dumps(request, sort_keys=True).encode()).digest()
        last = self._last.get(client)
        if last is not None and seq <= last[0]:
            if seq == last[0] and digest == last[1]:
                self._last.move_to_end(client)
                return last[2]
            reason = "a different request" if seq == last[0] else f"seq {last[0]} already"
            return _encode(
                _error_reply(ValueError(f"request: seq {seq} of client {client!r} was answered for {reason}"))
            )
        reply = self._execute(request)
        self._last[client] = (seq, digest, reply)
        self._last.move_to_end(client)
        while len(self._last) > REPLY_CACHE_CLIENTS:
            self._last.popitem(last=False)
        return reply

    @staticmethod
    def _numbering(request: Any) -> tuple[str, int | None]:
        """The request's client and sequence number (None: not numbered), once its envelope is checked."""
        if not isinstance(request, dict) or request.get("op") not in _OPS:
            raise ValueError('request: expected {"op": "info" | "reset" | "act", ...}')
        unknown = set(request) - set(_FIELDS)
        if unknown:
            raise ValueError(f"request: unknown fields {_shown_names(unknown)}; expected {', '.join(_FIELDS)}")
        if (request["op"] == "act") != ("observation" in request):
            raise ValueError("request: an act request needs an 'observation', and only an act takes one")
        client = request.get("client", "")
        if not isinstance(client, str) or len(client) > MAX_CLIENT_CHARS:
            raise ValueError(f"request.client: expected a string of at most {MAX_CLIENT_CHARS} characters")
        seq = request.get("seq")
        if seq is not None and (type(seq) is not int or not 0 <= seq < 2**63):
            raise ValueError(f"request.seq: expected an integer in [0, 2**63), got {_shown(seq)}")
        return client, seq

    def _execute(self, request: dict[str, Any]) -> bytes:
        try:
            if request["op"] == "info":
                reply: dict[str, Any] = {"ok": True, "info": self.runner.info()}
            elif request["op"] == "reset":
                self.runner.reset()
                reply = {"ok": True}
            else:
                start = time.perf_counter()
                action = self.runner.act(request["observation"])
                reply = {"ok": True, "action": action.tolist(), "latency_ms": 1e3 * (time.perf_counter() - start)}
            return _encode(reply)
        except Exception as err:
            # The robot keeps its connection: every error is an answer, never a dead server.
            return _encode(_error_reply(err))


def create_curve_keys(directory: str | os.PathLike[str], clients: tuple[str, ...] = ("robot",)) -> None:
    """Write the CURVE keys of `pst serve --curve DIRECTORY`: the server's pair
    (`server.key_secret`, and `server.key`, its public half, for the clients), one pair per
    client name (`<name>.key_secret`: copy it and `server.key` to that client) and the public
    keys of the clients the server admits (`clients/<name>.key`; delete one to shut that
    client out). Secret files are readable by their owner only.

    Raises:
        FileExistsError: a key file of these names exists (keys are never replaced).
    """
    import zmq.auth

    directory = Path(directory)
    names = ("server", *clients)
    for name in names:
        for path in (
            directory / f"{name}.key",
            directory / f"{name}.key_secret",
            directory / "clients" / f"{name}.key",
        ):
            if path.exists():
                raise FileExistsError(errno.EEXIST, "a CURVE key exists; pst never replaces keys", str(path))
    (directory / "clients").mkdir(parents=True, exist_ok=True)
    for name in names:
        public, secret = (Path(p) for p in zmq.auth.create_certificates(directory, name))
        secret.chmod(0o600)
        if name != "server":
            public.rename(directory / "clients" / public.name)


def _curve_keys(directory: Path) -> tuple[bytes, bytes, Path]:
    """The server's (public, secret) key and the directory of admitted clients' keys, checked."""
    if not directory.is_dir():
        raise ValueError(f"--curve: {directory} is not a directory; pst.deploy.create_curve_keys writes one")
    public, secret = _load_key(directory / "server.key_secret", secret=True)
    clients = directory / "clients"
    if not any(clients.glob("*.key")):
        raise ValueError(f"--curve: {clients} holds no client's public key (*.key): no client could connect")
    return public, secret, clients


def _curve_server(context: Any, socket: Any, directory: Path) -> Any:
    """Make `socket` a CURVE server with the keys of `directory` (`create_curve_keys`) and
    start the authenticator that admits only the clients of `directory/clients`."""
    from zmq.auth.thread import ThreadAuthenticator

    public, secret, clients = _curve_keys(directory)
    authenticator = ThreadAuthenticator(context)
    authenticator.start()
    authenticator.configure_curve(domain="*", location=str(clients))
    socket.curve_secretkey, socket.curve_publickey, socket.curve_server = secret, public, True
    return authenticator


def _load_key(path: Path, *, secret: bool) -> tuple[bytes, bytes]:
    """(public, secret) of a key file; the secret is empty for a public key file."""
    import zmq.auth

    what = "a secret key file (*.key_secret)" if secret else "a public key file (*.key)"
    if not path.is_file():
        raise ValueError(f"{path}: not a file; expected {what} (pst.deploy.create_curve_keys)")
    try:
        public, private = zmq.auth.load_certificate(path)
    except (OSError, ValueError, UnicodeDecodeError):
        raise ValueError(f"{path}: not {what}") from None
    if secret and not private:
        raise ValueError(f"{path}: holds no secret key; expected {what}")
    return public, private or b""


MAX_ENVELOPE_FRAMES = 16
"""Routing frames (a routing id, then one per proxy) kept before a request's empty delimiter."""


def _receive(socket: Any) -> tuple[list[bytes] | None, bytes, int]:
    """One message of a ROUTER socket, read whole: (its envelope, the routing frames through the
    empty delimiter, to send back with the reply; the first frame after it; how many frames
    came after it). The envelope is None for a message to drop unanswered, as a REP would: no
    delimiter (a DEALER's bare frames), or routing frames longer than routing ids (255 bytes)
    or more than `MAX_ENVELOPE_FRAMES` of them. Each frame is at most `MAX_REQUEST_BYTES`;
    the frames after the first of the body are read and dropped."""
    import zmq

    envelope: list[bytes] | None = [socket.recv()]  # the routing id ROUTER prepends
    delimited, body, frames = False, b"", 0
    while socket.getsockopt(zmq.RCVMORE):
        frame = socket.recv()
        if delimited:
            body = frame if frames == 0 else body
            frames += 1
        elif envelope is not None:
            if len(frame) > 255 or len(envelope) >= MAX_ENVELOPE_FRAMES:
                envelope = None
            else:
                envelope.append(frame)
                delimited = frame == b""
    return (envelope, body, frames) if delimited else (None, b"", 0)


def serve(
    runner: PolicyRunner,
    address: str,
    *,
    stop: Any = None,
    ready: Any = None,
    curve: str | os.PathLike[str] | None = None,
) -> int:
    """Answer requests on the ZeroMQ REP socket bound at `address` (e.g. ``tcp://127.0.0.1:5555``)
    until `stop` (a `threading.Event`) is set or Ctrl-C; returns the number of requests answered.

    No message stops it: a request the runner refuses gets ``{"ok": false, "error": ...,
    "type": "ValueError"}``, so does one that is not a single frame of JSON; a frame over
    `MAX_REQUEST_BYTES` closes that client's connection unread. `curve`, a directory of
    `create_curve_keys`, makes the socket a CURVE server admitting only its clients' keys.
    `ready`, an event, is set once the socket is bound.
    """
    import zmq

    context = zmq.Context()
    # A ROUTER, not a REP: the envelope is parsed here. libzmq's REP keeps a half-read envelope
    # of a broken peer (raw TCP garbage passes as a ZMTP/1.0 one) and routes the next replies
    # to it, so that every later client waits forever.
    socket = context.socket(zmq.ROUTER)
    socket.setsockopt(zmq.LINGER, 0)
    socket.setsockopt(zmq.MAXMSGSIZE, MAX_REQUEST_BYTES)
    answers = _Answers(runner)
    authenticator = None
    answered = 0
    try:
        if curve is not None:
            authenticator = _curve_server(context, socket, Path(curve))
        try:
            socket.bind(address)
        except zmq.ZMQError as err:
            raise OSError(err.errno, f"cannot bind {address}: {err}") from None
        if ready is not None:
            ready.set()
        while stop is None or not stop.is_set():
            if not socket.poll(POLL_MS):
                continue
            envelope, body, frames = _receive(socket)
            if envelope is None:
                continue
            socket.send_multipart([*envelope, answers.answer(body, frames)])
            answered += 1
    except KeyboardInterrupt:
        pass
    finally:
        socket.close()
        if authenticator is not None:
            authenticator.stop()
        context.term()
    return answered


class RemotePolicy:
    """A `pst serve` server as a policy: `reset()`, `act(observation) -> action`, as `PolicyRunner`.

    Every request is numbered (`seq`, for this client's random id). After a `TimeoutError`,
    the next call of the same request (`act` with the same observation, `reset`) is the retry:
    it is sent with the same number, so the server answers it from its reply cache if it had
    already executed it; any other call is a new request.

    Raises `ValueError` for a refused observation (checked here first, against the server's
    `info`, then by the server: the same messages as `PolicyRunner`), `TimeoutError` when no
    reply comes within `timeout_s` (the socket is then reopened, so the next call can succeed),
    `RuntimeError` for any other failure on the server and for a reply that is not what `info`
    promises (an action of another size, a non-finite number).
    """

    def __init__(
        self,
        address: str = f"tcp://127.0.0.1:{DEFAULT_PORT}",
        *,
        timeout_s: float = 5.0,
        client_key: str | os.PathLike[str] | None = None,
        server_key: str | os.PathLike[str] | None = None,
    ):
        """Connect to `address` and read the server's `info`.

        Args:
            timeout_s: seconds to wait for each reply, in (0, `MAX_TIMEOUT_S`].
            client_key, server_key: for a server started with `--curve`: this client's
                `<name>.key_secret` and the server's `server.key` (`create_curve_keys`).
        """
        import zmq

        if not isinstance(timeout_s, (int, float, np.integer, np.floating)) or isinstance(timeout_s, (bool, np.bool_)):
            raise ValueError(f"timeout_s: expected a number of seconds, got {_shown(timeout_s)}")
        if not 0 < timeout_s <= MAX_TIMEOUT_S:
            raise ValueError(
                f"timeout_s: expected seconds in (0, {MAX_TIMEOUT_S:g}] (ZeroMQ's longest wait), got {timeout_s!r}"
            )
        if (client_key is None) != (server_key is None):
            raise ValueError("client_key, server_key: CURVE needs both (this client's .key_secret, the server's .key)")
        self.address = address
        self.timeout_s = float(timeout_s)
        self._curve = None
        if client_key is not None:
            self._curve = (
                _load_key(Path(client_key), secret=True),
                _load_key(Path(server_key), secret=False)[0],  # type: ignore[arg-type]
            )
        self._zmq = zmq
        self._socket = None
        self._client = os.urandom(8).hex()
        self._seq = 0
        self._unanswered: tuple[str, int] | None = None
        try:
            self.info: dict[str, Any] = self._request({"op": "info"})["info"]
            self.layout = self._layout(self.info)
        except BaseException:
            self.close()
            raise
        self.action_dim: int = self.info["action_dim"]
        self.space_names = self.layout.names()

    def _layout(self, info: Any) -> Layout:
        names = ("entities", "targets", "extras")
        if (
            not isinstance(info, dict)
            or info.get("pose") not in ("SE2", "SE3")
            or not all(isinstance(info.get(g), list) and all(isinstance(n, str) for n in info[g]) for g in names)
            or type(info.get("action_dim")) is not int
            or info["action_dim"] < 1
        ):
            raise RuntimeError(f"{self.address}: the info reply is not a pst server's layout: {_shown(info)}")
        return Layout(2 if info["pose"] == "SE2" else 3, *(tuple(info[g]) for g in names))

    def _connect(self) -> Any:
        zmq = self._zmq
        socket = zmq.Context.instance().socket(zmq.REQ)
        socket.setsockopt(zmq.LINGER, 0)
        socket.setsockopt(zmq.RCVTIMEO, round(1e3 * self.timeout_s))
        socket.setsockopt(zmq.SNDTIMEO, round(1e3 * self.timeout_s))
        socket.setsockopt(zmq.MAXMSGSIZE, MAX_REQUEST_BYTES)
        if self._curve is not None:
            (socket.curve_publickey, socket.curve_secretkey), socket.curve_serverkey = self._curve
        socket.connect(self.address)
        return socket

    def _request(self, request: dict[str, Any]) -> dict[str, Any]:
        key = json.dumps(request, allow_nan=False)
        if self._unanswered is not None and self._unanswered[0] == key:
            seq = self._unanswered[1]
        else:
            self._seq += 1
            seq = self._seq
        data = _encode({**request, "client": self._client, "seq": seq})
        if len(data) > MAX_REQUEST_BYTES:
            raise ValueError(f"request: {len(data)} bytes, over the server's limit of {MAX_REQUEST_BYTES}")
        if self._socket is None:
            self._socket = self._connect()
        try:
            self._socket.send(data)
            raw = self._socket.recv()
        except self._zmq.Again:
            # A REQ socket that missed its reply cannot send again: start a fresh one.
            self.close()
            self._unanswered = (key, seq)
            raise TimeoutError(
                f"{self.address}: no reply within {self.timeout_s:g} s; is `pst serve` running?"
            ) from None
        self._unanswered = None
        try:
            reply = json.loads(raw)
        except (ValueError, RecursionError):
            reply = None
        if not isinstance(reply, dict) or not isinstance(reply.get("ok"), bool):
            raise RuntimeError(f"{self.address}: the reply is not a pst server's: {_shown(raw)}")
        if not reply["ok"]:
            error = ValueError if reply.get("type") == "ValueError" else RuntimeError
            raise error(_shown(reply.get("error", "the server refused the request"), MAX_ERROR_CHARS + 100))
        return reply

    def reset(self) -> None:
        """Start a new episode on the server."""
        self._request({"op": "reset"})

    def act(self, observation: Observation | Mapping[str, Any]) -> np.ndarray:
        """The world-frame action `(D_a,)` the server's runner returns for `observation`, in
        either form `PolicyRunner.act` takes (numbers in lists or numpy arrays)."""
        obs = check_observation(observation, self.layout)
        named = {
            "ee": obs.ee.tolist(),
            **{g: dict(zip(names, getattr(obs, g).tolist())) for g, names in self.space_names.items()},
        }
        action = self._request({"op": "act", "observation": named}).get("action")
        if (
            not isinstance(action, list)
            or len(action) != self.action_dim
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in action)
        ):
            raise RuntimeError(f"{self.address}: the action {_shown(action)} is not {self.action_dim} numbers (info)")
        try:
            result = np.array(action, dtype=np.float64)
        except OverflowError:
            result = np.full(self.action_dim, np.inf)
        if not np.isfinite(result).all():
            raise RuntimeError(f"{self.address}: the action {_shown(action)} is not finite")
        return result

    def close(self) -> None:
        if self._socket is not None:
            self._socket.close()
            self._socket = None

    def __enter__(self) -> RemotePolicy:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---- `pst serve` -----------------------------------------------------------------------


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        # `*`, an interface or a host name: possibly every interface.
        return False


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
    if args.curve is not None:
        _curve_keys(args.curve)  # before the checkpoint loads: a mistake costs no wait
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
