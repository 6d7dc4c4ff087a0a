"""A `BatchEnv` of gymnasium envs spread over worker processes, stepped in lockstep.

For simulators that step one episode at a time in Python (the MuJoCo tasks): the `N` episodes
are split into contiguous slices, one per worker process (by default one worker per available
CPU core); each worker owns its slice's envs for the whole run, and every `step` sends each
worker its rows of the batched action array and gathers the results in order. The envs must
return observations laid out as `pst.transforms.Observation` (a dict with `ee`, `entities`,
`targets`, `extras`) and infos with `distance`, `initial_distance` and `is_success`.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import traceback
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from pst.transforms.observation import Observation

_OBS_KEYS = ("ee", "entities", "targets", "extras")
_INFO_KEYS = {"distance": np.float64, "initial_distance": np.float64, "is_success": bool}


def _stack(results: list[tuple[dict, float, dict]]) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, np.ndarray]]:
    obs = {k: np.stack([r[0][k] for r in results]) for k in _OBS_KEYS}
    rewards = np.array([r[1] for r in results], dtype=np.float64)
    info = {k: np.array([r[2][k] for r in results], dtype=t) for k, t in _INFO_KEYS.items()}
    return obs, rewards, info


def _worker(conn, make_env: Callable[[], Any], options: list[dict]) -> None:
    """Serve `reset`, `step` and `close` for the envs of one slice until told to close."""
    envs = []
    try:
        envs = [make_env() for _ in options]
        conn.send(("ok", None))
        while True:
            cmd, payload = conn.recv()
            if cmd == "reset":
                results = []
                for env, opt in zip(envs, options):
                    obs, info = env.reset(options=opt)
                    results.append((obs, 0.0, info))
                conn.send(("ok", _stack(results)))
            elif cmd == "step":
                results = []
                for env, a in zip(envs, payload):
                    obs, reward, _, _, info = env.step(a)
                    results.append((obs, reward, info))
                conn.send(("ok", _stack(results)))
            elif cmd == "close":
                break
    except Exception:  # the parent re-raises it with the worker's traceback
        conn.send(("error", traceback.format_exc()))
    finally:
        for env in envs:
            env.close()
        conn.close()


class ProcessBatchEnv:
    """`N = len(options)` envs made by `make_env` in worker processes; env `i` is reset with
    `options[i]` (e.g. `{"object_pose": ...}`) at every `reset`.

    Args:
        make_env: a picklable callable returning a fresh env (a class or `functools.partial`).
            Workers are started with `spawn` (forking a parent that holds torch's threads can
            deadlock), so they import it anew, and the main script must be import-safe.
        options: one reset-options dict per env.
        n_workers: worker processes; default one per CPU core available, at most `N`.

    While the workers live, the parent's torch (if imported) runs on the cores they leave,
    at least one thread: its idle intra-op threads spin and, with the workers on every core,
    oversubscribe them (measured on 2 cores, 8 Assembly envs: policy inference 5-7 s per
    300-step rollout with torch's 2 threads, 0.4-0.6 s with 1). `close()` restores the count.

    Use as a context manager or call `close()`: workers are daemonic but hold simulators.
    """

    def __init__(self, make_env: Callable[[], Any], options: Sequence[dict], n_workers: int | None = None) -> None:
        if len(options) < 1:
            raise ValueError("options: expected at least one env (one options dict per env)")
        if n_workers is None:
            n_workers = len(os.sched_getaffinity(0))
        if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
            raise ValueError(f"n_workers: expected an int >= 1, got {n_workers!r}")
        self.num_envs = len(options)
        n_workers = min(n_workers, self.num_envs)
        torch = sys.modules.get("torch")
        self._torch_threads: int | None = None
        if torch is not None:
            self._torch_threads = torch.get_num_threads()
            torch.set_num_threads(max(1, len(os.sched_getaffinity(0)) - n_workers))
        bounds = np.linspace(0, self.num_envs, n_workers + 1).round().astype(int)
        self._slices = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
        ctx = mp.get_context("spawn")
        self._conns, self._procs = [], []
        try:
            for s in self._slices:
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_worker, args=(child, make_env, list(options[s])), daemon=True)
                proc.start()
                child.close()
                self._conns.append(parent)
                self._procs.append(proc)
            self._gather()
        except BaseException:
            self.close()
            raise

    def _gather(self) -> list[Any]:
        out: list[Any] = []
        errors: list[str] = []
        for conn in self._conns:
            try:
                status, payload = conn.recv()
            except EOFError:
                status, payload = (
                    "error",
                    (
                        "the worker died without a message (workers are spawned: a script that makes a "
                        "ProcessBatchEnv must guard its top level with `if __name__ == '__main__':`)"
                    ),
                )
            (out if status == "ok" else errors).append(payload)
        if errors:
            raise RuntimeError("a ProcessBatchEnv worker failed:\n" + errors[0])
        return out

    def _merge(self, parts: list[tuple]) -> tuple[Observation, np.ndarray, dict[str, np.ndarray]]:
        obs = Observation(*(np.concatenate([p[0][k] for p in parts]) for k in _OBS_KEYS))
        rewards = np.concatenate([p[1] for p in parts])
        info = {k: np.concatenate([p[2][k] for p in parts]) for k in _INFO_KEYS}
        return obs, rewards, info

    def reset(self) -> Observation:
        """Reset every env to its options; the `(N, ...)` observation."""
        for conn in self._conns:
            conn.send(("reset", None))
        obs, _, _ = self._merge(self._gather())
        return obs

    def step(self, actions: np.ndarray) -> tuple[Observation, np.ndarray, dict[str, np.ndarray]]:
        """Apply world-frame actions `(N, D_a)`; the observation, rewards `(N,)` and info
        arrays `distance`, `initial_distance`, `is_success` `(N,)`."""
        a = np.asarray(actions, dtype=np.float64)
        if a.ndim != 2 or a.shape[0] != self.num_envs:
            raise ValueError(f"actions: expected shape (N={self.num_envs}, D_a), got {a.shape}")
        for conn, s in zip(self._conns, self._slices):
            conn.send(("step", a[s]))
        return self._merge(self._gather())

    def close(self) -> None:
        """Stop the workers (idempotent)."""
        for conn in self._conns:
            try:
                conn.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
                proc.join()
        for conn in self._conns:
            conn.close()
        self._conns, self._procs = [], []
        if self._torch_threads is not None:
            sys.modules["torch"].set_num_threads(self._torch_threads)
            self._torch_threads = None

    def __enter__(self) -> ProcessBatchEnv:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
