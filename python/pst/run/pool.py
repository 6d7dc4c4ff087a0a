"""The one process pool of pst: the trainings of a run (`pst.run.schedule`) and the runs of a
sweep (`pst.run.sweep`) both run on it.

Its workers are spawned, not forked: a forked child would inherit torch's OpenMP thread pool in
an undefined state. Each worker starts with `threads` torch threads and a queue back to the
parent (`send`), on which a task reports its progress while it runs.
"""

from __future__ import annotations

import multiprocessing
import queue
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

_messages: Any = None
"""In a worker: its queue to the parent (set when the worker starts)."""


def _start_worker(threads: int, messages: Any) -> None:
    global _messages
    import torch

    torch.set_num_threads(threads)
    _messages = messages


def send(message: Any) -> None:
    """From a task on the pool: put `message` on the queue its parent drains (`ProcessPool.messages`);
    outside a pool worker, nothing."""
    if _messages is not None:
        _messages.put(message)


class ProcessPool:
    """`workers` spawned processes with `threads` torch threads each. A pool broken by a dead
    worker (killed for memory, say) is replaced at the next `submit`; the tasks it held fail."""

    def __init__(self, workers: int, threads: int):
        self.workers, self.threads = workers, threads
        self._context = multiprocessing.get_context("spawn")
        self._queue = self._context.Queue()
        self._start()

    def _start(self) -> None:
        self._pool = ProcessPoolExecutor(
            self.workers, mp_context=self._context, initializer=_start_worker, initargs=(self.threads, self._queue)
        )

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        """Run `fn(*args)` in a worker; `fn` must be importable by name (a module-level function)."""
        try:
            return self._pool.submit(fn, *args)
        except BrokenProcessPool:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._start()
            return self._pool.submit(fn, *args)

    def wait(self, futures: list[Future], timeout: float) -> list[tuple[Future, Any, BaseException | None]]:
        """`(future, value, error)` of each of `futures` that finished within `timeout` seconds
        (at least one unless the time ran out); `error` None where it returned `value`."""
        done, _ = wait(futures, timeout=timeout, return_when=FIRST_COMPLETED)
        out: list[tuple[Future, Any, BaseException | None]] = []
        for future in done:
            err = future.exception()
            out.append((future, None if err else future.result(), err))
        return out

    def messages(self) -> list[Any]:
        """Every message the tasks have `send`-ed since the last call, in order."""
        out = []
        while True:
            try:
                out.append(self._queue.get_nowait())
            except queue.Empty:
                return out

    def close(self) -> None:
        """Wait for the running tasks, cancel those not started, and stop the workers."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> ProcessPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
