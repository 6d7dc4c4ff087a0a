"""An independent, vectorised numpy implementation of pst.transforms, for tests and benchmarks.

It shares no code with the Rust crate and writes the maths differently where it can (angles
wrapped with a modulo, rotations applied as explicit matrices built from the quaternion), so
that agreement between the two is evidence, not an echo. Same conventions: SE(2) pose
``(..., 3)`` = x, y, theta; SE(3) pose ``(..., 7)`` = x, y, z, qw, qx, qy, qz (Hamilton);
entities ``(..., K, D)`` share the frame's leading dims; outputs have angles in (-π, π] and
unit quaternions with qw >= 0. No input checks: feed it valid data.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "wrap",
    "quat_multiply",
    "quat_conjugate",
    "quat_canonical",
    "quat_to_matrix",
    "se2_to_frame",
    "se2_from_frame",
    "se2_points_to_frame",
    "se2_points_from_frame",
    "se2_vectors_to_frame",
    "se2_vectors_from_frame",
    "se3_to_frame",
    "se3_from_frame",
    "se3_points_to_frame",
    "se3_points_from_frame",
    "se3_vectors_to_frame",
    "se3_vectors_from_frame",
    "project_to_ball",
    "cloud_to_space",
]


def wrap(angle: np.ndarray) -> np.ndarray:
    """Angles (radians) wrapped to (-π, π]."""
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions ``(..., 4)`` = w, x, y, z."""
    aw, ax, ay, az = (a[..., i] for i in range(4))
    bw, bx, by, bz = (b[..., i] for i in range(4))
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """The conjugate (inverse rotation) of quaternions ``(..., 4)``."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_canonical(q: np.ndarray) -> np.ndarray:
    """Quaternions ``(..., 4)`` normalised, with the sign that makes w >= 0."""
    sign = np.where(q[..., :1] < 0.0, -1.0, 1.0)
    return q * (sign / np.linalg.norm(q, axis=-1, keepdims=True))


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of quaternions ``(..., 4)`` (normalised here)."""
    w, x, y, z = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def _rotate(matrix: np.ndarray, v: np.ndarray, transpose: bool) -> np.ndarray:
    """``R v`` (or ``Rᵀ v``) for matrices ``(..., n, n)`` and row vectors ``(..., K, n)``."""
    # Row vectors: (R v)ᵀ = vᵀ Rᵀ, one batched (K, n) @ (n, n) product per frame.
    return v @ (matrix if transpose else np.swapaxes(matrix, -1, -2))


def _se2_matrix(frame: np.ndarray) -> np.ndarray:
    c, s = np.cos(frame[..., 2]), np.sin(frame[..., 2])
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


def se2_points_to_frame(frame: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points ``(..., K, 2)`` measured in SE(2) frames ``(..., 3)``: R_fᵀ(p − t_f)."""
    return _rotate(_se2_matrix(frame), points - frame[..., None, :2], transpose=True)


def se2_points_from_frame(frame: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The inverse of :func:`se2_points_to_frame`: t_f + R_f p."""
    return frame[..., None, :2] + _rotate(_se2_matrix(frame), points, transpose=False)


def se2_vectors_to_frame(frame: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Free vectors ``(..., K, 2)`` rotated into SE(2) frames ``(..., 3)``: R_fᵀ v."""
    return _rotate(_se2_matrix(frame), vectors, transpose=True)


def se2_vectors_from_frame(frame: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """The inverse of :func:`se2_vectors_to_frame`: R_f v."""
    return _rotate(_se2_matrix(frame), vectors, transpose=False)


def se2_to_frame(frame: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """SE(2) poses ``(..., K, 3)`` measured in frames ``(..., 3)``."""
    position = se2_points_to_frame(frame, poses[..., :2])
    angle = wrap(poses[..., 2] - frame[..., None, 2])
    return np.concatenate([position, angle[..., None]], axis=-1)


def se2_from_frame(frame: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """The inverse of :func:`se2_to_frame`."""
    position = se2_points_from_frame(frame, poses[..., :2])
    angle = wrap(poses[..., 2] + frame[..., None, 2])
    return np.concatenate([position, angle[..., None]], axis=-1)


def se3_points_to_frame(frame: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points ``(..., K, 3)`` measured in SE(3) frames ``(..., 7)``: R_fᵀ(p − t_f)."""
    matrix = quat_to_matrix(frame[..., 3:])
    return _rotate(matrix, points - frame[..., None, :3], transpose=True)


def se3_points_from_frame(frame: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The inverse of :func:`se3_points_to_frame`: t_f + R_f p."""
    matrix = quat_to_matrix(frame[..., 3:])
    return frame[..., None, :3] + _rotate(matrix, points, transpose=False)


def se3_vectors_to_frame(frame: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Free vectors ``(..., K, 3)`` rotated into SE(3) frames ``(..., 7)``: R_fᵀ v."""
    return _rotate(quat_to_matrix(frame[..., 3:]), vectors, transpose=True)


def se3_vectors_from_frame(frame: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """The inverse of :func:`se3_vectors_to_frame`: R_f v."""
    return _rotate(quat_to_matrix(frame[..., 3:]), vectors, transpose=False)


def se3_to_frame(frame: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """SE(3) poses ``(..., K, 7)`` measured in frames ``(..., 7)``: orientation q_f* ⊗ q_p."""
    position = se3_points_to_frame(frame, poses[..., :3])
    orientation = quat_multiply(quat_conjugate(frame[..., None, 3:]), poses[..., 3:])
    return np.concatenate([position, quat_canonical(orientation)], axis=-1)


def se3_from_frame(frame: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """The inverse of :func:`se3_to_frame`: orientation q_f ⊗ q_p."""
    position = se3_points_from_frame(frame, poses[..., :3])
    orientation = quat_multiply(frame[..., None, 3:], poses[..., 3:])
    return np.concatenate([position, quat_canonical(orientation)], axis=-1)


def project_to_ball(points: np.ndarray, lam: float) -> np.ndarray:
    """Points ``(..., D)`` with norm >= lam scaled to norm lam; the others unchanged."""
    norm = np.linalg.norm(points, axis=-1, keepdims=True)
    return np.where(norm < lam, points, points * (lam / np.maximum(norm, np.finfo(float).tiny)))


def cloud_to_space(cloud: np.ndarray, frame: np.ndarray | None, lam: float | None, mode: str) -> np.ndarray:
    """SE(2) clouds ``(B, N, C)`` (x, y, class channels, mask last) in the frames ``(B, 3)``
    (None: the world), then projected onto (``mode="project"``) or cropped to (``"crop"``) the
    lam-ball (None: neither). Empty slots come out all zeros; a crop packs the kept slots to the
    front in their order."""
    out = cloud.copy()
    mask = cloud[..., -1] == 1.0
    if frame is not None:
        out[..., :2] = se2_points_to_frame(frame, cloud[..., :2])
    keep = mask
    if lam is not None:
        norm = np.sqrt((out[..., :2] ** 2).sum(axis=-1))
        if mode == "project":
            out[..., :2] = project_to_ball(out[..., :2], lam)
        else:
            keep = mask & (norm <= lam)
    out[~keep] = 0.0
    if lam is not None and mode == "crop":
        order = np.argsort(~keep, axis=1, kind="stable")
        out = np.take_along_axis(out, order[..., None], axis=1)
    return out
