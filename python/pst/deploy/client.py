"""`RemotePolicy`: a `pst serve` server as a policy, its requests numbered so that a retry after
a timeout is answered from the server's reply cache."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pst.deploy.curve import _load_key
from pst.deploy.layout import Layout, _shown, check_observation
from pst.deploy.protocol import DEFAULT_PORT, MAX_ERROR_CHARS, MAX_REQUEST_BYTES, MAX_TIMEOUT_S, _encode
from pst.transforms.observation import Observation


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
        if client_key is not None and server_key is not None:
            self._curve = (_load_key(Path(client_key), secret=True), _load_key(Path(server_key), secret=False)[0])
        self._zmq = zmq
        self._socket: Any = None  # a zmq REQ socket, made on first use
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
