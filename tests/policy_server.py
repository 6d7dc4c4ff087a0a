"""A `pst.deploy.serve` on loopback in a thread, for the tests of the policy server."""

from __future__ import annotations

import socket
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from pst.deploy import serve


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ServerThread:
    """`serve(runner, address, **kwargs)` running in a thread; `failure` is what it raised."""

    def __init__(self, runner: Any, **kwargs: Any):
        self.address = f"tcp://127.0.0.1:{free_port()}"
        self.stop, self.ready = threading.Event(), threading.Event()
        self.failure: BaseException | None = None
        self.answered: int | None = None
        self.thread = threading.Thread(target=self._run, args=(runner, kwargs), daemon=True)

    def _run(self, runner: Any, kwargs: dict[str, Any]) -> None:
        try:
            self.answered = serve(runner, self.address, stop=self.stop, ready=self.ready, **kwargs)
        except BaseException as err:  # kept for the test to report, not printed by threading
            self.failure = err

    @property
    def alive(self) -> bool:
        return self.thread.is_alive() and self.failure is None


@contextmanager
def running_server(runner: Any, **kwargs: Any) -> Iterator[ServerThread]:
    """A server answering on `server.address` until the block ends; the block fails if the
    server stopped by itself."""
    server = ServerThread(runner, **kwargs)
    server.thread.start()
    try:
        assert server.ready.wait(30), f"the server did not bind: {server.failure!r}"
        yield server
        assert server.alive, f"the server stopped: {server.failure!r}"
    finally:
        server.stop.set()
        server.thread.join(30)
    assert not server.thread.is_alive()
    assert server.failure is None, f"the server failed: {server.failure!r}"
