"""pst's structured observation inside LeRobot's two flat state features, found by column name.

A LeRobotDataset written by `pst export lerobot` (pst.data.lerobot) keeps a world-frame
observation in two vectors whose columns info.json names: ``observation.state`` = the EE pose
then the extras (``ee.x, ee.y, ee.theta, gripper``; SE(3): ``ee.x, ee.y, ee.z, ee.qw, ee.qx,
ee.qy, ee.qz``) and ``observation.environment_state`` = each entity's pose then each target's
point (``block.x, block.y, block.theta, goal.x, goal.y``). `FeatureColumns` finds a problem
space's EE pose, entities, targets and extras among such columns by these names, in whatever
order a dataset lists them, and `observation` cuts a batch of the two vectors into an
`Observation`; `features` writes an `Observation` back in pst's order (what pst's LeRobot env
plugin, integrations/lerobot_env_pst, returns from its envs).

Plain numpy, no LeRobot: the LeRobot processor steps of the plugin call these.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pst.data.dataset import _POINT_FIELDS, _POSE_FIELDS, Pose
from pst.transforms.observation import Observation
from pst.transforms.problem_space import ProblemSpace


def _pose_group(space: ProblemSpace) -> Pose:
    return "SE2" if space.dim == 2 else "SE3"


def feature_names(space: ProblemSpace) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The column names of ``observation.state`` and ``observation.environment_state`` in pst's
    order (the order `pst export lerobot` writes and `features` returns) for `space`'s names."""
    pose, point = _POSE_FIELDS[_pose_group(space)], _POINT_FIELDS[_pose_group(space)]
    state = tuple(f"ee.{f}" for f in pose) + space.extra_names
    env = tuple(f"{n}.{f}" for n in space.entity_names for f in pose)
    env += tuple(f"{n}.{f}" for n in space.target_names for f in point)
    return state, env


@dataclass(frozen=True)
class FeatureColumns:
    """Where `space`'s observation lies in the two state features, by column name.

    Attributes:
        space: the problem space whose names (`entity_names`, `target_names`, `extra_names`)
            and `dim` say which columns to read.
        state_names: the names of ``observation.state``'s columns, as the dataset lists them.
        env_state_names: the names of ``observation.environment_state``'s columns (empty when
            the dataset has no such feature).
    """

    space: ProblemSpace
    state_names: tuple[str, ...]
    env_state_names: tuple[str, ...]

    def __post_init__(self) -> None:
        for name in ("state_names", "env_state_names"):
            names = getattr(self, name)
            if not isinstance(names, tuple) or not all(isinstance(n, str) for n in names):
                raise ValueError(f"{name}: expected a tuple of str, got {names!r}")
            if len(set(names)) != len(names):
                raise ValueError(f"{name}: a column name is used twice in {list(names)}")
        both = self.state_names + self.env_state_names
        if len(set(both)) != len(both):
            raise ValueError(f"state_names, env_state_names: a column is named in both ({list(both)})")
        missing = [n for n in sum(feature_names(self.space), ()) if n not in both]
        if missing:
            raise ValueError(
                f"state_names, env_state_names: no column named {missing} among {list(both)} "
                "(pst reads the EE pose as ee.<field>, each entity and target as <name>.<field>)"
            )

    @property
    def index(self) -> np.ndarray:
        """`(S + V,)` int: for each name of `feature_names(space)` (state, then environment state),
        its column in the two features concatenated (state first)."""
        both = self.state_names + self.env_state_names
        return np.array([both.index(n) for n in sum(feature_names(self.space), ())], dtype=np.intp)

    def observation(self, state: np.ndarray, env_state: np.ndarray | None) -> Observation:
        """The `Observation` with leading shape `L` of ``observation.state`` `(*L, len(state_names))`
        and ``observation.environment_state`` `(*L, len(env_state_names))` (None when there are no
        environment-state columns). float64; ValueError on a wrong width."""
        state = np.asarray(state, dtype=np.float64)
        if state.ndim < 1 or state.shape[-1] != len(self.state_names):
            raise ValueError(f"state: expected shape (..., {len(self.state_names)}), got {state.shape}")
        if env_state is None:
            env_state = np.zeros((*state.shape[:-1], 0))
        env_state = np.asarray(env_state, dtype=np.float64)
        if env_state.shape != (*state.shape[:-1], len(self.env_state_names)):
            raise ValueError(
                f"env_state: expected shape {(*state.shape[:-1], len(self.env_state_names))}, got {env_state.shape}"
            )
        ordered = np.concatenate([state, env_state], axis=-1)[..., self.index]
        return _split(self.space, ordered)


def _split(space: ProblemSpace, ordered: np.ndarray) -> Observation:
    """`Observation` of `(*L, n)` values in `feature_names(space)`'s order (state, then environment state)."""
    lead = ordered.shape[:-1]
    P, Q = space.pose_dim, space.dim
    K, F, E = len(space.entity_names), len(space.target_names), len(space.extra_names)
    ee, extras = ordered[..., :P], ordered[..., P : P + E]
    env = ordered[..., P + E :]
    return Observation(
        ee=ee.copy(),
        entities=env[..., : K * P].reshape(*lead, K, P),
        targets=env[..., K * P :].reshape(*lead, F, Q),
        extras=extras.copy(),
    )


def features(space: ProblemSpace, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
    """``observation.state`` `(*L, P + E)` and ``observation.environment_state`` `(*L, K·P + F·Q)`
    of an `Observation` with leading shape `L`, columns in `feature_names(space)`'s order."""
    ee = np.asarray(obs.ee, dtype=np.float64)
    lead = ee.shape[:-1]
    state = np.concatenate([ee, np.asarray(obs.extras, dtype=np.float64)], axis=-1)
    env = np.concatenate(
        [
            np.asarray(obs.entities, dtype=np.float64).reshape(*lead, -1),
            np.asarray(obs.targets, np.float64).reshape(*lead, -1),
        ],
        axis=-1,
    )
    return state, env


__all__ = ["FeatureColumns", "feature_names", "features"]
