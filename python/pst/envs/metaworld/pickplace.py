"""`pst/MetaWorldPickPlace-v0`: Meta-World's pick-place-v3 with a cube, a fixed goal and exact starts.

Changes to the stock task, all for the paper's setup:
- The object is a cube of half-width 2 cm instead of the cylinder of radius 2 cm and half-height
  2 cm (geom `objGeom` edited with `mujoco.MjSpec` at load time; its body keeps the explicit
  mass 0.75 kg and inertia, so nothing else in the model changes). It starts resting on the
  table (centre at z = 2 cm) with the identity orientation.
- The goal is fixed at `GOAL` = (0.1, 0.8, 0.2) m, Meta-World's default goal, 20 cm above the
  table; it is in the observation (stock Meta-World hides it).
- Reward: minus the cube's distance to the goal in metres. Success (Meta-World's): the cube
  within 7 cm of the goal.

Action `(4,)`: `dx, dy, dz` in [-1, 1] (the mocap target moves by 1 cm per unit, as in
Meta-World) and the gripper in [-1, 1] (+1 closes). The EE orientation is fixed.

Observation (`pst.transforms.Observation` layout, metres, quaternions `w, x, y, z`):
`ee (7,)` hand position and the identity quaternion (the hand keeps Meta-World's fixed
orientation; pst reports orientations relative to it), `entities (1, 7)` the cube's centre and
orientation, `targets (1, 3)` the goal, `extras (1,)` the gripper opening in [0, 1] (1 open).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from metaworld.envs.sawyer_pick_place_v3 import SawyerPickPlaceEnvV3

from pst.envs.metaworld.common import (
    HAND_QUAT_DEFAULT,
    OBJ_QPOS,
    REACH_RADIUS,
    CompiledOnce,
    MetaWorldEnv,
    observation_space,
)
from pst.transforms.rotations import canonical_quat

GOAL = np.array([0.1, 0.8, 0.2])
"""The fixed goal in metres (Meta-World's default `goal`)."""
CUBE_HALF_WIDTH = 0.02
"""Half the cube's edge in metres; the cylinder it replaces had radius and half-height 0.02."""
SUCCESS_RADIUS = 0.07
"""Meta-World's success threshold on the cube's distance to the goal, in metres."""
HORIZON = 200
"""Env steps per episode (2.5 s): the expert first succeeds within 125 on 100 seeded OOD starts."""

ID_LOW, ID_HIGH = np.array([-0.15, 0.48]), np.array([0.15, 0.62])
"""The in-distribution rectangle of cube positions `x, y` in metres (the paper's)."""
OOD_LOW, OOD_HIGH = np.array([-0.465, 0.40]), np.array([0.465, 0.70])
"""The OOD rectangle (the ID one excluded from it), less its two back corners beyond reach
(`within_reach`)."""
HAND_LOW, HAND_HIGH = np.array([-0.5, 0.40, 0.05]), np.array([0.5, 1.0, 0.5])
"""Limits of the mocap target in metres: Meta-World's; they already cover the OOD rectangle."""


def within_reach(pose: np.ndarray) -> np.ndarray:
    """`(...)` whether cube positions `(..., 2)` can be grasped: the expert's grasp point, 5 mm
    towards -x of the centre, within `REACH_RADIUS` of the arm's base."""
    pose = np.asarray(pose, dtype=np.float64)
    return np.hypot(pose[..., 0] - 0.005, pose[..., 1]) <= REACH_RADIUS


# metaworld's own bases disagree on __getstate__/__setstate__ (SawyerMocapBase, EzPickle).
class _CubePickPlaceSim(CompiledOnce, SawyerPickPlaceEnvV3):  # type: ignore[misc]
    """The stock env with the cylinder swapped for a cube, compiled once per process."""

    def _edit_spec(self, spec: mujoco.MjSpec) -> None:
        geom = spec.geom("objGeom")
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = [CUBE_HALF_WIDTH] * 3


class MetaWorldPickPlaceEnv(MetaWorldEnv):
    """Pick the cube up and hold it at the fixed goal; `reset(options={"object_pose": (x, y)})`
    puts the cube at `x, y` metres (within the OOD rectangle, which contains the ID one, and
    within reach).

    A reset without a pose draws the cube uniformly from the ID rectangle with `np_random`.
    """

    pose_dim = 2
    horizon = HORIZON
    gripper_index = 3

    def __init__(self, render_mode: str | None = None) -> None:
        super().__init__(HAND_LOW, HAND_HIGH, render_mode)
        self._sim._target_pos = GOAL.copy()
        self.model.site("goal").pos = GOAL
        self._obj_body = self.model.body("obj").id
        self.action_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float64)
        self.observation_space = observation_space(n_entities=1, n_targets=1, n_extras=1)
        self._ee_quat = np.array([1.0, 0.0, 0.0, 0.0])

    def _make_sim(self, render_mode: str | None) -> SawyerPickPlaceEnvV3:
        return _CubePickPlaceSim(render_mode=render_mode)

    def _check_pose(self, pose: np.ndarray) -> None:
        if np.any(pose < OOD_LOW) or np.any(pose > OOD_HIGH):
            raise ValueError(
                f"options['object_pose']: cube position {pose.tolist()} outside x in "
                f"[{OOD_LOW[0]}, {OOD_HIGH[0]}], y in [{OOD_LOW[1]}, {OOD_HIGH[1]}] m"
            )
        if not within_reach(pose):
            raise ValueError(f"options['object_pose']: cube position {pose.tolist()} is beyond the arm's reach")

    def _sample_pose(self, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(ID_LOW, ID_HIGH)

    def _place(self, pose: np.ndarray) -> None:
        self.data.qpos[OBJ_QPOS] = (pose[0], pose[1], CUBE_HALF_WIDTH, 1.0, 0.0, 0.0, 0.0)
        self._sim.obj_init_pos = np.array([pose[0], pose[1], CUBE_HALF_WIDTH])

    def _mocap_quat(self, action: np.ndarray) -> np.ndarray:
        return HAND_QUAT_DEFAULT

    def _observe(self) -> dict[str, np.ndarray]:
        d, b = self.data, self._obj_body
        return {
            "ee": np.concatenate((self._hand_pos(), self._ee_quat)),
            "entities": np.concatenate((d.xpos[b], canonical_quat(d.xquat[b])))[None],
            "targets": GOAL[None].copy(),
            "extras": np.array([self._gripper_opening()]),
        }

    def _evaluate(self, action: np.ndarray) -> tuple[float, dict[str, Any]]:
        distance = float(np.linalg.norm(self.data.xpos[self._obj_body] - GOAL))
        return -distance, {"distance": distance, "is_success": distance <= SUCCESS_RADIUS}
