"""`pst/AlohaPushT-v0`: the paper's real-robot PushT, simulated: one ALOHA arm (ViperX vx300s)
pushes a T block on a table to a fixed target, with a simulated tag tracker and actuation error.

Lengths are metres, angles radians, quaternions `w, x, y, z` (qw >= 0). The world frame is the
arm's base frame: x forward, y left, z up, the table top at z = 0 (docs/ALOHA_PUSHT.md).

Model: the vx300s MJCF and meshes of the `gym-aloha` package (Apache-2.0), loaded from its
installed files; the scene around it (table, T, target) is pst's. The T is PushT's at the
real-world scale the paper's λ implies (`SCALE`): its body origin is its keypoint (area
centroid), the bar along body x at +y.

Control, each step of `CONTROL_DT`: the commanded EE pose (action) is clamped into the
workspace, passes the actuation model (first-order lag and Gaussian noise), and one
differential-IK QP (`pst._native.DiffIk`, Clarabel) turns it into a joint step within the joint
position and speed limits. The joints follow that step exactly (linearly over the physics
substeps): the servo loop is taken as ideal, the actuation error is the explicit model. Only the
T is a free body; it is pushed through MuJoCo contacts with the fingers.

Action `(8,)`: EE position (3), EE orientation quaternion (4, unit within 1e-3), normalised
gripper position in [0, 1] (1 open). The EE is the `pusher` site between the fingertips.

Observation (`pst.transforms.Observation` layout): `ee (7,)` the EE pose (proprioception, exact),
`entities (1, 7)` the T's pose as the tag tracker reports it, `targets (1, 3)` the target,
`extras (1,)` the gripper opening in [0, 1].

Reward: minus the distance in metres of the T's keypoint (true pose) from the target. Success:
that distance at most `SUCCESS_DISTANCE` (the T's orientation is not scored: the paper's
real-world metrics are distances).

The modules: `scene` (the T, the target, the rectangles, the timing, the arm's limits, the
camera, the MuJoCo model), `env` (`AlohaPushTEnv`, `Realism`, the action checks and spaces),
`scripted` (the scripted expert). Every public name is importable from this package.
"""

from pst.envs.aloha_pusht.env import (
    AlohaPushTEnv,
    PoseActionSpace,
    Realism,
    action_space,
    check_action,
    observation_space,
)
from pst.envs.aloha_pusht.scene import (
    ARM_JOINTS,
    CONTROL_DT,
    EE_HOME,
    FINGER_RANGE,
    HORIZON,
    ID_HIGH,
    ID_LOW,
    JOINT_SPEED,
    OOD_HIGH,
    OOD_LOW,
    PHYSICS_DT,
    PUSHER_OFFSET,
    RENDER_SIZE,
    SCALE,
    SUBSTEPS,
    SUCCESS_DISTANCE,
    T_BAR,
    T_BOXES,
    T_FRICTION,
    T_HEIGHT,
    T_MASS,
    T_STEM,
    TARGET,
    TARGET_YAW,
    TIP_RADIUS,
    TOP_CAMERA,
    TOP_FOVY,
    WORKSPACE_HIGH,
    WORKSPACE_LOW,
    assets_dir,
    t_pose,
    table_point,
)
from pst.envs.aloha_pusht.scripted import (
    APPROACH,
    LINE_TOLERANCE,
    MOVE_STEP,
    OVERRUN,
    PITCH_FAR,
    PITCH_NEAR,
    PUSH_STEP,
    REACH_FAR,
    REACH_NEAR,
    STOP_DISTANCE,
    Z_CLEAR,
    Z_PUSH,
    expert,
    expert_orientation,
)

__all__ = [
    "SCALE",
    "T_BAR",
    "T_STEM",
    "T_HEIGHT",
    "T_MASS",
    "T_FRICTION",
    "T_BOXES",
    "TARGET",
    "TARGET_YAW",
    "SUCCESS_DISTANCE",
    "ID_LOW",
    "ID_HIGH",
    "OOD_LOW",
    "OOD_HIGH",
    "CONTROL_DT",
    "PHYSICS_DT",
    "SUBSTEPS",
    "HORIZON",
    "EE_HOME",
    "WORKSPACE_LOW",
    "WORKSPACE_HIGH",
    "ARM_JOINTS",
    "JOINT_SPEED",
    "FINGER_RANGE",
    "PUSHER_OFFSET",
    "TIP_RADIUS",
    "TOP_CAMERA",
    "TOP_FOVY",
    "RENDER_SIZE",
    "assets_dir",
    "table_point",
    "t_pose",
    "Realism",
    "check_action",
    "PoseActionSpace",
    "action_space",
    "observation_space",
    "AlohaPushTEnv",
    "PUSH_STEP",
    "MOVE_STEP",
    "Z_PUSH",
    "Z_CLEAR",
    "APPROACH",
    "LINE_TOLERANCE",
    "OVERRUN",
    "STOP_DISTANCE",
    "PITCH_NEAR",
    "PITCH_FAR",
    "REACH_NEAR",
    "REACH_FAR",
    "expert_orientation",
    "expert",
]
