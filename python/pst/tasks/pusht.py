"""rust-pusht as a pipeline task: the paper's PushT (torus of starts around the central target).

Lengths are world px (the world is 1500 × 1500 px, the target its centre). Initial states are
the T's pose `(x, y, theta)`: its keypoint (area centroid) position and angle in radians,
exactly as `pst/RustPushT-v0`'s `reset(options={"block_pose": ...})` takes them. The keypoint
lies at distance `r` from the target: in-distribution `r` in [32, 180] px, out-of-distribution
`r` in [180, 534] px (the paper's appendix table), angle uniform in [0, 2π).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pst.data.dataset import Layout
from pst.data.episode import Episode
from pst.envs import pusht as _pusht
from pst.tasks.base import DEMO_TAIL, BatchEnv, Task
from pst.tasks.spec import PaperRecipe, QuickProfile, SpaceTemplate, TaskSpec
from pst.transforms.observation import Observation
from pst.transforms.point_clouds import BallMode, PointCloudSpace, PushTSensor
from pst.transforms.problem_space import ProblemSpace

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from pst.envs.splits import Split

# The env's numbers, which are the Rust crate's (pst.envs.pusht reads them from the extension).
TARGET = np.array(_pusht.TARGET)
"""The target, world px: the world's centre."""
ID_RADII = _pusht.ID_RADII
"""In-distribution keypoint distance from the target, px."""
OOD_RADII = _pusht.OOD_RADII
"""Out-of-distribution keypoint distance from the target, px."""
NO_TRUNCATION = 2**62
"""The vector env's horizon inside this task: the caller (collection, rollouts) decides when an
episode ends, so the env's own truncation, and the auto-reset after it, are out of reach."""


def _check_inits(inits: np.ndarray) -> np.ndarray:
    inits = np.asarray(inits, dtype=np.float64)
    if inits.ndim != 2 or inits.shape[1] != 3:
        raise ValueError(f"inits: expected T poses of shape (n, 3) = (x, y, theta), got {inits.shape}")
    if not np.isfinite(inits).all():
        raise ValueError("inits: contains non-finite values")
    return inits


def observation(obs: np.ndarray) -> Observation:
    """The structured observation of env observations `(..., 5)` = agent x, y, block x, y, θ.

    The agent is a point mass: its pose is `(x, y, 0)` (the angle carries nothing; problem
    spaces use the `translation` frame). Entities `(..., 1, 3)` the T's keypoint pose; targets
    `(..., 1, 2)` the target; no extras.
    """
    obs = np.asarray(obs, dtype=np.float64)
    if obs.shape[-1:] != (5,):
        raise ValueError(f"obs: expected env observations of shape (..., 5), got {obs.shape}")
    lead = obs.shape[:-1]
    ee = np.concatenate([obs[..., 0:2], np.zeros((*lead, 1))], axis=-1)
    return Observation(
        ee=ee,
        entities=obs[..., None, 2:5].copy(),
        targets=np.broadcast_to(TARGET, (*lead, 1, 2)).copy(),
        extras=np.zeros((*lead, 0)),
    )


class RustPushTTask(Task):
    """The `rust-pusht` task: the T must bring its keypoint to the target; final angle free."""

    name = "rust-pusht"
    layout = Layout(
        pose="SE2",
        entities=("block",),
        targets=("goal",),
        extras=(),
        actions=("x", "y"),
        init=("x", "y", "theta"),
        dt=0.1,
    )
    spec = TaskSpec(
        horizon=_pusht.HORIZON,
        n_demos=200,
        n_eval_id=100,
        n_eval_ood=400,
        default_lam=150.0,
        # The reward is minus the keypoint's distance to the target (px): 10% of the 20 px within
        # which the task counts as solved.
        margin=0.1 * _pusht.SUCCESS_DISTANCE,
        # The agent is a point mass: the frame is its position, the action its absolute position.
        space=SpaceTemplate(dim=2, frame="translation", action="absolute"),
        paper={
            "mlp": PaperRecipe(epochs=1200, batch_size=1024, seeds=8),
            "diffusion": PaperRecipe(epochs=5010, batch_size=256, seeds=5, policy={"chunk": 16, "attn_dropout": 0.01}),
        },
        quick={
            # 200 demonstrations are 11.4 k samples: 90 epochs are 4050 optimiser steps. P needs them
            # most: its ID reward went from -53 to -44 px (3 seeds) against 60 epochs, while T1's and
            # T2's had levelled off. One torch thread per training: a step of this MLP gains almost
            # nothing from a second thread (38.8 ms of CPU a step with one, 1.65-1.8 s an epoch of
            # wall with two, on an AVX2 EPYC), and a two-thread step stalls whenever anything else
            # takes a core (docs/BENCHMARKS.md, "Time to a trained policy"). Two at once: three (as
            # the DP's, so that the ninth does not train alone) made the whole job 857 s against
            # 803 s on a fresh clone on 2 idle AVX2 cores (three processes time-share two cores).
            "mlp": QuickProfile(epochs=90, batch_size=256, seeds=3, workers=2),
        },
    )

    observation = staticmethod(observation)

    def params(self) -> dict:
        return {
            **super().params(),
            "world_size": _pusht.WORLD_SIZE,
            "target": TARGET.tolist(),
            "id_radii": list(ID_RADII),
            "ood_radii": list(OOD_RADII),
            "success_distance": _pusht.SUCCESS_DISTANCE,
            "demo_tail": DEMO_TAIL,
        }

    def point_cloud_space(self, space: ProblemSpace, sensor: PushTSensor, ball: BallMode) -> PointCloudSpace:
        """`space` seen through the top-down sensor over the table (`PushTSensor`): the T's top
        face and the goal's outline as a cloud in place of the T's pose and the target."""
        return PointCloudSpace.of(space, sensor, ball)

    def sample_initial_states(self, split: Split, n: int, seed: int) -> np.ndarray:
        """`(n, 3)` T poses from the env's own sampler (keypoint on the split's torus, uniform
        angle, poses overlapping the agent's start resampled); the same seed gives the same poses."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n: expected an int >= 0, got {n!r}")
        return np.asarray(_pusht.sample_initial_poses(split, int(n), int(seed)), dtype=np.float64)

    def ood_distance(self, inits: np.ndarray) -> np.ndarray:
        """`(n,)` distance of each keypoint from the ID torus, in units of the OOD torus's width
        (354 px): 0 for r in [32, 180], `(r - 180) / 354` outside it (1 at the OOD outer radius
        534 px), and `(32 - r) / 354` inside the inner hole (never sampled by either split)."""
        r = np.linalg.norm(_check_inits(inits)[:, :2] - TARGET, axis=1)
        width = OOD_RADII[1] - OOD_RADII[0]
        return (np.maximum(r - ID_RADII[1], 0.0) + np.maximum(ID_RADII[0] - r, 0.0)) / width

    def object_position(self, inits: np.ndarray) -> np.ndarray:
        """`(n, 2)` the keypoint's position, px."""
        return _check_inits(inits)[:, :2].copy()

    def draw_id_region(self, ax: Axes) -> None:
        """The ID torus: red circles of radius 32 and 180 px around the target."""
        from matplotlib.patches import Circle

        for radius in ID_RADII:
            ax.add_patch(Circle(tuple(TARGET), radius, fill=False, edgecolor="red", linewidth=1.5))

    def collect_demos(self, n: int, seed: int) -> list[Episode]:
        """`n` expert episodes (`expert_episodes`) from `sample_initial_states("id", n, seed)`."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n: expected an int >= 1, got {n!r}")
        return self.expert_episodes(self.sample_initial_states("id", n, seed), seed)

    def expert_episodes(self, inits: np.ndarray, seed: int) -> list[Episode]:
        """One expert episode per T pose of `inits (n, 3)`, stepped together in one
        `RustPushTVec`, the expert seeded with `seed` (its per-env parameters vary).

        An episode ends `DEMO_TAIL` steps after its first success, or at the horizon; all are
        kept, `success` being whether the last step is within the success distance. Actions are
        the commanded absolute agent positions `(T, 2)`, px.
        """
        from tqdm import tqdm

        inits = _check_inits(inits)
        n = len(inits)
        if n < 1:
            raise ValueError("inits: expected at least one start, got none")
        env = _pusht.RustPushTVec(n, horizon=NO_TRUNCATION)
        expert = _pusht.PushTExpert(n, seed)
        obs, _ = env.reset(options={"block_pose": inits})
        observations, actions, rewards, successes = [obs], [], [], []
        end = np.full(n, self.spec.horizon)
        first = np.full(n, -1)
        try:
            with tqdm(total=self.spec.horizon, desc=f"{self.name} expert", unit="step", leave=False) as bar:
                for t in range(self.spec.horizon):
                    action = expert.act(obs)
                    obs, reward, _, _, info = env.step(action)
                    observations.append(obs)
                    actions.append(action)
                    rewards.append(reward)
                    successes.append(np.asarray(info["is_success"], dtype=bool))
                    newly = successes[-1] & (first < 0)
                    first[newly] = t
                    end[newly] = np.minimum(t + 1 + DEMO_TAIL, self.spec.horizon)
                    bar.update()
                    bar.set_postfix(success=f"{(first >= 0).mean():.0%}")
                    if (end <= t + 1).all():
                        break
        finally:
            env.close()
        # (N, T+1, ...) observations: obs[:, t] is what the expert saw before action t.
        structured = observation(np.stack(observations[:-1], axis=1))
        actions_, rewards_, successes_ = (np.stack(x, axis=1) for x in (actions, rewards, successes))
        return [
            Episode(
                obs=structured[i, : end[i]],
                actions=actions_[i, : end[i]],
                rewards=rewards_[i, : end[i]],
                init=inits[i],
                success=bool(successes_[i, end[i] - 1]),
                meta={"seed": int(seed), "index": i, "first_success_step": int(first[i])},
            )
            for i in range(n)
        ]

    def teleop_binding(self) -> _PushTTeleop:
        """The mouse is the agent: the window shows the whole world, the pointer's position is
        the absolute command."""
        return _PushTTeleop(self)

    def make_batch_env(self, inits: np.ndarray) -> BatchEnv:
        """`RustPushTVec` behind the `BatchEnv` protocol: structured observations, env i reset to
        `inits[i]`, no truncation or auto-reset (the rollout decides the episode's length)."""
        inits = _check_inits(inits)
        return _PushTBatchEnv(_pusht.RustPushTVec(len(inits), horizon=NO_TRUNCATION), inits)


class _PushTBatchEnv:
    def __init__(self, env, inits: np.ndarray) -> None:
        self.num_envs = len(inits)
        self._inits = inits
        self._env = env

    def reset(self) -> Observation:
        obs, _ = self._env.reset(options={"block_pose": self._inits})
        return observation(obs)

    def step(self, actions: np.ndarray) -> tuple[Observation, np.ndarray, dict[str, np.ndarray]]:
        obs, reward, _, _, info = self._env.step(actions)
        return (
            observation(obs),
            np.asarray(reward, dtype=np.float64),
            {
                "distance": np.asarray(info["distance"], dtype=np.float64),
                "is_success": np.asarray(info["is_success"], dtype=bool),
                "initial_distance": np.asarray(info["initial_distance"], dtype=np.float64),
            },
        )

    def close(self) -> None:
        self._env.close()


def window_to_world(pos: tuple[float, float], window: int) -> np.ndarray:
    """`(2,)` world px of a window pixel `pos`; the window shows the whole square world, y down as in the env."""
    return np.asarray(pos, dtype=np.float64) * (_pusht.WORLD_SIZE / window)


class _PushTTeleop:
    """`pst teleop` on rust-pusht (pst.tasks.base.TeleopBinding)."""

    def __init__(self, task: RustPushTTask) -> None:
        self.task = task

    def make_env(self):
        import gymnasium

        return gymnasium.make("pst/RustPushT-v0", render_mode="rgb_array", horizon=self.task.spec.horizon)

    def reset_options(self, init: np.ndarray) -> dict:
        return {"block_pose": tuple(init)}

    def action(self, pos: tuple[float, float], window: int) -> np.ndarray:
        return window_to_world(pos, window)

    def observation(self, obs: np.ndarray) -> Observation:
        return observation(obs)
