"""`AlohaPushTEnv`, the gymnasium env of `pst/AlohaPushT-v0`: the actuation model, the
differential-IK step, the simulated tag tracker (`Realism`), and the action and observation
spaces."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from pst._native import DiffIk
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
    RENDER_SIZE,
    SUBSTEPS,
    SUCCESS_DISTANCE,
    T_HEIGHT,
    TARGET,
    WORKSPACE_HIGH,
    WORKSPACE_LOW,
    _compiled,
    t_pose,
)
from pst.transforms.rotations import QUAT_TOL, canonical_quat, positive_w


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
