"""Type stubs of the native module ``pst._native`` (built from crates/pst-py)."""

from collections.abc import Sequence
from typing import final

import numpy as np
from numpy.typing import ArrayLike, NDArray

__version__: str
__build_commit__: str

# Transforms (crates/pst-transforms). `frame` is `(..., 3)` (SE(2)) or `(..., 7)` (SE(3));
# the entities share its leading dims: poses `(..., K, 3|7)`, points and vectors `(..., K, 2|3)`.
# Each returns a new float64 array of the entities' shape.

def se2_to_frame(frame: ArrayLike, poses: ArrayLike) -> NDArray[np.float64]: ...
def se2_from_frame(frame: ArrayLike, poses: ArrayLike) -> NDArray[np.float64]: ...
def se2_points_to_frame(frame: ArrayLike, points: ArrayLike) -> NDArray[np.float64]: ...
def se2_points_from_frame(frame: ArrayLike, points: ArrayLike) -> NDArray[np.float64]: ...
def se2_vectors_to_frame(frame: ArrayLike, vectors: ArrayLike) -> NDArray[np.float64]: ...
def se2_vectors_from_frame(frame: ArrayLike, vectors: ArrayLike) -> NDArray[np.float64]: ...
def se3_to_frame(frame: ArrayLike, poses: ArrayLike) -> NDArray[np.float64]: ...
def se3_from_frame(frame: ArrayLike, poses: ArrayLike) -> NDArray[np.float64]: ...
def se3_points_to_frame(frame: ArrayLike, points: ArrayLike) -> NDArray[np.float64]: ...
def se3_points_from_frame(frame: ArrayLike, points: ArrayLike) -> NDArray[np.float64]: ...
def se3_vectors_to_frame(frame: ArrayLike, vectors: ArrayLike) -> NDArray[np.float64]: ...
def se3_vectors_from_frame(frame: ArrayLike, vectors: ArrayLike) -> NDArray[np.float64]: ...
def project_to_ball(points: ArrayLike, lam: float) -> NDArray[np.float64]: ...
def cloud_to_space(
    cloud: ArrayLike,
    frame: ArrayLike | None = None,
    lam: float | None = None,
    mode: str = "project",
    dim: int = 2,
) -> NDArray[np.float64]:
    """Clouds `(B, N, C)` (coordinates, class channels, mask) in the frame `(B, 3|7)`, then
    projected onto or cropped to the `lam`-ball; empty slots (mask 0) come out all zeros."""

# PushT (crates/pst-pusht-sim). Arrays are C-contiguous float64; px, rad, y downwards.
# The task's constants, defined once in the crate (geometry, sampler, batch).

PUSHT_WORLD_SIZE: float  # side of the square world
PUSHT_TARGET: tuple[float, float]  # the keypoint's target, the world centre
PUSHT_AGENT_RADIUS: float
PUSHT_SUCCESS_DISTANCE: float  # success: the keypoint at most this far from the target
PUSHT_KEYPOINT: tuple[float, float]  # the T's area centroid in its body frame
PUSHT_T_BOXES: tuple[tuple[tuple[float, float], tuple[float, float]], ...]  # (centre, half extents), body frame
PUSHT_T_REACH: float  # radius of the smallest disc about the keypoint that holds the T
PUSHT_ID_RADII: tuple[float, float]  # the ID torus' keypoint radii from the target
PUSHT_OOD_RADII: tuple[float, float]
PUSHT_START_GAP: float  # least gap between a sampled T and the agent's start disc
PUSHT_OBS_DIM: int
PUSHT_MAX_ENVS: int  # the most envs one PushTBatch holds
PUSHT_CLOUD_CHANNELS: int  # values per slot of a sensor cloud: x, y, class, mask
PUSHT_CLASS_T: float  # the class channel of the T's points
PUSHT_CLASS_GOAL: float  # the class channel of the goal outline's points
PUSHT_GOAL_RADIUS: float  # the goal outline's radius, px

@final
class PushTBatch:
    """N PushT envs; `step` and `observe` write into the caller's buffers."""

    def __init__(self, num_envs: int, action_mode: str = "absolute", num_threads: int | None = None) -> None: ...
    @property
    def num_envs(self) -> int: ...
    def reset(self, indices: NDArray[np.int64], poses: NDArray[np.float64]) -> None:
        """Envs `indices (M,)` to keypoint poses `poses (M, 3)`, agent at rest at the target."""
    def step(self, actions: NDArray[np.float64], obs_out: NDArray[np.float64], reward_out: NDArray[np.float64]) -> None:
        """`actions (N, 2)` -> writes `obs_out (N, 5)`, `reward_out (N,)`."""
    def observe(self, obs_out: NDArray[np.float64]) -> None: ...
    def initial_distance(self) -> NDArray[np.float64]: ...

@final
class PushTExpert:
    def __init__(self, num_envs: int, seed: int) -> None: ...
    @property
    def num_envs(self) -> int: ...
    def act(self, obs: NDArray[np.float64]) -> NDArray[np.float64]:
        """`obs (N, 5)` -> absolute commands `(N, 2)`."""

def pusht_sample_poses(split: str, n: int, seed: int) -> NDArray[np.float64]:
    """`(n, 3)` keypoint poses of split `"id"` or `"ood"`."""

def pusht_row_seeds(rows: NDArray[np.float64], seed: int) -> NDArray[np.uint64]:
    """`(B,)` seeds: `seed` mixed with the bits of each row of `rows (B, M)`."""

def pusht_sensor_clouds(
    blocks: NDArray[np.float64],
    targets: NDArray[np.float64],
    seeds: NDArray[np.uint64],
    n_points: int,
    goal_fraction: float,
    noise: float,
    dropout: float,
) -> NDArray[np.float64]:
    """`(B, n_points, 4)` top-down sensor clouds (x, y, class, mask) of the T and the goal outline."""

# Datasets (crates/pst-dataset): the MCAP bytes of a pst dataset, read and written in Rust.
# pst.data.dataset is the interface; these are its conversions.

DATASET_FORMAT_VERSION: int  # the format written, and the newest read

class DatasetError(ValueError):
    """A file that is not a readable pst dataset (truncated, corrupt, or another kind of MCAP)."""

@final
class DatasetArrays:
    """A dataset's metadata and numbers. Steps of all episodes end to end (N = lengths.sum()):
    ee (N, P), entities (N, K, P), targets (N, F, Q), extras (N, E), actions (N, D_a), rewards (N,);
    per episode init (n, D_init), success (n,), meta_json (n JSON objects)."""

    def __init__(
        self,
        task: str,
        params_json: str,
        seed: int | None,
        source: str,
        pst_version: str,
        pose: str,
        entity_names: list[str],
        target_names: list[str],
        extra_names: list[str],
        action_names: list[str],
        init_names: list[str],
        dt: float,
        lengths: NDArray[np.int64],
        ee: NDArray[np.float64],
        entities: NDArray[np.float64],
        targets: NDArray[np.float64],
        extras: NDArray[np.float64],
        actions: NDArray[np.float64],
        rewards: NDArray[np.float64],
        init: NDArray[np.float64],
        success: NDArray[np.bool_],
        meta_json: list[str],
    ) -> None: ...
    @property
    def task(self) -> str: ...
    @property
    def params_json(self) -> str: ...
    @property
    def seed(self) -> int | None: ...
    @property
    def source(self) -> str: ...
    @property
    def pst_version(self) -> str: ...
    @property
    def format_version(self) -> int: ...
    @property
    def pose(self) -> str: ...
    @property
    def entity_names(self) -> list[str]: ...
    @property
    def target_names(self) -> list[str]: ...
    @property
    def extra_names(self) -> list[str]: ...
    @property
    def action_names(self) -> list[str]: ...
    @property
    def init_names(self) -> list[str]: ...
    @property
    def dt(self) -> float: ...
    @property
    def lengths(self) -> NDArray[np.int64]: ...
    @property
    def ee(self) -> NDArray[np.float64]: ...
    @property
    def entities(self) -> NDArray[np.float64]: ...
    @property
    def targets(self) -> NDArray[np.float64]: ...
    @property
    def extras(self) -> NDArray[np.float64]: ...
    @property
    def actions(self) -> NDArray[np.float64]: ...
    @property
    def rewards(self) -> NDArray[np.float64]: ...
    @property
    def init(self) -> NDArray[np.float64]: ...
    @property
    def success(self) -> NDArray[np.bool_]: ...
    @property
    def meta_json(self) -> list[str]: ...

def dataset_read(data: bytes, name: str) -> DatasetArrays:
    """The dataset in the MCAP bytes of the file `name`; DatasetError naming it otherwise."""

def dataset_write(arrays: DatasetArrays) -> bytes:
    """The MCAP bytes of `arrays`; ValueError naming the field it refuses."""

# ---- differential IK (crates/pst-diffik) ----

@final
class DiffIk:
    """Differential IK as a QP (Clarabel): a commanded site pose to a joint step per control step."""

    def __init__(
        self,
        q_min: Sequence[float],
        q_max: Sequence[float],
        v_max: Sequence[float],
        dt: float,
        task_weights: Sequence[float],
        posture_weight: float,
        damping: float,
    ) -> None: ...
    @property
    def dof(self) -> int: ...
    def solve(
        self,
        jac: NDArray[np.float64],
        site: NDArray[np.float64],
        target: NDArray[np.float64],
        q: NDArray[np.float64],
        posture: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Joint steps `(N, n)` for `jac (N, 6, n)`, site and target poses `(N, 7)`, `q (N, n)` and the posture `(n,)`."""
