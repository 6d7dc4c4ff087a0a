"""A fuzz layer over `pst serve` (issue 28), driven by hypothesis: random messages to a live
server on loopback, from REQ sockets, DEALER sockets with and without a REQ envelope, and raw
TCP; one to four frames each, of valid requests, damaged ones (flipped, cut, inserted bytes),
random JSON (in the request, in the observation, in one field of a good observation), random
bytes, and blobs at and beyond `MAX_REQUEST_BYTES`.

The property: the server never stops and always serves the next client; every single-frame
request within the size limit from a REQ (or a DEALER with the empty delimiter) gets a reply,
one JSON object, either an action of `action_dim` finite numbers or a `ValueError` whose
message is at most `MAX_ERROR_CHARS` long; never an "error" (an exception nobody expected).

The default suite runs a bounded, derandomized number of examples (seconds); the `slow` marker
runs many more, randomly (`pytest -m slow tests/deploy/test_server_fuzz.py`).
"""

from __future__ import annotations

import json
import socket

import pytest
import torch
import zmq
from hypothesis import event, given
from hypothesis import strategies as st
from pst.deploy import MAX_ERROR_CHARS, MAX_REQUEST_BYTES, PolicyRunner

from tests.fuzzing import fuzz_settings
from tests.policy_server import running_server

FAST, SLOW = fuzz_settings(300)
REPLY_MS = 60_000
"""How long a request may wait for its reply: generous, the machine may be loaded."""

GOOD_OBSERVATION = {
    "ee": [700.0, 650.0, 0.0],
    "entities": {"block": [760.0, 700.0, 0.3]},
    "targets": {"goal": [750.0, 750.0]},
}
GOOD = [
    {"op": "info"},
    {"op": "reset"},
    {"op": "act", "observation": GOOD_OBSERVATION},
    {"op": "act", "observation": GOOD_OBSERVATION, "client": "fuzz", "seq": 1},
]


@pytest.fixture(scope="module", autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def server(mlp_checkpoint):
    with running_server(PolicyRunner(mlp_checkpoint, device="cpu")) as server:
        yield server


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.integers()
    | st.integers(min_value=10**300, max_value=10**400)
    | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=10), inner, max_size=5),
    max_leaves=20,
)


@st.composite
def one_field_changed(draw) -> dict:
    """A good act whose one field (or one member of a group) is random JSON."""
    observation = json.loads(json.dumps(GOOD_OBSERVATION))
    where = draw(st.sampled_from(["ee", "entities", "targets", "extras", "block", "goal", "op", "seq", "client"]))
    value = draw(json_values)
    request = {"op": "act", "observation": observation}
    if where in ("block", "goal"):
        observation["entities" if where == "block" else "targets"][where] = value
    elif where in ("op", "seq", "client"):
        request[where] = value
    else:
        observation[where] = value
    return request


@st.composite
def damaged(draw) -> bytes:
    """A good request with bytes flipped, cut or inserted."""
    data = bytearray(json.dumps(draw(st.sampled_from(GOOD))).encode())
    for _ in range(draw(st.integers(1, 4))):
        how = draw(st.sampled_from(["flip", "cut", "insert"]))
        at = draw(st.integers(0, len(data) - 1)) if data else 0
        if how == "flip" and data:
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif how == "cut":
            del data[at:]
        else:
            data[at:at] = draw(st.binary(min_size=1, max_size=8))
    return bytes(data)


def _encode(value) -> bytes:
    return json.dumps(value).encode()


frames = st.one_of(
    st.sampled_from(GOOD).map(_encode),
    one_field_changed().map(_encode),
    st.builds(lambda o: {"op": "act", "observation": o}, json_values).map(_encode),
    json_values.map(_encode),
    damaged(),
    st.binary(max_size=64),
    st.sampled_from([0, 1, 65_536, MAX_REQUEST_BYTES, MAX_REQUEST_BYTES + 1, 3 * MAX_REQUEST_BYTES]).map(
        lambda n: b"{" * n
    ),
)


def _sendable(message: list[bytes]) -> bool:
    """Only the last frame may be over the limit: libzmq 4.3.5 aborts the *sending* process
    (session_base.cpp:233, EAGAIN) when the server closes the connection while frames of the
    message wait behind an oversized one and the client's socket is closed (here, the test's
    own process). The server is not affected (docs/RELIABILITY.md)."""
    return all(len(f) <= MAX_REQUEST_BYTES for f in message[:-1]) and sum(map(len, message)) <= 4 * MAX_REQUEST_BYTES


# Mostly one frame, the form a request has; sometimes up to four.
messages = st.tuples(
    st.sampled_from(["req"] * 6 + ["dealer", "dealer-no-envelope", "tcp"]),
    st.sampled_from([1] * 6 + [2, 3, 4]).flatmap(lambda n: st.lists(frames, min_size=n, max_size=n)).filter(_sendable),
)


def _check_reply(data: bytes) -> None:
    reply = json.loads(data)
    assert isinstance(reply, dict) and isinstance(reply.get("ok"), bool), reply
    if reply["ok"]:
        event("answered")
        if "action" in reply:
            action = reply["action"]
            assert len(action) == 2 and all(isinstance(v, float) for v in action), reply
    else:
        event("refused")
        assert reply["type"] == "ValueError", reply
        assert len(reply["error"]) <= MAX_ERROR_CHARS + 40, len(reply["error"])


def _send(address: str, kind: str, message: list[bytes]) -> None:
    answerable = all(len(f) <= MAX_REQUEST_BYTES for f in message)
    if kind == "tcp":
        host, port = address.removeprefix("tcp://").rsplit(":", 1)
        with socket.create_connection((host, int(port)), timeout=5) as raw:
            raw.sendall(b"".join(message)[:65_536])
        return
    sock = zmq.Context.instance().socket(zmq.REQ if kind == "req" else zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVTIMEO, REPLY_MS)
    try:
        sock.connect(address)
        sock.send_multipart(([b""] if kind == "dealer" else []) + message)
        if kind == "dealer-no-envelope" or not answerable:
            event("not answered: no envelope or over the size limit")
            return
        reply = sock.recv_multipart()
        if kind == "dealer":
            assert reply[0] == b"", reply
            reply = reply[1:]
        assert len(reply) == 1, reply
        if len(message) == 1:
            _check_reply(reply[0])
        else:
            event("several frames: refused")
            assert json.loads(reply[0])["error"].startswith("request: expected one frame"), reply
    finally:
        sock.close()


def _still_serves(server) -> None:
    sock = zmq.Context.instance().socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVTIMEO, REPLY_MS)
    try:
        sock.connect(server.address)
        sock.send(b'{"op": "info"}')
        assert json.loads(sock.recv())["info"]["action_dim"] == 2
    finally:
        sock.close()
    assert server.alive, server.failure


def _fuzz_once(server, message) -> None:
    kind, frames_ = message
    _send(server.address, kind, frames_)
    _still_serves(server)


@FAST
@given(messages)
def test_no_message_stops_the_server(server, message):
    _fuzz_once(server, message)


@pytest.mark.slow
@SLOW
@given(messages)
def test_no_message_stops_the_server_many(server, message):
    _fuzz_once(server, message)
