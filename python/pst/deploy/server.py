"""`serve`: a `PolicyRunner` answering requests on a ZeroMQ socket; `_Answers`, the server's
half of the protocol (a reply for every request, each client's last numbered reply cached)."""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any

from pst.deploy.curve import _curve_server
from pst.deploy.layout import _shown, _shown_names
from pst.deploy.protocol import _FIELDS, _OPS, MAX_CLIENT_CHARS, MAX_REQUEST_BYTES, _encode, _error_reply
from pst.deploy.runner import PolicyRunner

POLL_MS = 100
"""How often `serve` checks its stop event while no request arrives."""
REPLY_CACHE_CLIENTS = 64
"""Clients whose last numbered reply the server keeps (the least recently seen is forgotten)."""


class _Answers:
    """The server's half of the protocol: a reply for every request, and each client's last
    numbered reply, so that a retried request is answered again instead of executed again."""

    def __init__(self, runner: PolicyRunner):
        self.runner = runner
        # client -> (seq, the request's canonical digest, the reply sent)
        self._last: OrderedDict[str, tuple[int, bytes, bytes]] = OrderedDict()

    def answer(self, frame: bytes, frames: int) -> bytes:
        """The reply to one request message, `frame` its first frame of `frames`; never raises."""
        try:
            if frames != 1:
                raise ValueError(f"request: expected one frame holding one JSON object, got {frames} frames")
            try:
                request = json.loads(frame)
            except (ValueError, RecursionError) as err:
                raise ValueError(f"request: not a UTF-8 JSON object ({_shown(str(err), 200)})") from None
            client, seq = self._numbering(request)
            if seq is None:
                return self._execute(request)
            digest = hashlib.sha256(json.dumps(request, sort_keys=True).encode()).digest()
            last = self._last.get(client)
            if last is not None and seq <= last[0]:
                if seq == last[0] and digest == last[1]:
                    self._last.move_to_end(client)
                    return last[2]
                reason = "a different request" if seq == last[0] else f"seq {last[0]} already"
                raise ValueError(f"request: seq {seq} of client {client!r} was answered for {reason}")
        except Exception as err:
            return _encode(_error_reply(err))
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
