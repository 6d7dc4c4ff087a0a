"""Frame changes and problem spaces (P, T1, T2).

The frame changes and the λ-ball projection are batched Rust (``pst._native``): float64
arrays with any leading batch dims, matching between ``frame`` and the entities.

- SE(2) pose ``(..., 3)`` = ``x, y, theta``; output angles wrapped to (-π, π].
- SE(3) pose ``(..., 7)`` = ``x, y, z, qw, qx, qy, qz`` (Hamilton, MuJoCo's order); output
  quaternions normalised with ``qw >= 0``; input quaternions off unit norm by more than 1e-3
  are refused.
- ``*_to_frame(frame, entities)`` measures world entities ``(..., K, 3|7)`` (poses) or
  ``(..., K, 2|3)`` (points, vectors) in ``frame`` ``(..., 3|7)``; ``*_from_frame`` is its
  inverse; ``*_vectors_*`` only rotate.
- ``project_to_ball(points, lam)``: points ``(..., D)`` with norm >= ``lam`` scaled to norm ``lam``.

Bad input (shapes, non-finite values, ``lam <= 0``, non-unit quaternions) raises ``ValueError``
naming the argument and the first bad index.
"""

from pst._native import (
    project_to_ball,
    se2_from_frame,
    se2_points_from_frame,
    se2_points_to_frame,
    se2_to_frame,
    se2_vectors_from_frame,
    se2_vectors_to_frame,
    se3_from_frame,
    se3_points_from_frame,
    se3_points_to_frame,
    se3_to_frame,
    se3_vectors_from_frame,
    se3_vectors_to_frame,
)
from pst.transforms.observation import Observation
from pst.transforms.problem_space import ProblemSpace

__all__ = [
    "Observation",
    "ProblemSpace",
    "project_to_ball",
    "se2_from_frame",
    "se2_points_from_frame",
    "se2_points_to_frame",
    "se2_to_frame",
    "se2_vectors_from_frame",
    "se2_vectors_to_frame",
    "se3_from_frame",
    "se3_points_from_frame",
    "se3_points_to_frame",
    "se3_to_frame",
    "se3_vectors_from_frame",
    "se3_vectors_to_frame",
]
