"""The task's world: the T and its target (PushT at the real-world scale), the ID and OOD
rectangles, the timing, the arm's workspace and limits, the top camera, and the MuJoCo scene
built from gym-aloha's vx300s model around them (docs/ALOHA_PUSHT.md)."""

from __future__ import annotations

import functools
import importlib.util
import math
from pathlib import Path

import mujoco
import numpy as np

SCALE = 0.225 / 150.0
"""Metres per PushT px: the paper's λ is 150 px in simulation and 0.225 m on the robot."""
T_BAR = (120 * SCALE, 30 * SCALE)
"""The T's bar, length x width in metres (PushT's 120 x 30 px)."""
T_STEM = (30 * SCALE, 90 * SCALE)
"""The T's stem, width x length in metres (PushT's 30 x 90 px)."""
T_HEIGHT = 0.03
"""Thickness of the T in metres (a 3D-printed block)."""
T_MASS = 0.2
"""Mass of the T in kg."""
T_FRICTION = 0.5
"""Sliding friction between the T and the table and fingers."""
_KEYPOINT_FROM_BAR_EDGE = (T_BAR[0] * T_BAR[1] * T_BAR[1] / 2 + T_STEM[0] * T_STEM[1] * (T_BAR[1] + T_STEM[1] / 2)) / (
    T_BAR[0] * T_BAR[1] + T_STEM[0] * T_STEM[1]
)
T_BOXES = (
    ((0.0, _KEYPOINT_FROM_BAR_EDGE - T_BAR[1] / 2), (T_BAR[0] / 2, T_BAR[1] / 2)),
    ((0.0, _KEYPOINT_FROM_BAR_EDGE - T_BAR[1] - T_STEM[1] / 2), (T_STEM[0] / 2, T_STEM[1] / 2)),
)
"""The T's two boxes in its body frame (origin the keypoint): (centre x, y), (half x, half y), m."""

TARGET = np.array([0.46, 0.0])
"""The keypoint's target on the table, metres: the centre of the ID rectangle (the paper does
not give it)."""
TARGET_YAW = 0.0
"""The target's orientation (drawn on the table; not scored)."""
SUCCESS_DISTANCE = 20 * SCALE
"""Success when the keypoint is within this many metres of the target (PushT's 20 px: 3 cm)."""
ID_LOW, ID_HIGH = np.array([0.31, -0.15]), np.array([0.61, 0.15])
"""The paper's in-distribution rectangle of T positions, metres."""
OOD_LOW, OOD_HIGH = np.array([0.2, -0.225]), np.array([0.71, 0.225])
"""The paper's OOD rectangle (the ID one excluded from it), metres."""

CONTROL_DT = 0.1
"""Seconds per env step (10 Hz, as PushT)."""
PHYSICS_DT = 0.02
"""MuJoCo's timestep in seconds (the contacts' time constant, 0.04 s, is twice it): the T only
slides and the arm is driven kinematically, so a coarse step is stable, and the env steps at
over 1,000 steps/s."""
SUBSTEPS = round(CONTROL_DT / PHYSICS_DT)
HORIZON = 300
"""Env steps per episode (30 s)."""

EE_HOME = np.array([0.2, 0.0, 0.12, math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])
"""The EE's start pose, the same in every episode: 20 cm in front of the base, 12 cm above the
table, pointing down (the gripper's x axis along world -z)."""
WORKSPACE_LOW = np.array([0.05, -0.45, 0.012])
WORKSPACE_HIGH = np.array([0.85, 0.45, 0.35])
"""Commanded EE positions are clamped into this box (metres); its floor keeps the fingertips
1.2 cm above the table."""
ARM_JOINTS = ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate")
JOINT_SPEED = 3.0
"""Joint speed limit in rad/s (the vx300s's servos: about 3 rad/s unloaded)."""
FINGER_RANGE = (0.021, 0.057)
"""Finger joint travel in metres (gym-aloha's model): normalised gripper 0 is closed, 1 open."""
PUSHER_OFFSET = 0.15
"""Distance in metres from the gripper link's origin to the pusher site between the fingertips,
along the gripper's x axis (the finger meshes end at 0.1537 m)."""

TIP_RADIUS = 0.009
"""Radius in metres of the capsule the closed fingertips collide as (the meshes' last 4 cm are
about 2 cm across); its end lies at the meshes' tip, 4 mm beyond the pusher site."""

TOP_CAMERA = (0.45, 0.0, 1.2)
"""Position of the `top` camera, metres: above the middle of the OOD rectangle, looking straight
down with world x up the image and world y to its left."""
TOP_FOVY = 45.0
"""The top camera's vertical field of view, degrees."""
RENDER_SIZE = (480, 640)
"""Height and width in pixels of `render`'s frames."""


def assets_dir() -> Path:
    """The folder of gym-aloha's MJCF and meshes, found without importing gym-aloha (whose
    package imports dm_control)."""
    spec = importlib.util.find_spec("gym_aloha")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError("gym-aloha is not installed: pip install gym-aloha==0.1.5 (its vx300s model)")
    return Path(next(iter(spec.submodule_search_locations))) / "assets"


def _scene_xml(assets: Path) -> str:
    boxes = "\n".join(
        f'<geom name="t_{name}" type="box" size="{h[0]} {h[1]} {T_HEIGHT / 2}" pos="{c[0]} {c[1]} 0" '
        f'friction="{T_FRICTION} 0.005 0.0001" rgba="0.4 0.6 0.9 1"/>'
        for name, (c, h) in zip(("bar", "stem"), T_BOXES)
    )
    target = "\n".join(
        f'<geom type="box" size="{h[0]} {h[1]} 0.0005" pos="{c[0]} {c[1]} 0" contype="0" conaffinity="0" '
        'rgba="0.2 0.8 0.2 0.4"/>'
        for c, h in T_BOXES
    )
    return f"""
<mujoco model="aloha_pusht">
  <compiler angle="radian" meshdir="{assets}" autolimits="true"/>
  <option timestep="{PHYSICS_DT}" gravity="0 0 -9.81"/>
  <include file="{assets / "vx300s_dependencies.xml"}"/>
  <worldbody>
    <light directional="true" pos="0 0 2" dir="0 0 -1"/>
    <geom name="table" type="plane" size="1 1 0.01" rgba="0.35 0.35 0.35 1" friction="{T_FRICTION} 0.005 0.0001"/>
    <camera name="top" pos="{TOP_CAMERA[0]} {TOP_CAMERA[1]} {TOP_CAMERA[2]}" xyaxes="0 -1 0 1 0 0" fovy="{TOP_FOVY}"/>
    <include file="{assets / "vx300s_left.xml"}"/>
    <body name="target" pos="{TARGET[0]} {TARGET[1]} 0" euler="0 0 {TARGET_YAW}">{target}</body>
    <body name="t_block" pos="{TARGET[0]} {TARGET[1]} {T_HEIGHT / 2}">
      <freejoint name="t_joint"/>
      <inertial pos="0 0 0" mass="{T_MASS}" diaginertia="{_t_inertia()}"/>
      {boxes}
    </body>
  </worldbody>
</mujoco>"""


def _t_inertia() -> str:
    """The diagonal inertia (kg m²) of the T about its keypoint, from its two boxes."""
    area = [4 * h[0] * h[1] for _, h in T_BOXES]
    total = sum(area)
    ixx = iyy = izz = 0.0
    for (c, h), a in zip(T_BOXES, area):
        m = T_MASS * a / total
        wx, wy, wz = 2 * h[0], 2 * h[1], T_HEIGHT
        ixx += m * (wy**2 + wz**2) / 12 + m * c[1] ** 2
        iyy += m * (wx**2 + wz**2) / 12 + m * c[0] ** 2
        izz += m * (wx**2 + wy**2) / 12 + m * (c[0] ** 2 + c[1] ** 2)
    return f"{ixx} {iyy} {izz}"


@functools.cache
def _compiled() -> mujoco.MjModel:
    """The scene, compiled once per process (each env gets its own MjData)."""
    spec = mujoco.MjSpec.from_string(_scene_xml(assets_dir()))
    arm = spec.body("vx300s_left")
    arm.pos = [0.0, 0.0, 0.0]
    gripper = spec.body("vx300s_left/gripper_link")
    gripper.add_site(name="pusher", pos=[PUSHER_OFFSET, 0.0, 0.0], size=[0.005] * 3)
    # The closed fingertips touch the T through one capsule along their last 5 cm: the convex
    # hulls MuJoCo collides the finger meshes by slope towards the tips, and a T pushed by them
    # is wedged under the fingers instead of sliding. No other link collides (none reaches the T).
    for geom in spec.geoms:
        if geom.name.startswith("vx300s_left/"):
            geom.contype, geom.conaffinity = 0, 0
    tip = gripper.add_geom(name="fingertips", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[TIP_RADIUS, 0.0, 0.0])
    tip.fromto = [PUSHER_OFFSET + 0.004 - TIP_RADIUS - 0.03, 0.0, 0.0, PUSHER_OFFSET + 0.004 - TIP_RADIUS, 0.0, 0.0]
    tip.friction = [T_FRICTION, 0.005, 0.0001]
    tip.rgba = [0.9, 0.3, 0.3, 0.5]
    return spec.compile()


def table_point(u: float, v: float, height: float = 0.0) -> np.ndarray:
    """`(2,)` the world `x, y` (metres) seen at the fractions `u` (rightwards) and `v`
    (downwards) of a `render` frame, on the horizontal plane `height` metres above the table."""
    half_height = (TOP_CAMERA[2] - height) * math.tan(math.radians(TOP_FOVY) / 2)
    half_width = half_height * RENDER_SIZE[1] / RENDER_SIZE[0]
    return np.array([TOP_CAMERA[0] + (1.0 - 2.0 * v) * half_height, TOP_CAMERA[1] - (2.0 * u - 1.0) * half_width])


def t_pose(x: float, y: float, yaw: float) -> np.ndarray:
    """The T's free-joint pose `(7,)` lying on the table with its keypoint at `x, y`."""
    half = 0.5 * math.remainder(yaw, 2 * math.pi)
    return np.array([x, y, T_HEIGHT / 2, math.cos(half), 0.0, 0.0, math.sin(half)])
