"""The scripted expert of `pst/AlohaPushT-v0`: a stateless pusher from the tracked T pose
(`expert`), and its gripper orientation over the table (`expert_orientation`)."""

from __future__ import annotations

import math

import numpy as np

from pst.envs.aloha_pusht.scene import SUCCESS_DISTANCE, T_BOXES, TIP_RADIUS
from pst.transforms.rotations import canonical_quat, quat_mul, quat_of_yaw, yaw_of_quat

PUSH_STEP = 0.01
"""Metres the expert's command leads the pusher by along the push line while pushing (0.1 m/s)."""
MOVE_STEP = 0.03
"""Largest EE command step in metres while repositioning (0.3 m/s)."""
Z_PUSH = 0.015
"""Pusher height while pushing, metres (fingertips 1.1 cm above the table, the T is 3 cm tall)."""
Z_CLEAR = 0.075
"""Pusher height while repositioning over the T, metres."""
APPROACH = 0.05
"""Distance in metres behind the contact point at which the expert descends."""
LINE_TOLERANCE = 0.02
"""Largest distance in metres of the pusher from the push line at which the expert keeps pushing."""
OVERRUN = 0.035
"""How far in metres the pusher may get past the estimated contact point and still count as
pushing (the contacts are soft, the T turns under the push); beyond, it approaches again."""
STOP_DISTANCE = 0.4 * SUCCESS_DISTANCE
"""Keypoint distance from the target in metres below which the expert stops pushing."""

PITCH_NEAR, PITCH_FAR = math.pi / 2, math.pi / 4
"""The expert's gripper pitch from the horizontal: pointing down (π/2) up to `REACH_NEAR` from
the base, tilted forward to π/4 from `REACH_FAR` on; the arm reaches 0.65 m pointing down at
table height and 0.75 m at π/4."""
REACH_NEAR, REACH_FAR = 0.5, 0.68


def expert_orientation(xy: np.ndarray) -> np.ndarray:
    """`(N, 4)` the expert's EE quaternion for EE positions `xy (N, 2)`: the gripper turned to
    face away from the base (yaw = azimuth) and pitched down by `PITCH_NEAR` .. `PITCH_FAR`."""
    r = np.hypot(xy[:, 0], xy[:, 1])
    w = np.clip((r - REACH_NEAR) / (REACH_FAR - REACH_NEAR), 0.0, 1.0)
    pitch = PITCH_NEAR + w * (PITCH_FAR - PITCH_NEAR)
    yaw = np.arctan2(xy[:, 1], xy[:, 0])
    zeros = np.zeros_like(r)
    q_pitch = np.stack((np.cos(pitch / 2), zeros, np.sin(pitch / 2), zeros), axis=1)
    return canonical_quat(quat_mul(quat_of_yaw(yaw), q_pitch))


def _exit_distance(xy: np.ndarray, yaw: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """`(N,)` the farthest distance along the unit `direction (N, 2)` from the keypoint `xy` at
    which a point is still inside the T (posed at `xy, yaw`): where a pusher coming from that
    side first touches it."""
    t = np.linspace(0.0, 0.15, 151)
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    # The ray in the T's body frame.
    dx, dy = direction[:, :1], direction[:, 1:]
    bx, by = (c * dx + s * dy) * t, (-s * dx + c * dy) * t
    inside = np.zeros(bx.shape, dtype=bool)
    for (cx, cy), (hx, hy) in T_BOXES:
        inside |= (np.abs(bx - cx) <= hx) & (np.abs(by - cy) <= hy)
    return np.where(inside, t, 0.0).max(axis=1)


def expert(obs) -> np.ndarray:
    """The scripted pusher, a stateless map from the observation (`pst.transforms.Observation`
    with leading shape `(N,)`) to actions `(N, 8)`.

    It pushes the T's keypoint straight towards the target along the line through both: from
    above it moves to `APPROACH` behind the point where that line leaves the T, descends, and
    pushes with the closed fingertips; whenever the pusher drifts more than `LINE_TOLERANCE`
    off the (moving) line it lifts and approaches again. It works from the tracked T pose, so
    it sees the tracker's noise, dropouts and latency.
    """
    ee = np.asarray(obs.ee, dtype=np.float64)
    ent = np.asarray(obs.entities, dtype=np.float64)
    if ee.ndim != 2 or ee.shape[1] != 7 or ent.shape[1:] != (1, 7):
        raise ValueError(f"obs: expected ee (N, 7) and entities (N, 1, 7), got {ee.shape} and {ent.shape}")
    hand, z = ee[:, :2], ee[:, 2]
    t_xy, yaw = ent[:, 0, :2], yaw_of_quat(ent[:, 0, 3:])
    goal = np.asarray(obs.targets, dtype=np.float64)[:, 0, :2]
    to_goal = goal - t_xy
    dist = np.linalg.norm(to_goal, axis=1)
    u = to_goal / np.maximum(dist, 1e-9)[:, None]
    contact = t_xy - u * (_exit_distance(t_xy, yaw, -u) + TIP_RADIUS)[:, None]
    rel = hand - contact
    along = np.einsum("ij,ij->i", rel, u)
    lateral = np.abs(rel[:, 0] * u[:, 1] - rel[:, 1] * u[:, 0])
    behind = contact - APPROACH * u
    # Anywhere behind the contact on the line counts: the contact estimate jumps by centimetres
    # when the line passes near a corner of the T and the tracked heading jitters.
    on_line = (lateral < LINE_TOLERANCE) & (along < OVERRUN)
    pushing = on_line & (z < Z_PUSH + 0.01)
    above_start = np.linalg.norm(hand - behind, axis=1) < 0.01
    descending = above_start | (on_line & ~pushing)
    done = dist < STOP_DISTANCE

    # Pushing: advance along the line at PUSH_STEP per step, steering back onto it sideways.
    on_line_point = contact + along[:, None] * u
    push_xy = on_line_point + PUSH_STEP * u
    target_xy = np.where(pushing[:, None], push_xy, behind)
    target_z = np.where(pushing | descending, Z_PUSH, Z_CLEAR)
    # Lift before moving sideways: low and off the line, go straight up first.
    lift = ~pushing & ~descending & (z < Z_CLEAR - 0.015)
    target_xy = np.where(lift[:, None], hand, target_xy)
    target_xy = np.where(done[:, None], hand, target_xy)
    target_z = np.where(done, Z_CLEAR, target_z)
    step = target_xy - hand
    norm = np.linalg.norm(step, axis=1, keepdims=True)
    step = step * np.minimum(1.0, MOVE_STEP / np.maximum(norm, 1e-12))
    n = len(ee)
    position = np.concatenate((hand + step, target_z[:, None]), axis=1)
    return np.concatenate((position, expert_orientation(hand + step), np.zeros((n, 1))), axis=1)
