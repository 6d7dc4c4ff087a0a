"""Training windows cut from world-frame episodes, then mapped into a problem space once.

Sample `(e, t)` for every step `t` of every episode `e`: the observation history
`obs[t - T_X + 1 .. t]` and the action chunk `actions[t - T_X + 1 .. t - T_X + T_A]`. As in
Chi et al.'s Diffusion Policy, the chunk starts with the oldest observation step, so action
token k and observation token k share a time and their causal attention mask means "no
peeking at the future"; the actions executed from step t on are chunk entries
`T_X - 1 .. T_X - 2 + n_action_steps`. With `T_X = 1` (the MLP) the chunk simply starts at t.

Near the episode edges the window is padded as Chi et al. pad it: steps before the start
repeat the first observation and action, steps after the end repeat the last action (the
demonstrator "stays"). Unlike Chi et al.'s sampler, which drops the last steps of an episode
whose chunk would run more than `n_action_steps - 1` past its end, every step is a sample here,
so one rule serves every policy and the end of a demonstration (holding still) is learnt too.

The problem space is applied to the whole dataset in one batched call each for inputs and
targets, so its cost is paid once per training run rather than per batch.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pst.data.episode import Episode
from pst.transforms.observation import Observation

if TYPE_CHECKING:
    from pst.transforms.problem_space import ProblemSpace


@dataclass(frozen=True)
class WindowIndex:
    """Where each sample's window reads from, in the episodes concatenated along time.

    Attributes:
        obs: `(N, T_X)` rows of the observation history, oldest first.
        actions: `(N, T_A)` rows of the action chunk, from step `t - T_X + 1` on.
        episode: `(N,)` episode of each sample.
        step: `(N,)` its current step `t` within the episode.
    """

    obs: np.ndarray
    actions: np.ndarray
    episode: np.ndarray
    step: np.ndarray


@dataclass(frozen=True)
class WindowDataset:
    """The network's training data in a problem space.

    Attributes:
        x: `(N, D_in)` inputs, `space.transform_obs` of each observation history.
        y: `(N, T_A, D_out)` targets, `space.transform_actions` of each action chunk.
        episode: `(N,)` episode of each sample; step: `(N,)` its current step.
        feature_names: `(D_in,)` names of the input features, as the space gives them.
        transform_s: wall time of the problem-space calls, in seconds.
    """

    x: np.ndarray
    y: np.ndarray
    episode: np.ndarray
    step: np.ndarray
    feature_names: tuple[str, ...]
    transform_s: float

    def __len__(self) -> int:
        return len(self.x)


def window_index(lengths: Sequence[int], history: int, chunk: int) -> WindowIndex:
    """Window rows for episodes of the given lengths, laid end to end along time."""
    if history < 1 or chunk < 1:
        raise ValueError(f"history, chunk: expected >= 1, got {history}, {chunk}")
    steps = np.asarray(lengths, dtype=np.int64)
    if steps.ndim != 1 or len(steps) == 0 or np.any(steps < 1):
        raise ValueError(f"lengths: expected a non-empty (E,) array of lengths >= 1, got {steps.tolist()}")
    episode = np.repeat(np.arange(len(steps)), steps)
    starts = np.concatenate([[0], np.cumsum(steps)[:-1]])
    step = np.arange(len(episode)) - starts[episode]
    last = (steps - 1)[episode][:, None]
    obs = starts[episode][:, None] + np.clip(step[:, None] + np.arange(1 - history, 1)[None, :], 0, last)
    actions = starts[episode][:, None] + np.clip(
        step[:, None] + np.arange(1 - history, chunk + 1 - history)[None, :], 0, last
    )
    return WindowIndex(obs=obs, actions=actions, episode=episode, step=step)


def gather_windows(
    episodes: Sequence[Episode], history: int, chunk: int
) -> tuple[Observation, np.ndarray, WindowIndex]:
    """World-frame windows of every step of every episode.

    Returns:
        obs: an `Observation` with leading shape `(N, T_X)`.
        actions: `(N, T_A, D_a)` world-frame action chunks.
        index: where each window came from.
    """
    if len(episodes) == 0:
        raise ValueError("episodes: expected at least one episode")
    for i, ep in enumerate(episodes):
        if ep.obs.ee.shape[0] != len(ep):
            raise ValueError(f"episodes[{i}]: obs has {ep.obs.ee.shape[0]} steps, actions {len(ep)}")
    try:
        flat = Observation.concatenate([ep.obs for ep in episodes])
        actions = np.concatenate([ep.actions for ep in episodes])
    except ValueError as err:
        raise ValueError(f"episodes: observation or action shapes differ between episodes ({err})") from None
    index = window_index([len(ep) for ep in episodes], history, chunk)
    return flat[index.obs], actions[index.actions], index


def make_dataset(episodes: Sequence[Episode], space: ProblemSpace) -> WindowDataset:
    """Windows of every step, `space.history` observations and `space.chunk` actions long,
    mapped into `space`."""
    chunk = int(space.chunk)
    obs, actions, index = gather_windows(episodes, int(space.history), chunk)
    t0 = time.perf_counter()
    x = np.asarray(space.transform_obs(obs))
    y = np.asarray(space.transform_actions(obs, actions))
    transform_s = time.perf_counter() - t0
    n = len(index.step)
    if x.ndim != 2 or x.shape[0] != n:
        raise ValueError(f"space: transform_obs returned {x.shape}, expected ({n}, D_in)")
    if y.ndim != 3 or y.shape[:2] != (n, chunk):
        raise ValueError(f"space: transform_actions returned {y.shape}, expected ({n}, {chunk}, D_out)")
    names = tuple(space.feature_names)
    if len(names) != x.shape[1]:
        raise ValueError(f"space: {len(names)} feature_names for {x.shape[1]} input features")
    return WindowDataset(x=x, y=y, episode=index.episode, step=index.step, feature_names=names, transform_s=transform_s)
