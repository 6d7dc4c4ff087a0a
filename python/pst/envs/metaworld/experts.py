"""Scripted experts for the Meta-World tasks, batched over the structured observation.

Both are stateless maps from the current `Observation` with leading shape `(N,)` to world
actions `(N, D_a)`, like Meta-World's own scripted policies (so a demonstration is a function
of what the policy sees).
"""

from __future__ import annotations

import math

import numpy as np

from pst.envs.metaworld.assembly import ALPHA_LIMIT, GRASP_OFFSET, HANDLE_TO_RING
from pst.transforms.observation import Observation
from pst.transforms.rotations import yaw_of_quat

GAIN = 10.0
"""Meta-World's proportional gain from position error (m) to the position command."""
YAW_TOLERANCE = 0.08
"""Largest gripper yaw error in radians at which the Assembly expert descends onto the handle."""
GRIP_HEIGHT = 0.07
"""Height in metres of the hand over the grasp point below which the Assembly expert closes
the gripper (the fingertips are then level with the handle's top). Meta-World's expert closes
from 0.12, which at the yaw-aware expert's slower descent lands closed fingers on the handle."""
GRIPPED_OPENING = 0.55
"""Gripper opening (1 = open) below which the fingers hold the 3.8 cm-wide handle: the
Assembly expert lifts only then, as Meta-World's PickPlace expert waits for its gripper."""


def _check(obs: Observation, name: str) -> None:
    ee = np.asarray(obs.ee)
    if ee.ndim != 2 or ee.shape[1] != 7 or np.asarray(obs.entities).shape[1:] != (1, 7):
        raise ValueError(
            f"obs: expected ee (N, 7) and entities (N, 1, 7) for {name}, got {ee.shape} and {np.asarray(obs.entities).shape}"
        )


def pickplace_expert(obs: Observation) -> np.ndarray:
    """Meta-World's `SawyerPickPlaceV3Policy`, batched: hover over the cube, drop onto it,
    close, carry to the goal. `obs` has leading shape `(N,)`; returns `(N, 4)` actions."""
    _check(obs, "PickPlace")
    hand = obs.ee[:, :3]
    cube = obs.entities[:, 0, :3]
    puck = cube + np.array([-0.005, 0.0, 0.0])
    goal = obs.targets[:, 0]
    opening = obs.extras[:, 0]
    above = np.linalg.norm(hand[:, :2] - puck[:, :2], axis=1) > 0.02
    descend = (np.abs(hand[:, 2] - puck[:, 2]) > 0.05) & (puck[:, 2] < 0.04)
    closing = opening > 0.73
    target = np.where(
        above[:, None],
        puck + np.array([0.0, 0.0, 0.1]),
        np.where(descend[:, None], puck + np.array([0.0, 0.0, 0.03]), np.where(closing[:, None], hand, goal)),
    )
    grab = (np.linalg.norm(hand - cube, axis=1) < 0.07).astype(np.float64)
    return np.concatenate((np.clip(GAIN * (target - hand), -1.0, 1.0), grab[:, None]), axis=1)


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """`(N, 3)` vector `v (3,)` rotated by `(N, 4)` unit quaternions `w, x, y, z`."""
    w, u = q[:, :1], q[:, 1:]
    t = 2.0 * np.cross(u, np.broadcast_to(v, u.shape))
    return v + w * t + np.cross(u, t)


def assembly_expert(obs: Observation) -> np.ndarray:
    """Meta-World's `SawyerAssemblyV3Policy` made yaw-aware. `obs` has leading shape `(N,)`;
    returns `(N, 5)` actions.

    It turns the gripper across the handle (α = ψ - π/2 modulo π for tool yaw ψ, the
    representative nearest the current yaw, so the command never jumps by π), hovers over the
    grasp point 2 cm along the handle towards the ring, descends once the yaw error is below
    `YAW_TOLERANCE`, grips, lifts to 14 cm above the peg top, moves so that the ring (computed
    from the handle's pose) is over the peg, and lowers it.
    """
    _check(obs, "Assembly")
    hand = obs.ee[:, :3]
    alpha = yaw_of_quat(obs.ee[:, 3:])
    handle, q_tool = obs.entities[:, 0, :3], obs.entities[:, 0, 3:]
    peg = obs.targets[:, 0]
    psi = yaw_of_quat(q_tool)
    towards_handle = np.stack((np.sin(psi), -np.cos(psi), np.zeros_like(psi)), axis=1)
    ring = handle + _rotate(q_tool, np.array([0.0, HANDLE_TO_RING, 0.0]))
    grasp = handle - GRASP_OFFSET * towards_handle

    turn = psi - 0.5 * math.pi - alpha
    alpha_cmd = np.clip(alpha + turn - math.pi * np.round(turn / math.pi), -ALPHA_LIMIT, ALPHA_LIMIT)
    yaw_ok = np.abs(alpha_cmd - alpha) < YAW_TOLERANCE

    carry_z = peg[:, 2] + 0.14
    over_peg = np.concatenate((hand[:, :2] + peg[:, :2] - ring[:, :2], carry_z[:, None]), axis=1)
    xy_off_grasp = np.linalg.norm(hand[:, :2] - grasp[:, :2], axis=1) > 0.02
    height = hand[:, 2] - grasp[:, 2]
    # The yaw rings for a few steps after a turn: once below the hover band, keep descending.
    hover = xy_off_grasp | (~yaw_ok & (height > 0.06))
    lined_up = np.linalg.norm(ring[:, :2] - peg[:, :2], axis=1) <= 0.02
    high_above_handle = np.abs(height) > 0.05
    closing = obs.extras[:, 0] > GRIPPED_OPENING
    below_carry = np.abs(hand[:, 2] - carry_z) > 0.04

    lift = np.concatenate((hand[:, :2], carry_z[:, None]), axis=1)
    target = np.where(
        hover[:, None],
        grasp + np.array([0.0, 0.0, 0.1]),
        np.where(
            lined_up[:, None],
            over_peg - np.array([0.0, 0.0, 0.2]),
            np.where(
                (high_above_handle | closing)[:, None],
                grasp + np.array([0.0, 0.0, 0.03]),
                np.where(below_carry[:, None], lift, over_peg),
            ),
        ),
    )
    # Hovering while the yaw settles must not close the fingers above the handle.
    grip = np.where(hover | (np.abs(height) > GRIP_HEIGHT), 0.0, 0.6)
    return np.concatenate((np.clip(GAIN * (target - hand), -1.0, 1.0), alpha_cmd[:, None], grip[:, None]), axis=1)
