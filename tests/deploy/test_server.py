"""`pst serve` and `RemotePolicy` hold against bad clients and bad servers (issue 28): no message stops the server;
a request over the size limit is refused unread and an error reply never echoes its input; a
retried `act` is answered from the server's reply cache instead of executed twice; a refused
`act` changes nothing in the runner; binding beyond loopback warns, `info` hides the server's
paths and CURVE admits only the clients' keys; `RemotePolicy` takes what the runner takes and
checks every reply against `info`; numbers are numbers."""

from __future__ import annotations

import json
import os
import socket
import stat
import threading
import time

import numpy as np
import pytest
import torch
import zmq
from pst.cli import main
from pst.deploy import (
    MAX_ERROR_CHARS,
    MAX_REQUEST_BYTES,
    MAX_TIMEOUT_S,
    PolicyRunner,
    RemotePolicy,
    create_curve_keys,
)
from pst.deploy.server import _Answers
from pst.transforms.observation import Observation

from tests.policy_server import free_port, running_server

WAIT_S = 60
"""How long a test waits for a reply it expects: generous, the machine may be loaded (a reply
that is expected never to come is waited for less than a second)."""
WAIT_MS = 1000 * WAIT_S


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


def _observation(step: int = 0) -> dict:
    return {
        "ee": [700.0 + 3.0 * step, 650.0 - 2.0 * step, 0.01 * step],
        "entities": {"block": [760.0, 700.0, 0.3]},
        "targets": {"goal": [750.0, 750.0]},
    }


def _exchange(address: str, frames: list[bytes], kind: int = zmq.REQ, timeout_ms: int = WAIT_MS) -> list[bytes] | None:
    """Send `frames` as one message from a fresh `kind` socket; the reply's frames, or None
    when none came within `timeout_ms`."""
    sock = zmq.Context.instance().socket(kind)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVTIMEO, timeout_ms)
    try:
        sock.connect(address)
        sock.send_multipart(frames)
        return sock.recv_multipart()
    except zmq.Again:
        return None
    finally:
        sock.close()


def _ask(address: str, request: dict | bytes, timeout_ms: int = WAIT_MS) -> dict:
    data = request if isinstance(request, bytes) else json.dumps(request).encode()
    reply = _exchange(address, [data], timeout_ms=timeout_ms)
    assert reply is not None and len(reply) == 1, "no reply"
    return json.loads(reply[0])


def _still_serves(address: str) -> None:
    assert _ask(address, {"op": "info"})["info"]["action_dim"] == 2


# ---- no message stops the server -------------------------------------------------------


def test_a_multipart_request_is_answered_and_the_server_goes_on(server):
    reply = _exchange(server.address, [b'{"op": "info"}', b"x"])
    assert reply is not None
    answer = json.loads(reply[0])
    assert answer == {
        "ok": False,
        "error": "request: expected one frame holding one JSON object, got 2 frames",
        "type": "ValueError",
    }
    _still_serves(server.address)


def test_dealer_envelopes_are_dropped_or_answered_and_the_server_goes_on(server):
    # Three frames and no empty delimiter: not a REQ envelope, ZeroMQ's REP drops it.
    assert _exchange(server.address, [b'{"op": "info"}', b"x", b"y"], zmq.DEALER, timeout_ms=300) is None
    _still_serves(server.address)
    # With the delimiter, a REQ's envelope: two frames are refused, one is answered.
    reply = _exchange(server.address, [b"", b'{"op": "info"}', b"x"], zmq.DEALER)
    assert reply is not None and reply[0] == b"" and "got 2 frames" in json.loads(reply[1])["error"]
    reply = _exchange(server.address, [b"", b'{"op": "info"}'], zmq.DEALER)
    assert reply is not None and json.loads(reply[1])["ok"] is True
    _still_serves(server.address)


def test_raw_tcp_garbage_never_takes_the_next_clients_replies(server):
    # Bytes that are not a ZMTP greeting pass as a ZMTP/1.0 peer's frames; libzmq's REP socket
    # kept such a peer's half-read envelope and sent the next clients' replies to it.
    rng = np.random.default_rng(0)
    host, port = server.address.removeprefix("tcp://").rsplit(":", 1)
    for _ in range(30):
        digits = "".join(map(str, rng.integers(0, 10, 400))).encode()
        with socket.create_connection((host, int(port)), timeout=10) as raw:
            raw.sendall(digits + json.dumps({"op": "act", "observation": _observation()}).encode())
        assert (
            _ask(
                server.address,
                {"op": "info"},
            )["ok"]
            is True
        )


# ---- exposure: size limit, bounded errors -----------------------------------------------


def test_a_request_over_the_size_limit_is_refused_unread_and_others_are_served(server):
    # At the limit: read and answered (it is not JSON).
    at_limit = _ask(server.address, b" " * MAX_REQUEST_BYTES)
    assert at_limit["ok"] is False and at_limit["error"].startswith("request: not a UTF-8 JSON object")
    # One byte over: ZeroMQ closes that connection on the frame's header; no reply ever comes.
    assert _exchange(server.address, [b" " * (MAX_REQUEST_BYTES + 1)], timeout_ms=500) is None
    _still_serves(server.address)


@pytest.mark.parametrize(
    "observation",
    [
        {**_observation(), "k" * 500_000: 1},
        {**_observation(), "entities": {"block": [1.0, 2.0, 3.0], "c" * 500_000: [1.0, 2.0, 3.0]}},
        {**_observation(), "ee": "x" * 500_000},
        {**_observation(), "ee": [1.0] * 100_000},
        {**_observation(), "ee": [[1.0, "x" * 100_000]] * 3},
    ],
    ids=["key", "entity-name", "string", "long-list", "nested"],
)
def test_an_error_reply_never_echoes_its_input(server, observation):
    reply = _ask(server.address, {"op": "act", "observation": observation})
    assert reply["ok"] is False and reply["type"] == "ValueError"
    assert len(reply["error"]) <= MAX_ERROR_CHARS
    assert reply["error"].startswith("observation")


def test_an_unknown_request_field_is_refused_in_bounded_words(server):
    reply = _ask(server.address, {"op": "info", "z" * 100_000: 1})
    assert reply["ok"] is False and reply["error"].startswith("request: unknown fields ['zzz")
    assert len(reply["error"]) <= 200


# ---- a retried act is not executed twice -------------------------------------------------


class SlowFirstAct:
    """A runner whose first `act` takes longer than the client waits."""

    def __init__(self, runner: PolicyRunner, delay_s: float):
        self.runner, self.delay_s, self.acts = runner, delay_s, 0

    def info(self):
        return self.runner.info()

    def reset(self):
        self.runner.reset()

    def act(self, observation):
        self.acts += 1
        if self.acts == 1:
            time.sleep(self.delay_s)
        return self.runner.act(observation)


def test_a_retried_act_is_answered_from_the_reply_cache_not_executed_twice(mlp_checkpoint):
    fresh = PolicyRunner(mlp_checkpoint, device="cpu")
    expected = [fresh.act(_observation(step)) for step in range(4)]
    slow = SlowFirstAct(PolicyRunner(mlp_checkpoint, device="cpu"), delay_s=1.5)
    with running_server(slow) as server, RemotePolicy(server.address, timeout_s=WAIT_S) as remote:
        remote.close()  # the next request opens a socket with the short timeout
        remote.timeout_s = 0.5
        with pytest.raises(TimeoutError, match="no reply within 0.5 s"):
            remote.act(_observation(0))
        remote.timeout_s = WAIT_S
        # The retry: the same observation, so the same sequence number; the server had run it.
        np.testing.assert_array_equal(remote.act(_observation(0)), expected[0])
        for step in range(1, 4):
            np.testing.assert_array_equal(remote.act(_observation(step)), expected[step])
    assert slow.acts == 4


class CountingRunner:
    def __init__(self):
        self.acts = 0

    def info(self):
        return {}

    def reset(self):
        pass

    def act(self, observation):
        self.acts += 1
        return np.array([float(self.acts), 0.0])


def test_numbered_requests_execute_once_and_stale_ones_are_refused():
    runner = CountingRunner()
    answers = _Answers(runner)

    def ask(request: dict) -> dict:
        return json.loads(answers.answer(json.dumps(request).encode(), 1))

    act = {"op": "act", "observation": {}, "client": "a", "seq": 5}
    first = ask(act)
    assert ask(act) == first and runner.acts == 1
    assert ask({**act, "client": "b"})["action"] == [2.0, 0.0]
    changed = ask({**act, "observation": {"ee": []}})
    assert changed["error"] == "request: seq 5 of client 'a' was answered for a different request"
    assert ask({**act, "seq": 4})["error"] == "request: seq 4 of client 'a' was answered for seq 5 already"
    assert ask({**act, "seq": 6})["action"] == [3.0, 0.0]
    # Without a number every request executes: the protocol of a client that never retries.
    plain = {"op": "act", "observation": {}}
    assert ask(plain)["action"] == [4.0, 0.0] and ask(plain)["action"] == [5.0, 0.0]
    for seq in (-1, 2**63, True, 1.0, "1"):
        assert ask({**plain, "seq": seq})["error"].startswith("request.seq: expected an integer in [0, 2**63)")
    assert ask({**plain, "client": "c" * 65})["error"].startswith("request.client: expected a string")
    assert runner.acts == 5


# ---- a refused act changes nothing --------------------------------------------------------


def _far(step: int) -> dict:
    # Both finite, but the block in the frame of the end effector overflows float64.
    observation = _observation(step)
    observation["ee"][0], observation["entities"]["block"][0] = 1.79e308, -1.79e308
    return observation


@pytest.mark.parametrize("which", ["mlp_checkpoint", "dp_checkpoint"])
def test_a_refused_act_changes_nothing_in_the_runner(which, request):
    checkpoint = request.getfixturevalue(which)
    fresh = PolicyRunner(checkpoint, device="cpu")
    expected = [fresh.act(_observation(step)) for step in range(8)]
    runner = PolicyRunner(checkpoint, device="cpu")
    got = []
    n_exec = runner.agent.n_action_steps
    for step in range(8):
        # Refused at an inference (step 0, n_exec) and between inferences (the others).
        with pytest.raises(ValueError, match="overflows float64"):
            runner.act(_far(step))
        got.append(runner.act(_observation(step)))
    np.testing.assert_array_equal(np.array(got), np.array(expected))
    assert runner.latency.calls == 8 and runner.latency.summary()["inference_calls"] == -(-8 // n_exec)


@pytest.mark.parametrize("which", ["mlp_checkpoint", "dp_checkpoint"])
def test_a_refused_prediction_puts_the_sampling_noise_back(which, request):
    checkpoint = request.getfixturevalue(which)
    fresh = PolicyRunner(checkpoint, device="cpu")
    expected = [fresh.act(_observation(step)) for step in range(3)]
    runner = PolicyRunner(checkpoint, device="cpu")
    unnormalize = runner.agent.y_norm.unnormalize
    runner.agent.y_norm.unnormalize = lambda pred: unnormalize(pred) * float("nan")
    with pytest.raises(ValueError, match="pred: non-finite value"):
        runner.act(_observation(0))
    runner.agent.y_norm.unnormalize = unnormalize
    # The diffusion policy had drawn its noise for the refused call: it is drawn again.
    np.testing.assert_array_equal(np.array([runner.act(_observation(s)) for s in range(3)]), np.array(expected))


# ---- exposure: loopback warning, info, CURVE ---------------------------------------------


@pytest.mark.parametrize(
    "host, warns", [("127.0.0.1", False), ("localhost", False), ("::1", False), ("0.0.0.0", True), ("*", True)]
)
def test_binding_beyond_loopback_warns(host, warns, mlp_checkpoint, monkeypatch, capsys):
    served = []
    # pst serve looks `serve` up in its own module (pst.cli.serve), so that is where it is replaced.
    monkeypatch.setattr("pst.cli.serve.serve", lambda runner, address, curve: served.append(address) or 0)
    assert main(["serve", mlp_checkpoint, "--host", host, "--device", "cpu"]) == 0
    assert served == [f"tcp://{host}:5555"]
    err = capsys.readouterr().err
    assert ("warning: --host" in err and "not loopback" in err and "--curve" in err) == warns, err


def test_info_names_the_checkpoint_file_not_its_path(server, mlp_checkpoint):
    info = _ask(server.address, {"op": "info"})["info"]
    assert info["checkpoint"] == "last.pt"
    assert os.path.dirname(mlp_checkpoint) not in json.dumps(info)


def test_curve_admits_only_the_clients_keys(tmp_path, mlp_checkpoint):
    keys = tmp_path / "keys"
    create_curve_keys(keys, clients=("robot", "visitor"))
    assert sorted(p.name for p in (keys / "clients").iterdir()) == ["robot.key", "visitor.key"]
    for secret in keys.glob("*.key_secret"):
        assert stat.S_IMODE(secret.stat().st_mode) == 0o600
    with pytest.raises(FileExistsError, match="server.key"):
        create_curve_keys(keys)
    for names in [("",), ("server",), ("../robot",), ("a/b",), ("r", "r")]:
        with pytest.raises(ValueError, match="clients: .* is not a file name of its own"):
            create_curve_keys(tmp_path / "other", clients=names)
    assert not (tmp_path / "other").exists()
    (keys / "clients" / "visitor.key").unlink()  # shut the visitor out
    runner = PolicyRunner(mlp_checkpoint, device="cpu")
    expected = PolicyRunner(mlp_checkpoint, device="cpu").act(_observation())
    with running_server(runner, curve=keys) as server:
        robot = {"client_key": keys / "robot.key_secret", "server_key": keys / "server.key"}
        with RemotePolicy(server.address, timeout_s=WAIT_S, **robot) as remote:
            np.testing.assert_array_equal(remote.act(_observation()), expected)
        visitor = {"client_key": keys / "visitor.key_secret", "server_key": keys / "server.key"}
        with pytest.raises(TimeoutError):
            RemotePolicy(server.address, timeout_s=0.5, **visitor)
        with pytest.raises(TimeoutError):
            RemotePolicy(server.address, timeout_s=0.5)
        assert _exchange(server.address, [b'{"op": "info"}'], timeout_ms=300) is None
    with pytest.raises(ValueError, match="client_key, server_key: CURVE needs both"):
        RemotePolicy(server.address, client_key=keys / "robot.key_secret")


def test_pst_serve_curve_mistakes_are_one_line(tmp_path, mlp_checkpoint, capsys):
    assert main(["serve", mlp_checkpoint, "--curve", str(tmp_path / "none")]) == 2
    assert f"--curve: {tmp_path / 'none'} is not a directory" in capsys.readouterr().err
    assert main(["serve", mlp_checkpoint, "--curve", str(tmp_path)]) == 2
    assert f"{tmp_path / 'server.key_secret'}: not a file" in capsys.readouterr().err
    create_curve_keys(tmp_path)
    (tmp_path / "clients" / "robot.key").unlink()
    assert main(["serve", mlp_checkpoint, "--curve", str(tmp_path)]) == 2
    assert "holds no client's public key" in capsys.readouterr().err
    (tmp_path / "server.key_secret").write_text("garbage")
    assert main(["serve", mlp_checkpoint, "--curve", str(tmp_path)]) == 2
    assert f"{tmp_path / 'server.key_secret'}: " in capsys.readouterr().err


# ---- RemotePolicy takes what the runner takes and checks replies -------------------------


def test_remote_policy_takes_numpy_arrays_as_the_runner_does(server, mlp_checkpoint):
    as_arrays = {
        "ee": np.array([700.0, 650.0, 0.0]),
        "entities": {"block": np.array([760, 700, 0], dtype=np.int64)},
        "targets": {"goal": np.array([750.0, 750.0], dtype=np.float32)},
        "extras": {},
    }
    as_observation = Observation(
        np.array([700.0, 650.0, 0.0]), np.array([[760.0, 700.0, 0.0]]), np.array([[750.0, 750.0]]), np.zeros(0)
    )
    runner = PolicyRunner(mlp_checkpoint, device="cpu")
    with RemotePolicy(server.address, timeout_s=WAIT_S) as remote:
        remote.reset()
        for observation in (as_arrays, as_observation, as_arrays):
            np.testing.assert_array_equal(remote.act(observation), runner.act(observation))


def _fake_server(replies: list[bytes], **layout) -> tuple[str, threading.Thread]:
    """A REP socket that answers the info request (of `layout`, by default PushT's), then each
    request with the next of `replies`."""
    address = f"tcp://127.0.0.1:{free_port()}"
    info = {"pose": "SE2", "entities": ["block"], "targets": ["goal"], "extras": [], "action_dim": 2, **layout}
    sock = zmq.Context.instance().socket(zmq.REP)
    sock.setsockopt(zmq.LINGER, WAIT_MS)  # it closes right after its last reply: deliver that first
    sock.bind(address)

    def run():
        try:
            for reply in [json.dumps({"ok": True, "info": info}).encode(), *replies]:
                if not sock.poll(WAIT_MS):
                    return
                sock.recv()
                sock.send(reply)
        finally:
            sock.close()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return address, thread


@pytest.mark.parametrize(
    "reply, message",
    [
        (b'{"ok": true, "action": [NaN, 1.0]}', "is not finite"),
        (b'{"ok": true, "action": [1e400, 1.0]}', "is not finite"),
        (b'{"ok": true, "action": [1' + b"0" * 400 + b", 1.0]}", "is not finite"),
        (b'{"ok": true, "action": [1.0, 2.0, 3.0, 4.0, 5.0]}', "is not 2 numbers"),
        (b'{"ok": true, "action": ["1.0", 2.0]}', "is not 2 numbers"),
        (b'{"ok": true, "action": [true, 2.0]}', "is not 2 numbers"),
        (b'{"ok": true}', "the action None is not 2 numbers"),
        (b"[1, 2]", "the reply is not a pst server's"),
        (b"\xff\xfe", "the reply is not a pst server's"),
        (b'{"ok": false, "error": "' + b"e" * 100_000 + b'"}', "eee"),
    ],
)
def test_remote_policy_checks_the_reply_against_info(reply, message):
    address, thread = _fake_server([reply])
    with RemotePolicy(address, timeout_s=WAIT_S) as remote:
        with pytest.raises(RuntimeError, match=message) as caught:
            remote.act(_observation())
    assert len(str(caught.value)) <= MAX_ERROR_CHARS + 200
    thread.join(WAIT_S)


def test_remote_policy_refuses_to_send_a_request_over_the_limit():
    names = [f"entity{i}" for i in range(20_000)]
    address, thread = _fake_server([], pose="SE3", entities=names, targets=[])
    pose = [0.123456789012345, 0.223456789012345, 0.323456789012345, 1.0, 0.0, 0.0, 0.0]  # 3 MB in all
    with RemotePolicy(address, timeout_s=WAIT_S) as remote:
        with pytest.raises(ValueError, match=f"request: .* bytes, over the server's limit of {MAX_REQUEST_BYTES}"):
            remote.act({"ee": pose, "entities": dict.fromkeys(names, pose)})
    thread.join(WAIT_S)


@pytest.mark.parametrize("info", [{}, {"pose": "SE4"}, [], "x" * 100_000])
def test_remote_policy_refuses_a_server_whose_info_is_not_a_layout(info):
    address = f"tcp://127.0.0.1:{free_port()}"
    sock = zmq.Context.instance().socket(zmq.REP)
    sock.setsockopt(zmq.LINGER, 0)
    sock.bind(address)
    thread = threading.Thread(target=lambda: (sock.recv(), sock.send(json.dumps({"ok": True, "info": info}).encode())))
    thread.start()
    try:
        with pytest.raises(RuntimeError, match="the info reply is not a pst server's layout") as caught:
            RemotePolicy(address, timeout_s=WAIT_S)
        assert len(str(caught.value)) < 300
    finally:
        thread.join(WAIT_S)
        sock.close()


@pytest.mark.parametrize(
    "timeout_s, message",
    [
        (3e6, r"expected seconds in \(0, 2.14748e\+06\] \(ZeroMQ's longest wait\), got 3000000.0"),
        (0, "expected seconds in"),
        (float("inf"), "expected seconds in"),
        (float("nan"), "expected seconds in"),
        (True, "expected a number of seconds, got True"),
        ("5", "expected a number of seconds, got '5'"),
    ],
)
def test_remote_policy_timeout_is_checked(timeout_s, message):
    with pytest.raises(ValueError, match=f"timeout_s: {message}"):
        RemotePolicy(f"tcp://127.0.0.1:{free_port()}", timeout_s=timeout_s)


def test_the_longest_timeout_is_taken():
    address, thread = _fake_server([])
    with RemotePolicy(address, timeout_s=MAX_TIMEOUT_S) as remote:
        assert remote.info["action_dim"] == 2
    thread.join(WAIT_S)


# ---- numbers are numbers -----------------------------------------------------------------


@pytest.mark.parametrize(
    "value, message",
    [
        ([10**400, 650.0, 0.0], "an integer beyond float64's range in"),
        (["700", 650.0, 0.0], r"expected numbers of shape \(3,\) \(x, y, theta\), got '700' in"),
        ([True, 650.0, 0.0], r"expected numbers of shape \(3,\) \(x, y, theta\), got True in"),
        (np.array([True, False, True]), "expected numbers .*, got (np.)?True"),
        (np.array(["1", "2", "3"]), "expected numbers .*, got (np.str_\\()?'1'"),
        ("1.5", "expected numbers .*, got '1.5'"),
        ([None, 1.0, 2.0], "expected numbers .*, got None in"),
    ],
)
def test_only_numbers_are_taken_as_numbers(value, message, mlp_checkpoint, server):
    runner = PolicyRunner(mlp_checkpoint, device="cpu")
    observation = {**_observation(), "ee": value}
    with pytest.raises(ValueError, match=f"observation.ee: {message}"):
        runner.act(observation)
    assert runner.latency.calls == 0
    if not isinstance(value, np.ndarray):
        reply = _ask(server.address, {"op": "act", "observation": observation})
        assert reply["type"] == "ValueError" and reply["error"].startswith("observation.ee: ")
