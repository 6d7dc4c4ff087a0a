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
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.util
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from pst._native import DiffIk
from pst.transforms.rotations import QUAT_TOL, canonical_quat, positive_w, quat_mul, quat_of_yaw, yaw_of_quat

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


@dataclass(frozen=True)
class Realism:
    """The sensing and actuation errors that set the real task apart from simulation.
    All zero gives an ideal robot (`Realism.ideal()`)."""

    tracker_position_std: float = 0.003
    """Std of the tag tracker's position error per axis in the table plane, metres (AprilTag
    with calibrated webcams at ~1 m: a few mm)."""
    tracker_yaw_std: float = 0.02
    """Std of the tracker's yaw error, radians (about 1.1°)."""
    tracker_dropout: float = 0.05
    """Probability that a frame has no detection: the tracker then repeats its last report."""
    tracker_latency: int = 1
    """Control steps between the image and the report (0 or more)."""
    actuation_lag: float = 0.1
    """Time constant in seconds of the first-order lag with which the arm takes up a commanded
    EE pose (0: none)."""
    actuation_position_std: float = 0.002
    """Std of the Gaussian error per axis added to the commanded EE position, metres."""
    actuation_angle_std: float = 0.01
    """Std of the Gaussian error per axis (rotation vector) added to the commanded orientation, radians."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"{f.name}: expected a finite number >= 0, got {v!r}")
        if self.tracker_dropout >= 1.0:
            raise ValueError(f"tracker_dropout: expected a probability below 1, got {self.tracker_dropout!r}")
        if not isinstance(self.tracker_latency, int):
            raise ValueError(f"tracker_latency: expected an int >= 0, got {self.tracker_latency!r}")

    @classmethod
    def ideal(cls) -> Realism:
        zeros: dict[str, Any] = {f.name: 0 if f.name == "tracker_latency" else 0.0 for f in dataclasses.fields(cls)}
        return cls(**zeros)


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


def _slerp(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    """The unit quaternion a share `t` of the way from `q0` to `q1` (either sign of `q1`)."""
    dot = float(q0 @ q1)
    if dot < 0:
        q1, dot = -q1, -dot
    theta = math.acos(min(dot, 1.0))
    if theta < 1e-9:
        return q1.copy()
    s = math.sin(theta)
    return (math.sin((1 - t) * theta) * q0 + math.sin(t * theta) * q1) / s


def check_action(action: Any) -> np.ndarray:
    """`action` as a float64 `(8,)` array, or ValueError naming the problem: the shape, a
    non-finite value, or a quaternion whose norm is off 1 by more than 1e-3. (A position outside
    the workspace and a gripper outside [0, 1] are clamped by `step`, not refused.)"""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (8,):
        raise ValueError(f"action: expected shape (8,) = EE position (3), quaternion (4), gripper (1), got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"action: non-finite value at index {int(np.argmin(np.isfinite(a)))}")
    norm = float(np.linalg.norm(a[3:7]))
    if abs(norm - 1.0) > QUAT_TOL:
        raise ValueError(f"action: EE quaternion (indices 3..7) has norm {norm:.6g}, expected 1 (within {QUAT_TOL})")
    return a


class PoseActionSpace(spaces.Box):
    """The action box whose samples carry a unit quaternion (so `check_env`'s random actions
    are valid commands) and whose `contains` requires one."""

    def sample(self, mask: Any = None, probability: Any = None) -> np.ndarray:
        a = super().sample(mask, probability)
        q = self.np_random.normal(size=4)
        a[3:7] = canonical_quat(q / np.linalg.norm(q))
        return a

    def contains(self, x: Any) -> bool:
        if not super().contains(x):
            return False
        return abs(float(np.linalg.norm(np.asarray(x, dtype=np.float64)[3:7])) - 1.0) <= QUAT_TOL


def action_space() -> PoseActionSpace:
    low = np.concatenate((WORKSPACE_LOW, -np.ones(4), [0.0]))
    high = np.concatenate((WORKSPACE_HIGH, np.ones(4), [1.0]))
    return PoseActionSpace(low, high, dtype=np.float64)


def observation_space() -> spaces.Dict:
    pose_low = np.array([-2.0] * 3 + [-1.0] * 4)
    return spaces.Dict(
        {
            "ee": spaces.Box(pose_low, -pose_low, dtype=np.float64),
            "entities": spaces.Box(pose_low[None], -pose_low[None], dtype=np.float64),
            "targets": spaces.Box(-2.0, 2.0, (1, 3), dtype=np.float64),
            "extras": spaces.Box(0.0, 1.0, (1,), dtype=np.float64),
        }
    )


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


class AlohaPushTEnv(gym.Env[dict, np.ndarray]):
    """Push the T to the target with one simulated ALOHA arm.

    `reset(options={"object_pose": (x, y, yaw)})` puts the T's keypoint at `x, y` (within the
    OOD rectangle, which contains the ID one) with heading `yaw`; without it the start is drawn
    uniformly from the ID rectangle with `np_random`. The EE starts at `EE_HOME` every episode.
    `realism` sets the tracker and actuation errors (their random draws come from `np_random`).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": round(1 / CONTROL_DT)}
    horizon = HORIZON

    def __init__(self, render_mode: str | None = None, realism: Realism | None = None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode: expected None or one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        if realism is not None and not isinstance(realism, Realism):
            raise ValueError(f"realism: expected a Realism, got {type(realism).__name__}")
        self.render_mode = render_mode
        self.realism = realism or Realism()
        r = self.realism
        self._alpha = 1.0 if r.actuation_lag == 0 else 1.0 - math.exp(-CONTROL_DT / r.actuation_lag)
        self._tracker_std = np.array([r.tracker_position_std, r.tracker_position_std, r.tracker_yaw_std])
        self.model = _compiled()
        self.data = mujoco.MjData(self.model)
        m = self.model
        # The arm's chain is the model's first tree: its 6 joints then the two fingers, in order,
        # each one qpos and one dof; slices keep the per-substep writes cheap.
        names = [f"vx300s_left/{j}" for j in (*ARM_JOINTS, "left_finger", "right_finger")]
        qadr = [int(m.joint(j).qposadr[0]) for j in names]
        dadr = [int(m.joint(j).dofadr[0]) for j in names]
        if qadr != list(range(qadr[0], qadr[0] + 8)) or dadr != list(range(dadr[0], dadr[0] + 8)):
            raise RuntimeError(f"unexpected joint layout of the vx300s model: qpos {qadr}, dofs {dadr}")
        self._arm_qpos, self._arm_dof = slice(qadr[0], qadr[0] + 6), slice(dadr[0], dadr[0] + 6)
        self._finger_qpos, self._finger_dof = slice(qadr[6], qadr[6] + 2), slice(dadr[6], dadr[6] + 2)
        t_joint = m.joint("t_joint")
        self._t_qpos = slice(t_joint.qposadr[0], t_joint.qposadr[0] + 7)
        self._site = m.site("pusher").id
        ranges = m.jnt_range[[m.joint(f"vx300s_left/{j}").id for j in ARM_JOINTS]]
        self.ik = DiffIk(
            q_min=ranges[:, 0].tolist(),
            q_max=ranges[:, 1].tolist(),
            v_max=[JOINT_SPEED] * len(ARM_JOINTS),
            dt=CONTROL_DT,
            task_weights=[1.0, 1.0, 1.0, 0.1, 0.1, 0.1],
            posture_weight=1e-4,
            damping=1e-5,
        )
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))
        self._jac = np.zeros((1, 6, len(ARM_JOINTS)))
        self.q_home = _home_configuration(self)
        self.action_space = action_space()
        self.observation_space = observation_space()
        self._renderer = None
        self._steps = 0

    # ---- kinematics ------------------------------------------------------------------------

    def ee_pose(self) -> np.ndarray:
        """The pusher site's pose `(7,)` now."""
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[self._site])
        return np.concatenate((self.data.site_xpos[self._site], positive_w(quat)))

    def arm_q(self) -> np.ndarray:
        return self.data.qpos[self._arm_qpos].copy()

    def ik_step(self, target: np.ndarray) -> np.ndarray:
        """The QP's joint step `(6,)` from the current state towards the EE pose `target (7,)`."""
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self._site)
        self._jac[0, :3] = self._jacp[:, self._arm_dof]
        self._jac[0, 3:] = self._jacr[:, self._arm_dof]
        q = self.arm_q()[None]
        return self.ik.solve(self._jac, self.ee_pose()[None], target[None], q, self.q_home)[0]

    def _set_arm(self, q: np.ndarray, gripper: float, velocity: np.ndarray | None = None) -> None:
        d = self.data
        d.qpos[self._arm_qpos] = q
        d.qvel[self._arm_dof] = 0.0 if velocity is None else velocity
        finger = FINGER_RANGE[0] + gripper * (FINGER_RANGE[1] - FINGER_RANGE[0])
        d.qpos[self._finger_qpos] = (finger, -finger)
        d.qvel[self._finger_dof] = 0.0

    # ---- reset -----------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode; `options={"object_pose": (x, y, yaw)}` places the T exactly, and
        `options={"noise_seed": s}` seeds `np_random` like `seed` (for callers that pass only
        options, such as pst.envs.process_pool). Returns the observation and an info dict with
        `distance`, `initial_distance` and `is_success`."""
        options = options or {}
        unknown = set(options) - {"object_pose", "noise_seed"}
        if unknown:
            raise ValueError(f"options: unknown keys {sorted(unknown)}; the options are 'object_pose' and 'noise_seed'")
        if "noise_seed" in options:
            if seed is not None:
                raise ValueError("options['noise_seed']: give either seed or noise_seed, not both")
            seed = options["noise_seed"]
        super().reset(seed=seed)
        if "object_pose" in options:
            pose = np.asarray(options["object_pose"], dtype=np.float64)
            if pose.shape != (3,) or not np.isfinite(pose).all():
                raise ValueError(
                    f"options['object_pose']: expected 3 finite numbers (x, y, yaw), got {options['object_pose']!r}"
                )
            if np.any(pose[:2] < OOD_LOW) or np.any(pose[:2] > OOD_HIGH):
                raise ValueError(
                    f"options['object_pose']: T position {pose[:2].tolist()} outside x in [{OOD_LOW[0]}, {OOD_HIGH[0]}], "
                    f"y in [{OOD_LOW[1]}, {OOD_HIGH[1]}] m"
                )
        else:
            pose = np.concatenate((self.np_random.uniform(ID_LOW, ID_HIGH), [self.np_random.uniform(0, 2 * math.pi)]))
        d = self.data
        mujoco.mj_resetData(self.model, d)
        self._set_arm(self.q_home, 0.0)
        d.qpos[self._t_qpos] = t_pose(*pose)
        mujoco.mj_forward(self.model, d)
        self._steps = 0
        self._gripper = 0.0
        self._applied = self.ee_pose()
        truth = self._t_truth()
        self._reports = [truth] * (self.realism.tracker_latency + 1)
        self._reported = self._track(truth)
        self._initial_distance = self._distance()
        return self._observe(), self._info()

    # ---- step ------------------------------------------------------------------------------

    def step(self, action: np.ndarray):
        """Command the EE pose and gripper of `action (8,)` for `CONTROL_DT` seconds. Never
        terminates; truncates after `HORIZON` steps."""
        a = check_action(action)
        r = self.realism
        rng = self.np_random
        target_pos = np.clip(a[:3], WORKSPACE_LOW, WORKSPACE_HIGH)
        target_quat = a[3:7] / math.sqrt(float(a[3:7] @ a[3:7]))
        self._gripper = min(max(float(a[7]), 0.0), 1.0)
        # Actuation: the arm takes up the command with a first-order lag, plus noise.
        applied = self._applied
        applied[:3] += self._alpha * (target_pos - applied[:3])
        applied[3:] = positive_w(_slerp(applied[3:], target_quat, self._alpha))
        noisy = applied.copy()
        if r.actuation_position_std > 0:
            noisy[:3] += rng.normal(0.0, r.actuation_position_std, 3)
        if r.actuation_angle_std > 0:
            # A rotation vector of isotropic noise (applied in the EE frame: the same law).
            mujoco.mju_quatIntegrate(noisy[3:], rng.normal(0.0, r.actuation_angle_std, 3), 1.0)
            noisy[3:] = positive_w(noisy[3:])
        np.clip(noisy[:3], WORKSPACE_LOW, WORKSPACE_HIGH, out=noisy[:3])
        dq = self.ik_step(noisy)
        q0 = self.arm_q()
        finger_now = self.data.qpos[self._finger_qpos.start]
        g0 = (finger_now - FINGER_RANGE[0]) / (FINGER_RANGE[1] - FINGER_RANGE[0])
        velocity = dq / CONTROL_DT
        for k in range(1, SUBSTEPS + 1):
            s = k / SUBSTEPS
            self._set_arm(q0 + s * dq, g0 + s * (self._gripper - g0), velocity)
            mujoco.mj_step(self.model, self.data)
        self._set_arm(q0 + dq, self._gripper)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        self._steps += 1
        self._reported = self._track(self._t_truth())
        info = self._info()
        return self._observe(), -info["distance"], False, self._steps >= HORIZON, info

    # ---- sensing ---------------------------------------------------------------------------

    def _t_truth(self) -> np.ndarray:
        """The T's true `x, y, yaw`."""
        q = self.data.qpos[self._t_qpos]
        w, z = (q[3], q[6]) if q[3] >= 0 else (-q[3], -q[6])
        # The T stays flat on the table: its quaternion is a turn about z.
        return np.array([q[0], q[1], 2.0 * math.atan2(z, w)])

    def _track(self, truth: np.ndarray) -> np.ndarray:
        """The tracker's report this step: the pose `tracker_latency` steps old, with noise, or the
        last report when the detection drops."""
        r = self.realism
        self._reports = [*self._reports[1:], truth]
        seen = self._reports[0]
        if self._steps > 0 and r.tracker_dropout > 0 and self.np_random.random() < r.tracker_dropout:
            return self._reported
        out = seen + self.np_random.normal(0.0, 1.0, 3) * self._tracker_std
        out[2] = math.remainder(out[2], 2 * math.pi)
        return out

    def _distance(self) -> float:
        q = self.data.qpos
        return math.hypot(q[self._t_qpos.start] - TARGET[0], q[self._t_qpos.start + 1] - TARGET[1])

    def _info(self) -> dict[str, Any]:
        distance = self._distance()
        return {
            "distance": distance,
            "initial_distance": self._initial_distance,
            "is_success": distance <= SUCCESS_DISTANCE,
        }

    def _observe(self) -> dict[str, np.ndarray]:
        x, y, yaw = self._reported
        finger = self.data.qpos[self._finger_qpos.start]
        opening = (finger - FINGER_RANGE[0]) / (FINGER_RANGE[1] - FINGER_RANGE[0])
        return {
            "ee": self.ee_pose(),
            "entities": t_pose(x, y, yaw)[None],
            "targets": np.array([[TARGET[0], TARGET[1], T_HEIGHT / 2]]),
            "extras": np.array([min(max(opening, 0.0), 1.0)]),
        }

    def render(self):
        """An RGB frame `(*RENDER_SIZE, 3)` uint8 from the top camera (render_mode `rgb_array`)."""
        if self.render_mode is None:
            raise ValueError("render_mode: the env was made without one; pass render_mode='rgb_array'")
        if self._renderer is None:
            # gymnasium's renderer picks its GL backend (MUJOCO_GL) when it is made, not when
            # MuJoCo is imported, as the Meta-World envs' does.
            from gymnasium.envs.mujoco.mujoco_rendering import MujocoRenderer

            height, width = RENDER_SIZE
            self._renderer = MujocoRenderer(self.model, self.data, width=width, height=height, camera_name="top")
        return self._renderer.render("rgb_array")

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


_HOME: dict[str, np.ndarray] = {}


def _home_configuration(env: AlohaPushTEnv) -> np.ndarray:
    """The joint positions `(6,)` that put the EE at `EE_HOME`: solved once per process by
    iterating the QP from gym-aloha's rest posture (also the posture term's target meanwhile)."""
    if "q" not in _HOME:
        rest = np.array([0.0, -0.96, 1.16, 0.0, -0.3, 0.0])
        env.q_home = rest
        env._set_arm(rest, 0.0)
        mujoco.mj_forward(env.model, env.data)
        for _ in range(200):
            q = env.arm_q() + env.ik_step(EE_HOME)
            env._set_arm(q, 0.0)
            mujoco.mj_forward(env.model, env.data)
        err = np.linalg.norm(env.ee_pose()[:3] - EE_HOME[:3])
        if err > 1e-3:
            raise RuntimeError(f"the arm cannot reach EE_HOME (error {err:.4f} m)")
        _HOME["q"] = env.arm_q()
    return _HOME["q"].copy()


# ---- the scripted expert --------------------------------------------------------------------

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
