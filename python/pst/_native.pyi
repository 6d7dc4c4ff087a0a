"""Type stubs of the native module ``pst._native`` (built from crates/pst-py)."""

from collections.abc import Sequence
from typing import final

import numpy as np
from numpy.typing import ArrayLike, NDArray

__version__: str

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
