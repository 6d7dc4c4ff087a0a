"""`PolicyRunner`: a checkpoint's `Agent` for one robot at control rate (observation history,
action queue), and `Latency`, the wall time of its calls."""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pst.deploy.layout import Layout, _dummy_observation, check_observation
from pst.transforms.observation import Observation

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
        try:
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
        except ValueError as err:
            raise ValueError(f"observation: the policy cannot act on the history it completes: {err}") from None
        self._history = history
        action = self._queue.popleft()
        self.latency.record(time.perf_counter() - start, inferred)
        return action
