"""Point-cloud observations in the problem spaces: P, T1 and T2 acting on every point.

A cloud is `(..., N, C)` float64: per slot its coordinates (2 in SE(2)), its class channels, and
its mask (1: a point, 0: an empty slot, all zeros). `cloud_to_space` (Rust, one call per batch)
maps clouds into a space: P keeps the world frame; T1 measures every point in the EE frame; T2
then brings the cloud to the λ-ball, by `project` (every point beyond λ onto the sphere, as T2
does to entity positions) or `crop` (those points dropped; the kept ones packed to the front,
empty slots after them, so the cloud keeps its fixed size and the result depends on the input
alone).

`PushTSensor` is the top-down depth sensor over rust-pusht's table (crates/pst-pusht-sim,
`sensor`): N slots of `x, y, class, mask` from the T's visible top face and the goal's outline
(the circle of the success distance around the target), with the sensor's noise and dropout.
A cloud is drawn from a seed mixed with the bits of the scene (EE, T and goal), so it is a
function of the structured observation: datasets store the state and regenerate the cloud
exactly (docs/POINT_CLOUDS.md says why).

`PointCloudSpace` is a `ProblemSpace` whose input is the EE's proprioception (as the space
gives it) followed by the cloud in the space: the entities' poses are no input; the policy must
find the T in the cloud. Its actions are the base space's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any, Literal, get_args

import numpy as np

from pst import _native
from pst.transforms.locality import EEDistances, Recorded
from pst.transforms.observation import Observation
from pst.transforms.problem_space import ColumnPool, ProblemSpace, _check_array

BallMode = Literal["project", "crop"]
"""How T2 brings a cloud to the λ-ball: points beyond λ onto the sphere, or dropped."""
CLOUD_CHANNELS: int = _native.PUSHT_CLOUD_CHANNELS
"""Values per slot of a PushT sensor cloud: `x, y, class, mask`."""
CLASS_T: float = _native.PUSHT_CLASS_T
"""The class channel of the T's points."""
CLASS_GOAL: float = _native.PUSHT_CLASS_GOAL
"""The class channel of the goal outline's points."""
CHANNEL_NAMES = ("x", "y", "cls", "mask")
REALISTIC_NOISE = 2.0
"""The default sensor noise, px (std per coordinate): a depth camera of ~640 px across the
1.5 m of a table at 1 px = 1 mm sees ~2.3 mm per pixel, and its lateral error is about a pixel."""
HIGH_NOISE = 8.0
"""The noise sweep's high level, px: four times the realistic one."""
REALISTIC_DROPOUT = 0.05
"""The default share of lost points (holes of a depth image)."""


def cloud_to_space(
    cloud: Any, frame: Any | None = None, lam: float | None = None, mode: BallMode = "project", dim: int = 2
) -> np.ndarray:
    """Clouds `(B, N, C)` mapped into a problem space (see the module docstring): measured in
    `frame` `(B, 3|7)` (None: the world frame, P), then, with `lam`, projected onto or cropped to
    the λ-ball (`mode`). Empty slots come out all zeros. Bad input (NaN, a mask other than 0/1,
    N = 0, wrong shapes, λ <= 0) raises ValueError naming the argument and the first bad slot."""
    if mode not in get_args(BallMode):
        raise ValueError(f"mode: expected one of {get_args(BallMode)}, got {mode!r}")
    return _native.cloud_to_space(cloud, frame, None if lam is None else float(lam), mode, dim)


def _check_real(name: str, value: Any, low: float, high: float, *, closed_high: bool) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name}: expected a real number, got {type(value).__name__} {value!r}")
    v = float(value)
    inside = low <= v <= high if closed_high else low <= v < high
    if not (math.isfinite(v) and inside):
        raise ValueError(f"{name}: expected a value in [{low}, {high}{']' if closed_high else ')'}, got {value!r}")
    return v


@dataclass(frozen=True)
class PushTSensor:
    """The top-down sensor over rust-pusht's table (crates/pst-pusht-sim, `sensor`).

    Attributes:
        n_points: slots per cloud (>= 1); the last `round(goal_fraction * n_points)` sample the
            goal's outline, the others the T.
        goal_fraction: share of the slots on the goal's outline.
        noise: standard deviation of the Gaussian noise on each coordinate, px.
        dropout: probability that a point is lost (its slot empty).
        seed: mixed with the scene's bits into each cloud's seed.
    """

    n_points: int = 64
    goal_fraction: float = 0.25
    noise: float = REALISTIC_NOISE
    dropout: float = REALISTIC_DROPOUT
    seed: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.n_points, bool) or not isinstance(self.n_points, (int, np.integer)) or self.n_points < 1:
            raise ValueError(f"n_points: expected an int >= 1 points per cloud, got {self.n_points!r}")
        _check_real("goal_fraction", self.goal_fraction, 0.0, 1.0, closed_high=True)
        _check_real("noise", self.noise, 0.0, math.inf, closed_high=False)
        _check_real("dropout", self.dropout, 0.0, 1.0, closed_high=False)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or not 0 <= self.seed < 2**64:
            raise ValueError(f"seed: expected an int in [0, 2**64), got {self.seed!r}")

    def clouds(self, ee: Any, blocks: Any, targets: Any) -> np.ndarray:
        """`(B, n_points, 4)` world-frame clouds of the scenes `ee (B, 3)`, `blocks (B, 3)` (the T's
        keypoint pose) and `targets (B, 2)`; the EE only enters the seed (it is not seen)."""
        ee = _check_array("ee", ee, (None, 3), "(B, 3)")
        b = ee.shape[0]
        blocks = _check_array("blocks", blocks, (b, 3), f"(B={b}, 3)")
        targets = _check_array("targets", targets, (b, 2), f"(B={b}, 2)")
        seeds = _native.pusht_row_seeds(np.ascontiguousarray(np.concatenate([ee, blocks, targets], axis=1)), self.seed)
        return _native.pusht_sensor_clouds(
            blocks,
            targets,
            seeds,
            int(self.n_points),
            float(self.goal_fraction),
            float(self.noise),
            float(self.dropout),
        )


@dataclass(frozen=True)
class PointCloudSpace(ProblemSpace):
    """A problem space whose input is proprioception and a point cloud (see the module docstring).

    The base fields are `ProblemSpace`'s (one entity, the T, and one target, the goal, whose
    poses the sensor sees). Added:

    Attributes:
        n_points, goal_fraction, noise, dropout, sensor_seed: the `PushTSensor`.
        ball: T2's way to the λ-ball, `project` or `crop` (ignored by P and T1).

    Per history step the input holds the proprioception of the base space (the EE's features,
    none under T1/T2 with one step, and the extras), then `n_points` slots of `x, y, cls, mask`.
    """

    n_points: int = 64
    goal_fraction: float = 0.25
    noise: float = 0.0
    dropout: float = 0.0
    sensor_seed: int = 0
    ball: BallMode = "project"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.dim != 2 or len(self.entity_names) != 1 or len(self.target_names) != 1:
            raise ValueError(
                "entity_names, target_names: the PushT sensor sees one T and one goal in SE(2), got "
                f"dim={self.dim}, {len(self.entity_names)} entities, {len(self.target_names)} targets"
            )
        if self.ball not in get_args(BallMode):
            raise ValueError(f"ball: expected one of {get_args(BallMode)}, got {self.ball!r}")
        _ = self.sensor  # checks the sensor's fields

    @property
    def sensor(self) -> PushTSensor:
        """The sensor this space's clouds come from."""
        return PushTSensor(self.n_points, self.goal_fraction, self.noise, self.dropout, self.sensor_seed)

    @property
    def proprio_space(self) -> ProblemSpace:
        """The base space without entities and targets: what it gives of the EE and the extras."""
        base = {f.name: getattr(self, f.name) for f in fields(ProblemSpace)}
        return ProblemSpace(**{**base, "entity_names": (), "target_names": ()})

    @property
    def proprio_dim(self) -> int:
        """Proprioceptive features per history step, before the cloud."""
        return self.proprio_space.step_dim

    def _step_feature_names(self, suffix: str) -> list[str]:
        names = self.proprio_space._step_feature_names(suffix)
        names += [f"cloud{suffix}[{i}].{c}" for i in range(self.n_points) for c in CHANNEL_NAMES]
        return names

    def input_pools(self) -> tuple[ColumnPool, ...]:
        """One normalisation for each coordinate over every slot and step, from the points alone
        (empty slots left out), so that every point meets the same map; class and mask columns
        kept as they are (the encoder reads the mask)."""
        step, p, c = self.step_dim, self.proprio_dim, CLOUD_CHANNELS
        base = np.array([t * step + p + i * c for t in range(self.history) for i in range(self.n_points)])
        mask = tuple(int(j) for j in base + 3)
        return (
            ColumnPool(tuple(int(j) for j in base), weights=mask),
            ColumnPool(tuple(int(j) for j in base + 1), weights=mask),
            ColumnPool(tuple(int(j) for j in base + 2), identity=True),
            ColumnPool(mask, identity=True),
        )

    def world_clouds(self, obs: Observation) -> np.ndarray:
        """`(B, T_X, N, 4)` world-frame sensor clouds of a history (each step's own scene)."""
        ee, ent, tgt, _ = self._check_obs(obs)
        b, t = ee.shape[:2]
        flat = self.sensor.clouds(ee.reshape(b * t, 3), ent[:, :, 0].reshape(b * t, 3), tgt[:, :, 0].reshape(b * t, 2))
        return flat.reshape(b, t, self.n_points, CLOUD_CHANNELS)

    def space_clouds(self, obs: Observation) -> np.ndarray:
        """`(B, T_X, N, 4)` the history's clouds in this space: every step's cloud measured in the
        current EE frame (T1, T2) and brought to the λ-ball (T2)."""
        ee, _, _, _ = self._check_obs(obs)
        world = self.world_clouds(obs)
        b, t = world.shape[:2]
        if self.kind == "P":
            return world
        frame = np.repeat(self._frame(ee[:, -1]), t, axis=0)
        lam = float(self.lam) if self.kind == "T2" and self.lam is not None else None
        flat = cloud_to_space(world.reshape(b * t, self.n_points, CLOUD_CHANNELS), frame, lam, self.ball)
        return flat.reshape(world.shape)

    def transform_obs(self, obs: Observation) -> np.ndarray:
        """The network input `(B, D_in)`: per history step the proprioception, then the cloud."""
        ee, ent, tgt, ext = self._check_obs(obs)
        b, t = ee.shape[:2]
        proprio = self.proprio_space.transform_obs(Observation(ee, ent[:, :, :0], tgt[:, :, :0], ext)).reshape(
            b, t, self.proprio_dim
        )
        clouds = self.space_clouds(obs).reshape(b, t, self.n_points * CLOUD_CHANNELS)
        return np.concatenate([proprio, clouds], axis=2).reshape(b, t * self.step_dim)

    @classmethod
    def of(cls, space: ProblemSpace, sensor: PushTSensor, ball: BallMode = "project") -> PointCloudSpace:
        """The cloud space of `space` (its kind, λ, sizes and names) seen through `sensor`."""
        base = {f.name: getattr(space, f.name) for f in fields(ProblemSpace)}
        return cls(
            **base,
            n_points=sensor.n_points,
            goal_fraction=sensor.goal_fraction,
            noise=sensor.noise,
            dropout=sensor.dropout,
            sensor_seed=sensor.seed,
            ball=ball,
        )


def cloud_distances(space: PointCloudSpace, episodes: Sequence[Recorded]) -> EEDistances:
    """How far from the EE a dataset's clouds reach, per class: `(steps, 2)` the distance of the
    farthest point of the T (`block points`) and of the goal's outline (`goal points`) at every
    demonstrated step (0 where the sensor saw none of the class). `choose_lam` of these is λ on
    clouds: just large enough that T2 leaves the demonstrated clouds whole, as the state rule
    leaves the demonstrated positions whole."""
    if len(episodes) == 0:
        raise ValueError("episodes: the dataset has no episodes, so there are no distances to measure")
    obs = Observation.concatenate([e.obs for e in episodes])
    step = obs[:, None]  # one-step histories
    clouds = space.world_clouds(step)[:, 0]
    reach = np.linalg.norm(clouds[..., :2] - obs.ee[:, None, :2], axis=-1)
    seen = clouds[..., 3] == 1.0
    columns = [np.where(seen & (clouds[..., 2] == cls), reach, 0.0).max(axis=1) for cls in (CLASS_T, CLASS_GOAL)]
    return EEDistances(("block points", "goal points"), np.stack(columns, axis=1))


def space_from_dict(d: dict[str, Any]) -> ProblemSpace:
    """The space `to_dict` described: a `PointCloudSpace` when it names a sensor, else a `ProblemSpace`."""
    if "n_points" in d:
        return PointCloudSpace.from_dict(d)
    return ProblemSpace.from_dict(d)


__all__ = [
    "CLASS_GOAL",
    "CLASS_T",
    "CLOUD_CHANNELS",
    "BallMode",
    "PointCloudSpace",
    "PushTSensor",
    "cloud_distances",
    "cloud_to_space",
    "space_from_dict",
]
