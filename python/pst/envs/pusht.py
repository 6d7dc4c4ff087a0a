"""The paper's PushT as gymnasium envs, stepped in Rust (crates/pst-pusht-sim).

Lengths in px, y growing downwards (Chi et al.'s convention), world `[0, 1500]²`, target at
its centre. Observation float64 `(5,)`: `agent_x, agent_y, keypoint_x, keypoint_y, theta`,
the keypoint being the T's area centroid and `theta` in (-π, π]. Action float64 `(2,)`: the
commanded agent position (`action_mode="absolute"`) or an offset from the agent's position
(`"delta"`); commands outside the walls are clamped. Reward: minus the keypoint's distance to
the target, px. Episodes last `horizon` steps (truncation); success does not end them, since
the paper scores the final reward. See docs/PUSHT.md.
"""

from __future__ import annotations

from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pst import _native
from pst.envs.render import draw_frame
from pst.envs.splits import Split, check_split

ActionMode = Literal["absolute", "delta"]

# The task's numbers are the Rust crate's (pst-pusht-sim), read from the extension.
WORLD_SIZE: float = _native.PUSHT_WORLD_SIZE
"""Side of the square world, px; the walls lie just outside `[0, WORLD_SIZE]²`."""
TARGET: tuple[float, float] = _native.PUSHT_TARGET
"""The keypoint's target, the world centre, px."""
SUCCESS_DISTANCE: float = _native.PUSHT_SUCCESS_DISTANCE
"""An episode succeeds when the keypoint ends within this distance of the target, px."""
ID_RADII: tuple[float, float] = _native.PUSHT_ID_RADII
"""Keypoint radii from the target of the in-distribution starts (the paper's appendix), px."""
OOD_RADII: tuple[float, float] = _native.PUSHT_OOD_RADII
"""Keypoint radii from the target of the out-of-distribution starts, px."""
MAX_ENVS: int = _native.PUSHT_MAX_ENVS
"""The most envs one `RustPushTVec` holds (each is a rapier world of ~28 kB): a larger count
is refused with ValueError rather than left to exhaust memory."""
HORIZON = 300
"""Env steps per episode (10 Hz): the expert solves the farthest OOD starts in ~120."""

_OBS_LOW = np.array([0.0, 0.0, 0.0, 0.0, -np.pi])
_OBS_HIGH = np.array([WORLD_SIZE, WORLD_SIZE, WORLD_SIZE, WORLD_SIZE, np.pi])


def sample_initial_poses(split: Split, n: int, seed: int) -> np.ndarray:
    """`(n, 3)` keypoint poses `(x, y, theta)`: keypoint uniform in area on the split's torus
    around the target (ID radii [32, 180] px, OOD [180, 534] px), theta uniform, poses whose T
    would come within 5 px of the agent's start drawn again. Reproducible from `seed`, an
    integer in [0, 2**64)."""
    return _native.pusht_sample_poses(check_split(split), _integer("n", n, low=0), _seed(seed))


def _integer(name: str, value: Any, *, low: int = 1, high: int | None = None) -> int:
    """`value` as an int in [low, high]: Python and numpy integers, not bools, floats or strings
    (`RustPushTVec(1.5)` silently made one env, `RustPushTVec("3")` failed on a comparison)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name}: expected an integer, got {type(value).__name__} {value!r}")
    value = int(value)
    if value < low or (high is not None and value > high):
        bound = f"in [{low}, {high}]" if high is not None else f">= {low}"
        raise ValueError(f"{name}: expected an integer {bound}, got {value}")
    return value


def _seed(seed: Any, name: str = "seed") -> int:
    """A seed of the Rust side (a u64): an integer in [0, 2**64)."""
    return _integer(name, seed, low=0, high=2**64 - 1)


def _check_mode(action_mode: str) -> None:
    if action_mode not in ("absolute", "delta"):
        raise ValueError(f"action_mode: expected 'absolute' or 'delta', got {action_mode!r}")


def _action_space(action_mode: ActionMode) -> gym.spaces.Box:
    if action_mode == "absolute":
        return gym.spaces.Box(0.0, WORLD_SIZE, (2,), np.float64)
    return gym.spaces.Box(-WORLD_SIZE, WORLD_SIZE, (2,), np.float64)


def _observation_space() -> gym.spaces.Box:
    return gym.spaces.Box(_OBS_LOW, _OBS_HIGH, (5,), np.float64)


_OPTIONS = ("block_pose", "split")


def _check_options(options: dict[str, Any] | None) -> dict[str, Any]:
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise TypeError(f"options: expected a dict or None, got {type(options).__name__}")
    unknown = sorted(set(options) - set(_OPTIONS), key=str)
    if unknown:
        raise ValueError(f"options: unknown keys {unknown}; expected some of {list(_OPTIONS)}")
    return options


def _pose_option(options: dict[str, Any], n: int) -> np.ndarray | None:
    """`options["block_pose"]` as `(n, 3)` poses, or None when absent. The values are checked
    by the Rust reset (finite, the T inside the walls, clear of the agent), which refuses the
    whole batch before changing any env."""
    if options.get("block_pose") is None:
        return None
    try:
        pose = np.ascontiguousarray(options["block_pose"], dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"block_pose: expected numbers (x, y, theta), got {options['block_pose']!r} ({err})") from None
    if pose.shape not in ((3,), (n, 3)):
        raise ValueError(f"block_pose: expected shape (3,) or ({n}, 3), got {pose.shape}")
    return np.ascontiguousarray(np.broadcast_to(pose, (n, 3)))


def _split_option(options: dict[str, Any]) -> Split:
    return check_split(options.get("split", "id"))


class RustPushTEnv(gym.Env):
    """One PushT env (`gymnasium.make("pst/RustPushT-v0")`).

    `reset(seed=..., options={"block_pose": (x, y, theta)})` starts from an exact keypoint
    pose; without it reset draws an ID start, or an OOD one with `options={"split": "ood"}`.
    `info`: `distance` (px), `is_success` (distance <= 20 px), `initial_distance` (px).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, action_mode: ActionMode = "absolute", horizon: int = HORIZON):
        _check_mode(action_mode)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode: expected one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.action_mode = action_mode
        self.horizon = _integer("horizon", horizon)
        self.observation_space = _observation_space()
        self.action_space = _action_space(action_mode)
        self._batch = _native.PushTBatch(1, action_mode, 1)
        self._obs = np.zeros((1, 5))
        self._reward = np.zeros(1)
        self._t = 0
        self._initial_distance = 0.0
        self._window = None
        self._started = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        # Every option is checked before the seed or the world changes.
        options = _check_options(options)
        pose, split = _pose_option(options, 1), _split_option(options)
        seed = None if seed is None else _integer("seed", seed, low=0)
        if pose is not None:
            self._batch.reset(np.zeros(1, np.int64), pose)
        super().reset(seed=seed)
        if pose is None:
            pose = sample_initial_poses(split, 1, int(self.np_random.integers(2**63)))
            self._batch.reset(np.zeros(1, np.int64), pose)
        self._batch.observe(self._obs)
        self._started = True
        self._t = 0
        self._initial_distance = float(self._batch.initial_distance()[0])
        distance = self._initial_distance
        if self.render_mode == "human":
            self.render()
        return self._obs[0].copy(), self._info(distance)

    def step(self, action):
        if not self._started:
            raise gym.error.ResetNeeded("Cannot call env.step() before calling env.reset()")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(f"action: expected shape (2,), got {a.shape}")
        self._batch.step(a.reshape(1, 2), self._obs, self._reward)
        self._t += 1
        reward = float(self._reward[0])
        if self.render_mode == "human":
            self.render()
        return self._obs[0].copy(), reward, False, self._t >= self.horizon, self._info(-reward)

    def _info(self, distance: float) -> dict[str, Any]:
        return {
            "distance": distance,
            "is_success": distance <= SUCCESS_DISTANCE,
            "initial_distance": self._initial_distance,
        }

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() needs render_mode='rgb_array' or 'human'")
            return None
        frame = draw_frame(self._obs[0])
        if self.render_mode == "rgb_array":
            return frame
        import pygame

        if self._window is None:
            pygame.display.init()
            self._window = pygame.display.set_mode(frame.shape[1::-1])
            self._clock = pygame.time.Clock()
        pygame.event.pump()
        self._window.blit(pygame.surfarray.make_surface(frame.swapaxes(0, 1)), (0, 0))
        pygame.display.flip()
        self._clock.tick(self.metadata["render_fps"])
        return None

    def close(self):
        if self._window is not None:
            import pygame

            pygame.display.quit()
            self._window = None


class RustPushTVec(VectorEnv):
    """`num_envs` PushT envs whose whole batch steps in Rust in one call (GIL released).

    `reset(seed=s)` seeds env i with `s + i`; `options={"block_pose": (N, 3)}` (or `(3,)` for
    all) starts from exact poses, `{"split": "ood"}` draws OOD starts. Autoreset is gymnasium's
    NEXT_STEP mode: the step after an env's episode ends resets it (its action is ignored,
    reward 0, neither terminated nor truncated) with the options of the last `reset` (the same
    pose, or a new draw from the same split). `num_threads`: 1 steps in the calling thread,
    `None` uses all cores. Infos are arrays `(N,)`: `distance`, `is_success`, `initial_distance`.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int,
        action_mode: ActionMode = "absolute",
        horizon: int = HORIZON,
        num_threads: int | None = None,
    ):
        _check_mode(action_mode)
        self.num_envs = _integer("num_envs", num_envs, high=MAX_ENVS)
        self.action_mode = action_mode
        self.horizon = _integer("horizon", horizon)
        num_threads = None if num_threads is None else _integer("num_threads", num_threads)
        self.single_observation_space = _observation_space()
        self.single_action_space = _action_space(action_mode)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._batch = _native.PushTBatch(self.num_envs, action_mode, num_threads)
        self._obs = np.zeros((self.num_envs, 5))
        self._reward = np.zeros(self.num_envs)
        self._t = np.zeros(self.num_envs, np.int64)
        self._needs_reset = np.zeros(self.num_envs, bool)
        self._rngs = [np.random.default_rng(i) for i in range(self.num_envs)]
        self._poses: np.ndarray | None = None
        self._split: Split = "id"
        self._started = False

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        # Everything is checked, and the Rust reset (which refuses the whole batch before
        # changing any env) has succeeded, before the options are kept for later autoresets:
        # a refused reset leaves the env as it was.
        options = _check_options(options)
        rngs = self._rngs if seed is None else [np.random.default_rng(s) for s in self._seeds(seed)]
        poses, split = _pose_option(options, self.num_envs), _split_option(options)
        self._reset_envs(np.arange(self.num_envs), poses, split, rngs)
        self._rngs, self._poses, self._split = rngs, poses, split
        self._started = True
        self._batch.observe(self._obs)
        return self._obs.copy(), self._infos(np.linalg.norm(self._obs[:, 2:4] - 750.0, axis=1))

    def _seeds(self, seed: Any) -> list[int]:
        """One seed per env: `seed + i` for an integer (numpy's too), else a sequence of N."""
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            first = _integer("seed", seed, low=0)
            return [first + i for i in range(self.num_envs)]
        if isinstance(seed, (str, bytes)) or not hasattr(seed, "__len__"):
            raise TypeError(f"seed: expected an integer or a sequence of {self.num_envs} integers, got {seed!r}")
        if len(seed) != self.num_envs:
            raise ValueError(f"seed: expected an int or {self.num_envs} seeds, got {len(seed)}")
        return [_integer(f"seed[{i}]", s, low=0) for i, s in enumerate(seed)]

    def _reset_envs(
        self, indices: np.ndarray, poses: np.ndarray | None, split: Split, rngs: list[np.random.Generator]
    ) -> None:
        if poses is not None:
            chosen = poses[indices]
        else:
            chosen = np.concatenate([sample_initial_poses(split, 1, int(rngs[i].integers(2**63))) for i in indices])
        self._batch.reset(indices.astype(np.int64), np.ascontiguousarray(chosen))
        self._t[indices] = 0
        self._needs_reset[indices] = False

    def step(self, actions):
        if not self._started:
            raise gym.error.ResetNeeded("Cannot call env.step() before calling env.reset()")
        a = np.ascontiguousarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions: expected shape ({self.num_envs}, 2), got {a.shape}")
        restart = np.flatnonzero(self._needs_reset)
        self._batch.step(a, self._obs, self._reward)
        self._t += 1
        distance = -self._reward
        truncated = self._t >= self.horizon
        reward = self._reward.copy()
        if restart.size:
            self._reset_envs(restart, self._poses, self._split, self._rngs)
            self._batch.observe(self._obs)
            reward[restart] = 0.0
            truncated[restart] = False
            distance[restart] = np.linalg.norm(self._obs[restart, 2:4] - 750.0, axis=1)
        self._needs_reset |= truncated
        return self._obs.copy(), reward, np.zeros(self.num_envs, bool), truncated, self._infos(distance)

    def _infos(self, distance: np.ndarray) -> dict[str, Any]:
        return {
            "distance": distance,
            "is_success": distance <= SUCCESS_DISTANCE,
            "initial_distance": self._batch.initial_distance(),
        }


class PushTExpert:
    """The seeded scripted expert (Rust, batched): `act(obs (N, 5)) -> (N, 2)` absolute
    commands, a pure function of the observation and env i's parameters drawn from
    `(seed, i)` (lead, gains, standoff, stop distance, noise level)."""

    def __init__(self, num_envs: int, seed: int):
        self.num_envs = _integer("num_envs", num_envs)
        self._expert = _native.PushTExpert(self.num_envs, _seed(seed))

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = np.ascontiguousarray(obs, dtype=np.float64)
        if o.shape != (self.num_envs, 5):
            raise ValueError(f"obs: expected shape ({self.num_envs}, 5), got {o.shape}")
        return self._expert.act(o)
