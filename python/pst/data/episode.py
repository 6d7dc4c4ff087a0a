"""One recorded episode: the unit that datasets store and training windows are cut from."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pst.transforms.observation import Observation


@dataclass(frozen=True)
class Episode:
    """A world-frame trajectory of `T` steps.

    Attributes:
        obs: observations with leading shape `(T,)`; `obs[t]` is what the policy saw at step t.
        actions: `(T, D_a)` world-frame actions taken at each step.
        rewards: `(T,)` reward after each step.
        init: `(D_init,)` the initial object pose the episode was reset to.
        success: whether the task was solved by the end.
        meta: free-form per-episode facts (seed, expert parameters), JSON-serialisable.
    """

    obs: Observation
    actions: np.ndarray
    rewards: np.ndarray
    init: np.ndarray
    success: bool
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.actions)
