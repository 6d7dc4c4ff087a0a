"""Window and chunk indexing end to end: a policy that outputs the training target of its
window, rolled out through the `Agent` and `rollout`, executes the demonstration's own actions
step for step (the chunk starts at the oldest observation step; execution at the current one)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from pst.data.episode import Episode
from pst.data.windows import make_dataset
from pst.eval.rollout import rollout
from pst.policies import Normalizer, PolicyNetwork
from pst.train import Agent
from pst.transforms.observation import Observation
from pst.transforms.problem_space import ProblemSpace


def hand_made_episode(length: int) -> Episode:
    """An EE walking a bent path, a block it never touches; the action is the next EE position."""
    t = np.arange(length, dtype=np.float64)
    ee = np.stack([100 + 7 * t, 200 + 0.5 * t**2, np.zeros(length)], axis=-1)
    block = np.tile([[[300.0, 250.0, 0.3]]], (length, 1, 1))
    goal = np.tile([[[256.0, 256.0]]], (length, 1, 1))
    actions = np.concatenate([ee[1:, :2], ee[-1:, :2] + [7.0, 0.0]], axis=0)
    return Episode(Observation(ee, block, goal, np.zeros((length, 0))), actions, np.zeros(length), block[0, 0], True)


class OraclePolicy(PolicyNetwork):
    """Answers each input row with the training target of the window that has that input."""

    def __init__(self, x: np.ndarray, y: np.ndarray, history: int, chunk: int):
        super().__init__(x.shape[1], y.shape[2], history, chunk)
        self.table = {row.tobytes(): target for row, target in zip(x.astype(np.float32), y.astype(np.float32))}

    def forward(self, batch):  # pragma: no cover - never trained
        raise NotImplementedError

    def predict_action_chunk(self, x, *, generator=None):
        return torch.from_numpy(np.stack([self.table[row.tobytes()] for row in x.numpy()]))

    def make_optimizer(self):  # pragma: no cover - never trained
        raise NotImplementedError


class ReplayEnv:
    """Plays the episode's observations back, one per step, and records the actions it gets."""

    def __init__(self, episode: Episode):
        self.episode, self.t, self.received = episode, 0, []
        self.num_envs = 1

    def _obs(self) -> Observation:
        o = self.episode.obs
        return Observation(
            o.ee[self.t][None], o.entities[self.t][None], o.targets[self.t][None], o.extras[self.t][None]
        )

    def reset(self) -> Observation:
        self.t = 0
        return self._obs()

    def step(self, actions):
        self.received.append(np.asarray(actions)[0].copy())
        self.t = min(self.t + 1, len(self.episode) - 1)
        info = {"distance": np.zeros(1), "is_success": np.zeros(1, bool)}
        return self._obs(), np.zeros(1), info

    def close(self) -> None:
        pass


@pytest.mark.parametrize("kind", ["P", "T1", "T2"])
@pytest.mark.parametrize("history, chunk, n_exec", [(2, 16, 8), (1, 1, 1), (3, 8, 4)])
def test_executed_actions_are_the_demonstrated_ones(kind, history, chunk, n_exec):
    episode = hand_made_episode(40)
    space = ProblemSpace(
        kind=kind,
        dim=2,
        frame="translation",
        action="absolute",
        entity_names=("block",),
        target_names=("goal",),
        lam=60.0 if kind == "T2" else None,
        history=history,
        chunk=chunk,
    )
    data = make_dataset([episode], space)
    identity_x = Normalizer(torch.ones(data.x.shape[1]), torch.zeros(data.x.shape[1]))
    identity_y = Normalizer(torch.ones(data.y.shape[2]), torch.zeros(data.y.shape[2]))
    agent = Agent(OraclePolicy(data.x, data.y, history, chunk), identity_x, identity_y, space, n_exec, device="cpu")
    env = ReplayEnv(episode)
    horizon = len(episode) - 1
    rollout(agent, env, horizon)
    np.testing.assert_allclose(np.array(env.received), episode.actions[:horizon], atol=1e-3)
