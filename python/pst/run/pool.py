"""The one process pool of pst: the trainings of a run (`pst.run.schedule`) and the runs of a
sweep (`pst.run.sweep`) both run on it.

Its workers are spawned, not forked: a forked child would inherit torch's OpenMP thread pool in
an undefined state. Each worker starts with `threads` torch threads and a queue back to the
parent (`send`), on which a task reports its progress while it runs. A worker whose parent is
gone (`kill -9` of the sweep or of train.py) exits within a second instead of training on as
an orphan.

A worker that dies (killed for memory, say) breaks Python's process pool: every task it held
fails, and the other workers are terminated. The pool tells the task whose own worker died
(`WorkerDied`, its failure) from the tasks stopped or never started with it (`NotRun`, to be
submitted again), by the worker each task started on and how each worker ended.
"""

from __future__ import annotations

import itertools
import multiprocessing
import os
import queue
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import ALL_COMPLETED, FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

_messages: Any = None
"""In a worker: its queue to the parent (set when the worker starts)."""

_STARTED = "pst.run.pool: started"
"""The first message of each task: `(_STARTED, task id, worker pid)`."""

PARENT_POLL_S = 1.0
"""How often a worker checks that its parent is alive, seconds."""


class WorkerDied(RuntimeError):
    """The worker process running the task died under it (killed, out of memory, a crash)."""


class NotRun(RuntimeError):
    """The task was stopped, or never started, because another task's worker died: not its
    failure; submit it again."""


def _exit_with_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def _start_worker(threads: int, messages: Any) -> None:
    global _messages
    import torch

    torch.set_num_threads(threads)
    _messages = messages
    threading.Thread(target=_exit_with_parent, args=(os.getppid(),), daemon=True, name="pst-parent-watch").start()


def _tracked(task: int, fn: Callable[..., Any], *args: Any) -> Any:
    _messages.put((_STARTED, task, os.getpid()))
    return fn(*args)


def _exitcode(process: multiprocessing.process.BaseProcess, timeout: float = 5.0) -> int | None:
    """The exit code of a pool's worker, once the executor's own thread (which reaps it too)
    has collected it; None if it still runs after `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while process.exitcode is None and time.monotonic() < deadline:
        time.sleep(0.02)
    return process.exitcode


def _how_it_ended(exitcode: int) -> str:
    if exitcode < 0:
        name = signal.Signals(-exitcode).name if -exitcode in signal.valid_signals() else str(-exitcode)
        hint = " (out of memory, or kill -9)" if -exitcode == signal.SIGKILL else ""
        return f"killed by {name}{hint}"
    return f"exit status {exitcode}"


def send(message: Any) -> None:
    """From a task on the pool: put `message` on the queue its parent drains (`ProcessPool.messages`);
    outside a pool worker, nothing."""
    if _messages is not None:
        _messages.put(message)


class ProcessPool:
    """`workers` spawned processes with `threads` torch threads each. A pool broken by a dead
    worker is replaced at the next `submit`; `wait` reports the task that ran on the dead worker
    as `WorkerDied` and the others it held as `NotRun`."""

    def __init__(self, workers: int, threads: int):
        self.workers, self.threads = workers, threads
        self._context = multiprocessing.get_context("spawn")
        self._queue = self._context.Queue()
        self._ids = itertools.count()
        self._task: dict[Future, int] = {}
        self._started: dict[int, int] = {}  # task id: the pid of the worker it started on
        self._processes: dict[int, Any] = {}  # pid: multiprocessing.Process, of every pool so far
        self._inbox: list[Any] = []
        self._start()

    def _start(self) -> None:
        self._pool = ProcessPoolExecutor(
            self.workers, mp_context=self._context, initializer=_start_worker, initargs=(self.threads, self._queue)
        )

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        """Run `fn(*args)` in a worker; `fn` must be importable by name (a module-level function)."""
        task = next(self._ids)
        try:
            future = self._pool.submit(_tracked, task, fn, *args)
        except BrokenProcessPool:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._start()
            future = self._pool.submit(_tracked, task, fn, *args)
        # The executor starts its workers in `submit`: this is where they can be seen.
        self._processes.update(getattr(self._pool, "_processes", None) or {})
        self._task[future] = task
        return future

    def _drain(self) -> None:
        while True:
            try:
                message = self._queue.get_nowait()
            except queue.Empty:
                return
            if isinstance(message, tuple) and len(message) == 3 and message[0] == _STARTED:
                self._started[message[1]] = message[2]
            else:
                self._inbox.append(message)

    def _blame(self, broken: list[Future]) -> dict[Future, BaseException]:
        """Each task of a broken pool: `WorkerDied` where its own worker ended by itself,
        `NotRun` where the pool terminated its worker (SIGTERM) or it never started. If no
        worker can be blamed, every started task is (so a retry limit still ends the sweep)."""
        self._drain()
        errors: dict[Future, BaseException] = {}
        for future in broken:
            pid = self._started.get(self._task[future])
            process = self._processes.get(pid) if pid is not None else None
            code = None if process is None else _exitcode(process)
            if code is not None and code != -signal.SIGTERM:
                errors[future] = WorkerDied(f"its worker (pid {pid}) died: {_how_it_ended(code)}")
            else:
                errors[future] = NotRun("another task's worker died and took the pool down; not its failure")
        if not any(isinstance(e, WorkerDied) for e in errors.values()):
            for future in broken:
                if self._task[future] in self._started:
                    errors[future] = WorkerDied("a worker of the pool died while it ran, and which one is not known")
            if not any(isinstance(e, WorkerDied) for e in errors.values()):
                errors = {f: WorkerDied("a worker of the pool died before it started") for f in broken}
        return errors

    def wait(self, futures: list[Future], timeout: float) -> list[tuple[Future, Any, BaseException | None]]:
        """`(future, value, error)` of each of `futures` that finished within `timeout` seconds
        (at least one unless the time ran out); `error` None where it returned `value`; a pool
        broken by a dead worker gives all its tasks at once, as `WorkerDied` or `NotRun`."""
        done, _ = wait(futures, timeout=timeout, return_when=FIRST_COMPLETED)
        if any(isinstance(f.exception(), BrokenProcessPool) for f in done):
            # The executor fails every task it held in one sweep: collect them all before blaming.
            held = [f for f in futures if f not in done and not f.done()]
            more, _ = wait(held, timeout=1.0, return_when=ALL_COMPLETED)
            done |= {f for f in more if isinstance(f.exception(), BrokenProcessPool)}
        broken = [f for f in done if isinstance(f.exception(), BrokenProcessPool)]
        blamed = self._blame(broken) if broken else {}
        out: list[tuple[Future, Any, BaseException | None]] = []
        for future in done:
            err = blamed.get(future) or future.exception()
            out.append((future, None if err else future.result(), err))
            self._started.pop(self._task.pop(future), None)
        return out

    def messages(self) -> list[Any]:
        """Every message the tasks have `send`-ed since the last call, in order."""
        self._drain()
        out, self._inbox = self._inbox, []
        return out

    def close(self, terminate: bool = False) -> None:
        """Wait for the running tasks, cancel those not started, and stop the workers.
        `terminate`: stop the running tasks too (Ctrl-C, or the caller failing), instead of waiting
        for them; a task already handed to a worker cannot be cancelled, and a worker that takes
        the interrupt goes on to the next task it holds. What they wrote is whole (every file is
        written atomically), and a stopped run resumes from its last checkpoint."""
        if not terminate:
            self._pool.shutdown(wait=True, cancel_futures=True)
            return
        self._pool.shutdown(wait=False, cancel_futures=True)
        alive = [p for p in self._processes.values() if p.is_alive()]
        for process in alive:
            process.terminate()
        for process in alive:
            process.join(timeout=10)

    def __enter__(self) -> ProcessPool:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *_: object) -> None:
        self.close(terminate=exc_type is not None)
