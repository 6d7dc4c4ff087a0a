"""Batched closed-loop rollouts: the whole evaluation set stepped at once, the policy queried
once per control step on the whole batch."""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from tqdm.auto import tqdm

from pst.tasks.base import BatchEnv
from pst.transforms.observation import Observation


class Policy(Protocol):
    """What a rollout needs from a policy acting in the world (`pst.train.Agent` is one; a
    `pst.policies.PolicyNetwork` alone is not: it works in normalised problem-space features)."""

    history: int
    """`T_X`: observations the policy reads per decision."""
    n_action_steps: int
    """`T_exec`: actions executed per decision before the policy is queried again."""

    def act(self, obs_history: Observation) -> np.ndarray:
        """World-frame actions `(B, >= T_exec, D_a)` for an observation history with leading
        shape `(B, T_X)`, oldest first."""


@dataclass(frozen=True)
class RolloutResult:
    """Per-episode outcome of one batched rollout of `N` episodes.

    Attributes:
        final_reward: `(N,)` reward of the last env step (not the best over the episode).
        final_distance: `(N,)` the task's distance to the goal after the last step.
        initial_distance: `(N,)` the same distance at the start.
        success: `(N,)` whether the task counts as solved after the last step.
        progress: `(N,)` `1 - final_distance / initial_distance`: 1 solved, 0 no progress,
            negative when the object ended farther from the goal than it started.
        seconds: wall time spent in `env` stepping and in `policy` inference (which includes
            the policy's problem-space transforms).
    """

    final_reward: np.ndarray
    final_distance: np.ndarray
    initial_distance: np.ndarray
    success: np.ndarray
    progress: np.ndarray
    seconds: dict[str, float] = field(default_factory=dict)


def _initial_distance(info: dict[str, np.ndarray]) -> np.ndarray:
    # Envs that know the distance at reset report it with every step; otherwise the distance
    # after the first step is the closest thing the BatchEnv protocol offers.
    return np.asarray(info.get("initial_distance", info["distance"]), dtype=np.float64).copy()


def rollout(policy: Policy, env: BatchEnv, horizon: int, *, progress: bool = False) -> RolloutResult:
    """Run every env of `env` for `horizon` steps under `policy`.

    The policy sees the last `policy.history` observations; at the start the history is padded
    by repeating the first observation (as in training windows at an episode's start). Each
    query returns a chunk from which the first `policy.n_action_steps` actions are executed, fewer
    when the horizon ends inside the chunk. `progress` shows a tqdm bar over env steps.
    """
    if horizon < 1:
        raise ValueError(f"horizon: need at least 1 step, got {horizon}")
    t_x, t_exec = int(policy.history), int(policy.n_action_steps)
    if t_x < 1 or t_exec < 1:
        raise ValueError(f"policy: history and n_action_steps must be >= 1, got {t_x}, {t_exec}")
    n = env.num_envs
    seconds = {"env": 0.0, "policy": 0.0}

    t0 = time.perf_counter()
    obs = env.reset()
    seconds["env"] += time.perf_counter() - t0
    past: deque[Observation] = deque([obs] * t_x, maxlen=t_x)

    reward = distance = success = initial = None
    step = 0
    bar = tqdm(total=horizon, desc=f"rollout x{n}", unit="step", leave=False, disable=not progress, dynamic_ncols=True)
    while step < horizon:
        t0 = time.perf_counter()
        chunk = np.asarray(policy.act(Observation.stack(list(past), axis=1)))
        seconds["policy"] += time.perf_counter() - t0
        if chunk.ndim != 3 or chunk.shape[0] != n or chunk.shape[1] < t_exec:
            raise ValueError(f"policy: act must return actions of shape (B={n}, T>={t_exec}, D_a), got {chunk.shape}")
        for action in chunk[:, : min(t_exec, horizon - step)].transpose(1, 0, 2):
            t0 = time.perf_counter()
            obs, reward, info = env.step(action)
            seconds["env"] += time.perf_counter() - t0
            if initial is None:
                initial = _initial_distance(info)
            past.append(obs)
            step += 1
            bar.update()
        distance, success = info["distance"], info["is_success"]
    bar.close()

    assert initial is not None  # the horizon is at least one step
    final_distance = np.asarray(distance, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        gained = np.where(initial > 0, 1.0 - final_distance / initial, 0.0)
    return RolloutResult(
        final_reward=np.asarray(reward, dtype=np.float64),
        final_distance=final_distance,
        initial_distance=initial,
        success=np.asarray(success, dtype=bool),
        progress=gained,
        seconds=seconds,
    )
