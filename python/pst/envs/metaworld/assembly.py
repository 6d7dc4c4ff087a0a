"""`pst/MetaWorldAssembly-v0`: Meta-World's assembly-v3 with a random tool pose and a commanded
gripper yaw α, as in the paper.

Changes to the stock task:
- The tool (ring and handle, one free body) starts at a chosen or random position and yaw;
  stock Meta-World never moves it from (0, 0.6) at yaw π/2. The tool pose `(x, y, ψ)` is the
  handle's centre (Meta-World's observed "object position", the grasp point) in metres and the
  yaw ψ of the tool body in radians; ψ = π/2 is the stock orientation, with the handle pointing
  along +x from the ring. The ring's centre lies 0.13 m from the handle, at
  `(x - 0.13 sin ψ, y + 0.13 cos ψ)`.
- The peg is fixed: its top at `PEG_TOP` = (0.1, 0.8, 0.1) m, Meta-World's default.
- The policy commands a yaw α of the gripper about the vertical: the mocap quaternion is
  `Rz(α) ⊗ q_default` each step (stock Meta-World overwrites it with `q_default`), so the
  gripper turns and stays parallel to the table. The mocap yaw follows the command at most
  `YAW_RATE` per step: a large jump of the mocap overshoots by ~0.5 rad and rings for ~70 steps.
- Reward: Meta-World's v2 reward, `(2 grab + 6 in_place) * orientation`, 10 on success, made
  to hold at any tool yaw: its orientation term compared the tool's quaternion with the stock
  laid-down one and fell to 0 beyond ~46° of yaw or when the quaternion flipped sign; here it
  is the same function (`1 - 2 sin(θ/4) / 0.4`, clipped at 0) of the tool's tilt θ from lying
  flat only. The handle-length allowance of the grab term runs along the handle's axis instead
  of world x. The grab term's pad-caging part stays Meta-World's, which measures the fingers
  along world y: away from the stock yaw a correct grasp scores lower there.
- Success (Meta-World's): the ring's centre within 2 cm of the peg axis and below its top.
  Info reports `distance`, the ring centre's distance to the peg top in metres, beside it.

Action `(5,)`: `dx, dy, dz` in [-1, 1] (1 cm per unit), α in [-π/2, π/2] rad (the gripper's
180° symmetry makes that range enough) and the gripper in [-1, 1] (+1 closes).

Observation (`pst.transforms.Observation` layout): `ee (7,)` the hand position and, as its
quaternion, the pure yaw `Rz(α_measured)` of the hand relative to Meta-World's default
orientation (so the yaw frame of T1/T2 is the gripper's heading); `entities (1, 7)` the
handle's centre and the tool's quaternion; `targets (1, 3)` the peg top; `extras (1,)` the
gripper opening in [0, 1] (1 open).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces
from metaworld.envs.sawyer_assembly_peg_v3 import SawyerNutAssemblyEnvV3

from pst.envs.metaworld.common import (
    HAND_QUAT_DEFAULT,
    OBJ_QPOS,
    REACH_RADIUS,
    CompiledOnce,
    MetaWorldEnv,
    observation_space,
)
from pst.transforms.rotations import canonical_quat, quat_mul, quat_of_yaw, yaw_of_quat

PEG_TOP = np.array([0.1, 0.8, 0.1])
"""The peg's top in metres (Meta-World's default goal); the peg is a 2 cm-radius cylinder below it."""
HANDLE_TO_RING = 0.13
"""Distance in metres from the handle's centre to the ring's centre."""
TOOL_Z = 0.02
"""Height in metres of the tool's frame when it lies on the table (Meta-World's)."""
YAW_RATE = 0.03
"""Largest change of the mocap yaw per env step, in radians (2.4 rad/s)."""
ALPHA_LIMIT = math.pi / 2
"""Bound in radians of the commanded yaw α."""
SUCCESS_REWARD = 10.0
"""The reward once the ring is on the peg (Meta-World's); below it, `(2 grab + 6 in_place) * orientation`."""
HORIZON = 300
"""Env steps per episode (3.75 s): the yaw-aware expert first succeeds within 195 from any tested start."""

ID_LOW, ID_HIGH = np.array([-0.15, 0.43]), np.array([0.15, 0.67])
"""The in-distribution rectangle of handle positions `x, y` in metres (the paper's)."""
OOD_LOW, OOD_HIGH = np.array([-0.465, 0.38]), np.array([0.465, 0.72])
"""The OOD rectangle (the ID one excluded from it)."""
HAND_LOW, HAND_HIGH = np.array([-0.5, 0.34, 0.05]), np.array([0.5, 1.0, 0.5])
"""Mocap limits in metres: Meta-World's with y lowered from 0.40 to 0.34 so that the gripper
reaches handles down to the OOD edge at y = 0.38."""
PEG_CLEARANCE = 0.1
"""Least distance in metres from the ring's centre to the peg axis at the start (Meta-World's
rule for its own starts); closer, the ring would overlap the peg."""
HANDLE_CLEARANCE = 0.05
"""Least distance in metres from the peg axis to the handle and shaft at the start."""
RING_MIN_Y = 0.27
"""Least y in metres of the ring's centre at the start: the table's front edge is at y = 0.2
and the ring's outer radius ~0.07 m; nearer the edge the ring overhangs it and the tool tips
out of the grasp."""
GRASP_OFFSET = 0.02
"""Distance in metres from the handle's centre, towards the ring, at which the gripper grasps."""


def ring_position(pose: np.ndarray) -> np.ndarray:
    """`(..., 2)` ring centres in metres of tool poses `(..., 3)` = handle `x, y`, yaw ψ."""
    pose = np.asarray(pose, dtype=np.float64)
    psi = pose[..., 2]
    return np.stack((pose[..., 0] - HANDLE_TO_RING * np.sin(psi), pose[..., 1] + HANDLE_TO_RING * np.cos(psi)), axis=-1)


def clear_of_peg(pose: np.ndarray) -> np.ndarray:
    """`(...)` whether tool poses `(..., 3)` leave the peg free: the ring's centre at least
    `PEG_CLEARANCE` and the segment from 5 cm beyond the ring's centre to the handle's far end
    at least `HANDLE_CLEARANCE` from the peg axis."""
    pose = np.asarray(pose, dtype=np.float64)
    ring = ring_position(pose)
    u = np.stack((np.sin(pose[..., 2]), -np.cos(pose[..., 2])), axis=-1)
    rel = PEG_TOP[:2] - ring
    s = np.clip(np.sum(rel * u, axis=-1), 0.05, HANDLE_TO_RING + 0.04)
    closest = ring + s[..., None] * u
    return (np.linalg.norm(rel, axis=-1) >= PEG_CLEARANCE) & (
        np.linalg.norm(PEG_TOP[:2] - closest, axis=-1) >= HANDLE_CLEARANCE
    )


def within_reach(pose: np.ndarray) -> np.ndarray:
    """`(...)` whether the grasp point of tool poses `(..., 3)` lies within `REACH_RADIUS` of
    the arm's base."""
    pose = np.asarray(pose, dtype=np.float64)
    psi = pose[..., 2]
    grasp = (pose[..., 0] - GRASP_OFFSET * np.sin(psi), pose[..., 1] + GRASP_OFFSET * np.cos(psi))
    return np.hypot(*grasp) <= REACH_RADIUS


def valid_start(pose: np.ndarray) -> np.ndarray:
    """`(...)` whether tool poses `(..., 3)` make a fair start: clear of the peg
    (`clear_of_peg`), the ring on the table (`RING_MIN_Y`) and the grasp point `within_reach`."""
    pose = np.asarray(pose, dtype=np.float64)
    return clear_of_peg(pose) & (ring_position(pose)[..., 1] >= RING_MIN_Y) & within_reach(pose)


# metaworld's own bases disagree on __getstate__/__setstate__ (SawyerMocapBase, EzPickle).
class _AssemblySim(CompiledOnce, SawyerNutAssemblyEnvV3):  # type: ignore[misc]
    """The stock env, its model compiled once per process."""


class MetaWorldAssemblyEnv(MetaWorldEnv):
    """Pick the tool up by its handle and drop the ring over the peg;
    `reset(options={"object_pose": (x, y, yaw)})` places the tool exactly (handle centre `x, y`
    in the OOD rectangle, any yaw, a `valid_start`).

    A reset without a pose draws the handle uniformly from the ID rectangle and the yaw
    uniformly from [0, 2π) with `np_random`, redrawing poses that are no `valid_start`.
    """

    pose_dim = 3
    horizon = HORIZON
    gripper_index = 4

    def __init__(self, render_mode: str | None = None) -> None:
        super().__init__(HAND_LOW, HAND_HIGH, render_mode)
        self._sim._target_pos = PEG_TOP.copy()
        self.model.body("peg").pos = PEG_TOP - np.array([0.0, 0.0, 0.05])
        self.model.site("pegTop").pos = PEG_TOP
        self._tool_body = self.model.body("RoundNut").id
        self._handle_site = self.model.site("RoundNut-8").id
        self._ring_site = self.model.site("RoundNut").id
        self._q_default_inv = HAND_QUAT_DEFAULT * np.array([1.0, -1.0, -1.0, -1.0])
        self._mocap_yaw = 0.0
        high = np.array([1.0, 1.0, 1.0, ALPHA_LIMIT, 1.0])
        self.action_space = spaces.Box(-high, high, dtype=np.float64)
        self.observation_space = observation_space(n_entities=1, n_targets=1, n_extras=1)

    def _make_sim(self, render_mode: str | None) -> SawyerNutAssemblyEnvV3:
        return _AssemblySim(render_mode=render_mode)

    def _check_pose(self, pose: np.ndarray) -> None:
        if np.any(pose[:2] < OOD_LOW) or np.any(pose[:2] > OOD_HIGH):
            raise ValueError(
                f"options['object_pose']: handle position {pose[:2].tolist()} outside x in "
                f"[{OOD_LOW[0]}, {OOD_HIGH[0]}], y in [{OOD_LOW[1]}, {OOD_HIGH[1]}] m"
            )
        if not clear_of_peg(pose):
            raise ValueError(f"options['object_pose']: tool pose {pose.tolist()} would overlap the peg")
        if ring_position(pose)[1] < RING_MIN_Y:
            raise ValueError(f"options['object_pose']: tool pose {pose.tolist()} puts the ring over the table's edge")
        if not within_reach(pose):
            raise ValueError(
                f"options['object_pose']: tool pose {pose.tolist()} puts the handle beyond the arm's reach"
            )

    def _sample_pose(self, rng: np.random.Generator) -> np.ndarray:
        while True:
            pose = np.r_[rng.uniform(ID_LOW, ID_HIGH), rng.uniform(0.0, 2.0 * math.pi)]
            if valid_start(pose):
                return pose

    def _place(self, pose: np.ndarray) -> None:
        ring = ring_position(pose)
        self.data.qpos[OBJ_QPOS] = np.r_[ring, TOOL_Z, quat_of_yaw(pose[2])]
        self._mocap_yaw = 0.0
        # Meta-World's grab reward measures progress from the object's start: the handle's.
        self._sim.obj_init_pos = np.array([pose[0], pose[1], TOOL_Z])

    def _mocap_quat(self, action: np.ndarray) -> np.ndarray:
        alpha = min(max(action[3], -ALPHA_LIMIT), ALPHA_LIMIT)
        self._mocap_yaw += min(max(alpha - self._mocap_yaw, -YAW_RATE), YAW_RATE)
        return quat_mul(quat_of_yaw(self._mocap_yaw), HAND_QUAT_DEFAULT)

    def hand_yaw(self) -> float:
        """The gripper's measured yaw α in radians relative to Meta-World's default orientation."""
        return float(yaw_of_quat(quat_mul(self.data.xquat[self._hand_body], self._q_default_inv)))

    def _observe(self) -> dict[str, np.ndarray]:
        d = self.data
        return {
            "ee": np.concatenate((self._hand_pos(), quat_of_yaw(self.hand_yaw()))),
            "entities": np.concatenate((d.site_xpos[self._handle_site], canonical_quat(d.xquat[self._tool_body])))[
                None
            ],
            "targets": PEG_TOP[None].copy(),
            "extras": np.array([self._gripper_opening()]),
        }

    def _evaluate(self, action: np.ndarray) -> tuple[float, dict[str, Any]]:
        d = self.data
        handle = d.site_xpos[self._handle_site]
        ring = d.site_xpos[self._ring_site].copy()
        # The grab term lets the grasp point slide along the handle (its length); Meta-World
        # does so along world x, the handle's axis at the stock yaw only.
        axis = handle - ring
        axis[2] = 0.0
        axis /= max(float(np.linalg.norm(axis)), 1e-9)
        along = float(np.dot(self._hand_pos() - handle, axis))
        grasp_point = (
            handle + along * axis if abs(along) < SawyerNutAssemblyEnvV3.WRENCH_HANDLE_LENGTH / 2 else handle.copy()
        )
        grab = self._sim._gripper_caging_reward(
            action,
            grasp_point,
            object_reach_radius=0.01,
            obj_radius=0.015,
            pad_success_thresh=0.02,
            xz_thresh=0.01,
            medium_density=True,
        )
        in_place, success = SawyerNutAssemblyEnvV3._reward_pos(ring, PEG_TOP)
        reward = SUCCESS_REWARD if success else (2.0 * grab + 6.0 * in_place) * self._orientation_term()
        return float(reward), {"distance": float(np.linalg.norm(ring - PEG_TOP)), "is_success": bool(success)}

    def _orientation_term(self) -> float:
        """Meta-World's `1 - |q - q_ideal| / 0.4` (clipped at 0) with `|q - q_ideal| = 2 sin(θ/4)`
        for the tilt θ of the tool from lying flat, whatever its yaw and quaternion sign."""
        w, x, y, z = self.data.xquat[self._tool_body]
        cos_tilt = min(max(1.0 - 2.0 * (x * x + y * y), -1.0), 1.0)
        return max(1.0 - 2.0 * math.sin(math.acos(cos_tilt) / 4.0) / 0.4, 0.0)
