"""pst's rust-pusht as a LeRobot env (``--env.type=pst``), started from pst's fixed evaluation sets.

`PstEnv` is the `EnvConfig` LeRobot's CLIs choose by ``--env.type=pst``; ``--env.split`` picks
pst's ID or OOD starts and ``--env.eval_seed`` the evaluation sets (`pst.eval.sets.make_eval_sets`
with the task's sizes, 100 ID and 400 OOD starts for rust-pusht, seed 1000 as in `train.py`). The
episode that `reset(seed=s)` starts is start `s mod n` of the split, so ``lerobot-eval --seed=0
--eval.n_episodes=N`` rolls out the split's first N starts, the same ones pst's own evaluation
scores. Episodes last the task's horizon (300 steps at 10 Hz); success is pst's, at the last step.

Observations are what pst exports to LeRobot (`pst.data.lerobot_features.feature_names`):
``agent_pos`` `(3,)` = ``ee.x, ee.y, ee.theta`` (the point-mass agent's θ is 0) becomes
``observation.state``, ``environment_state`` `(5,)` = ``block.x, block.y, block.theta, goal.x,
goal.y`` becomes ``observation.environment_state``; the action `(2,)` is the commanded absolute
agent position, px.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, get_args

import gymnasium as gym
import numpy as np
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE
from pst.data.lerobot_features import feature_names, features
from pst.envs.pusht import RustPushTEnv
from pst.envs.splits import Split, check_split
from pst.eval.sets import EVAL_SEED, make_eval_sets
from pst.tasks import get_task

PstTask = Literal["rust-pusht"]
"""The pst tasks the plugin serves."""
GYM_NAMESPACE = "lerobot_env_pst"
_PUSHT = get_task("rust-pusht")
_STATE_NAMES, _ENV_STATE_NAMES = feature_names(_PUSHT.problem_space("P", None, 1, 1))


def _check_task(task: Any) -> PstTask:
    if task not in get_args(PstTask):
        raise ValueError(f"task: expected one of {get_args(PstTask)}, got {task!r}")
    return task


class PstPushTEnv(gym.Env):
    """rust-pusht with dict observations in LeRobot's form, reset to pst's fixed starts.

    Args:
        split: `id` or `ood`: which of pst's evaluation sets the starts come from.
        eval_seed: the seed of pst's evaluation sets.
        render_mode: None or `rgb_array` (512 × 512 frames, `pst.envs.render`).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, split: Split = "ood", eval_seed: int = EVAL_SEED, render_mode: str | None = None):
        self.task = _PUSHT.name
        """The task's name, and `task_description` a sentence: what LeRobot hands language-conditioned policies."""
        self.task_description = "Push the T block so that its keypoint lies on the target."
        sets = make_eval_sets(_PUSHT, _PUSHT.spec.n_eval_id, _PUSHT.spec.n_eval_ood, eval_seed)
        self.starts = sets.id if check_split(split) == "id" else sets.ood
        """`(n, 3)` the split's T poses, in pst's order."""
        self.start_index = -1
        """The row of `starts` the current episode began from."""
        self._space = _PUSHT.problem_space("P", None, 1, 1)
        self._env = RustPushTEnv(render_mode=render_mode, horizon=_PUSHT.spec.horizon)
        self.render_mode = render_mode
        state, env_state = features(self._space, _PUSHT.observation(np.zeros(5)))
        self.observation_space = gym.spaces.Dict(
            {
                "agent_pos": gym.spaces.Box(-np.inf, np.inf, state.shape, np.float64),
                "environment_state": gym.spaces.Box(-np.inf, np.inf, env_state.shape, np.float64),
            }
        )
        self.action_space = self._env.action_space

    def _observation(self, raw: np.ndarray) -> dict[str, np.ndarray]:
        state, env_state = features(self._space, _PUSHT.observation(raw))
        return {"agent_pos": state, "environment_state": env_state}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        # Without a seed (LeRobot's autoreset of a finished sub-env) the next start follows.
        self.start_index = (self.start_index + 1 if seed is None else int(seed)) % len(self.starts)
        raw, info = self._env.reset(options={"block_pose": self.starts[self.start_index]})
        return self._observation(raw), {**info, "start_index": self.start_index}

    def step(self, action):
        raw, reward, terminated, truncated, info = self._env.step(np.asarray(action, dtype=np.float64))
        return self._observation(raw), reward, terminated, truncated, {**info, "start_index": self.start_index}

    def render(self):
        return self._env.render()

    def close(self):
        self._env.close()


gym.register(id=f"{GYM_NAMESPACE}/rust-pusht", entry_point=f"{__name__}:PstPushTEnv")


@EnvConfig.register_subclass("pst")
@dataclass
class PstEnv(EnvConfig):
    """pst's task in LeRobot (``--env.type=pst``).

    Attributes:
        task: the pst task (`--env` of train.py); rust-pusht.
        split: `id` or `ood`: pst's in- or out-of-distribution starts.
        eval_seed: the seed of pst's evaluation sets (train.py's `--eval-seed`).
        episode_length: steps per episode, the task's horizon.
        render_mode: what `render` returns; lerobot-eval writes videos of its first episodes.
    """

    task: str | None = _PUSHT.name
    fps: int = round(1.0 / _PUSHT.layout.dt)
    split: str = "ood"
    eval_seed: int = EVAL_SEED
    episode_length: int = _PUSHT.spec.horizon
    render_mode: str = "rgb_array"
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(len(_PUSHT.layout.actions),)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(len(_STATE_NAMES),)),
            "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(len(_ENV_STATE_NAMES),)),
        }
    )
    features_map: dict[str, str] = field(
        default_factory=lambda: {ACTION: ACTION, "agent_pos": OBS_STATE, "environment_state": OBS_ENV_STATE}
    )

    def __post_init__(self) -> None:
        _check_task(self.task)
        check_split(self.split)

    @property
    def package_name(self) -> str:
        return GYM_NAMESPACE

    @property
    def gym_kwargs(self) -> dict:
        return {
            "split": self.split,
            "eval_seed": self.eval_seed,
            "render_mode": self.render_mode,
            "max_episode_steps": self.episode_length,
        }


__all__ = ["PstEnv", "PstPushTEnv", "PstTask"]
