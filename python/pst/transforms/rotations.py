"""Small numpy helpers for angles and `w, x, y, z` quaternions, shared by the problem
spaces and the Meta-World wrappers (the batched frame changes themselves live in Rust)."""

from __future__ import annotations

import math

import numpy as np

QUAT_TOL = 1e-3
"""How far off unit norm an input quaternion may be (as the Rust side's
`QUATERNION_NORM_TOLERANCE`); pst refuses quaternions beyond it rather than guess."""


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Angles in radians wrapped to (-π, π]."""
    return math.pi - np.mod(math.pi - np.asarray(a, dtype=np.float64), 2.0 * math.pi)


def positive_w(q: np.ndarray) -> np.ndarray:
    """`(..., 4)` unit quaternions flipped to the hemisphere `qw >= 0` (the same rotation)."""
    return np.where(q[..., :1] < 0.0, -q, q)


def canonical_quat(q: np.ndarray) -> np.ndarray:
    """`(..., 4)` quaternions normalised and flipped to `qw >= 0` (pst's convention)."""
    q = np.asarray(q, dtype=np.float64)
    return positive_w(q / np.linalg.norm(q, axis=-1, keepdims=True))


def quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product `p ⊗ q` of `(..., 4)` quaternions `w, x, y, z`."""
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        (
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ),
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    """`(..., 4)` conjugates: the inverse rotations of unit quaternions."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_of_yaw(yaw: np.ndarray | float) -> np.ndarray:
    """`(..., 4)` quaternions of rotations about world z by `yaw (...)` radians."""
    yaw = np.asarray(yaw, dtype=np.float64)
    zeros = np.zeros_like(yaw)
    return np.stack((np.cos(0.5 * yaw), zeros, zeros, np.sin(0.5 * yaw)), axis=-1)


def yaw_of_quat(q: np.ndarray) -> np.ndarray:
    """`(...)` heading in radians (-π, π] of the rotated x axis in the world xy plane, for
    `(..., 4)` quaternions.

    For a pure rotation about z by α this is α; for a tilted one it is still well defined
    unless the x axis points straight up or down (then 0).
    """
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    return np.arctan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))
