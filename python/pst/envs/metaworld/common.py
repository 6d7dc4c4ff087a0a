"""What the two Meta-World tasks share: the Sawyer's actuation, the cached hand reset, the
structured observation space and the quaternion helpers.

Both envs keep a stock Meta-World env as their simulator (its model, data, renderer and reward
helpers) but step and reset it themselves: the stock `step` recomputes a 39-number observation
(with a scipy quaternion conversion for PickPlace) and contact-based diagnostics that pst does
not use, and the stock `reset` ignores its seed, takes no pose and loops forever when a frozen
start lies near the goal.
"""

from __future__ import annotations

import abc
import copy
import math
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from metaworld.sawyer_xyz_env import SawyerXYZEnv

ACTION_SCALE = 0.01
"""Metres the mocap target moves per env step for a position command of 1 (Meta-World's)."""
FRAME_SKIP = 5
"""MuJoCo substeps of 2.5 ms per env step (Meta-World's): one env step is 12.5 ms."""
HAND_INIT = np.array([0.0, 0.6, 0.2])
"""The hand's start position in metres, the same for every episode (Meta-World's)."""
HAND_QUAT_DEFAULT = np.array([1.0, 0.0, 1.0, 0.0]) / math.sqrt(2.0)
"""Meta-World's fixed mocap quaternion `w, x, y, z`: the gripper pointing down, fingers
closing along world y. The EE orientation pst reports is relative to this one."""
HAND_RESET_STEPS = 50
"""Env steps Meta-World spends driving the hand to `HAND_INIT` at reset."""
OBJ_QPOS = slice(9, 16)
"""The object's free joint in `qpos`: position (3) and quaternion `w, x, y, z` (4)."""
OBJ_QVEL = slice(9, 15)

REACH_RADIUS = 0.84
"""Largest distance in metres, in the table plane, from the arm's base (the world origin) to
a grasp point the gripper can get low enough at: beyond it the hand stops 6-8 cm above the
table and grasps too high (measured with both experts at the OOD rectangles' back corners,
docs/METAWORLD.md). Starts whose grasp point lies farther are refused and never sampled."""

POSITION_BOUND = 5.0
"""Bound in metres of every position in the observation space (the table is ~1 m wide; the
bound only has to hold objects that fall off it)."""


_COMPILED: dict[tuple, mujoco.MjModel] = {}


class CompiledOnce:
    """Mixin for a stock Meta-World env class (put it first in the bases): its MuJoCo model is
    compiled once per process, from the env's XML through `_edit_spec`, and each instance gets a
    copy of it.

    Compiling is 95% of making an env (about 0.13 s; a copy takes 15 ms), and an evaluation
    makes one env per start in its worker processes. Each instance owns its copy, so envs may
    edit their model (goal sites, the peg) without affecting one another. An env made without a
    render mode gets a model without textures: they are 6 of PickPlace's 21 MB per copy and
    only drawn, so the physics is the same.
    """

    def __init__(self, *args: Any, render_mode: str | None = None, **kwargs: Any) -> None:
        self._textured = render_mode is not None  # read by _initialize_simulation, called below
        super().__init__(*args, render_mode=render_mode, **kwargs)  # type: ignore[call-arg]

    def _edit_spec(self, spec: mujoco.MjSpec) -> None:
        """Change the stock model before it is compiled (default: not at all)."""

    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        key = (type(self), self.fullpath, self.width, self.height, self._textured)  # type: ignore[attr-defined]
        if key not in _COMPILED:
            spec = mujoco.MjSpec.from_file(self.fullpath)  # type: ignore[attr-defined]
            self._edit_spec(spec)
            if not self._textured:
                for material in spec.materials:
                    material.textures = [""] * len(material.textures)
                for texture in list(spec.textures):
                    texture.delete()
            model = spec.compile()
            # gymnasium's MujocoEnv: grow the offscreen framebuffer to the render size.
            model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)  # type: ignore[attr-defined]
            model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)  # type: ignore[attr-defined]
            _COMPILED[key] = model
        model = copy.copy(_COMPILED[key])
        return model, mujoco.MjData(model)


def observation_space(n_entities: int, n_targets: int, n_extras: int) -> spaces.Dict:
    """The structured observation space: keys `ee (7,)`, `entities (K, 7)`, `targets (F, 3)`,
    `extras (E,)`, laid out as `pst.transforms.Observation` (positions in metres, quaternions
    `w, x, y, z` with qw >= 0)."""

    pose_low = np.array([-POSITION_BOUND] * 3 + [-1.0] * 4)
    return spaces.Dict(
        {
            "ee": spaces.Box(pose_low, -pose_low, dtype=np.float64),
            "entities": spaces.Box(
                np.tile(pose_low, (n_entities, 1)), np.tile(-pose_low, (n_entities, 1)), dtype=np.float64
            ),
            "targets": spaces.Box(-POSITION_BOUND, POSITION_BOUND, (n_targets, 3), dtype=np.float64),
            "extras": spaces.Box(0.0, 1.0, (n_extras,), dtype=np.float64),
        }
    )


class MetaWorldEnv(gym.Env[dict, np.ndarray], abc.ABC):
    """Base of pst's Meta-World envs: a stock Meta-World env as simulator, stepped by pst.

    Subclasses say which simulator they run (`_make_sim`), how an initial pose becomes a
    free-joint state (`_place`), how the mocap turns (`_mocap_quat`) and what they observe
    and score (`_observe`, `_evaluate`).

    Reset: `reset(seed=s)` seeds `np_random` (gymnasium's semantics), from which a start is
    drawn when no `options["object_pose"]` is given; an `object_pose` is taken exactly. The
    hand reset (50 steps to `HAND_INIT` with the object at its model default, as Meta-World
    does it) is simulated once and its full MuJoCo state restored at every later reset: every
    episode then starts bit-identically for the same pose, whatever ran before.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 80}

    pose_dim: int
    """Numbers in `options["object_pose"]`."""
    horizon: int
    """Env steps after which `step` reports `truncated` (the task's evaluation horizon)."""
    gripper_index: int
    """Index of the gripper command in the action (+1 closes)."""

    def __init__(self, hand_low: np.ndarray, hand_high: np.ndarray, render_mode: str | None = None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode: expected None or one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self._sim: SawyerXYZEnv = self._make_sim(render_mode)
        self.model, self.data = self._sim.model, self._sim.data
        self.hand_low, self.hand_high = np.asarray(hand_low, np.float64), np.asarray(hand_high, np.float64)
        self._hand_body = self.model.body("hand").id
        self._claws = (self.model.body("rightclaw").id, self.model.body("leftclaw").id)
        self._hand_state: np.ndarray | None = None
        self._hand_tcp: dict[str, np.ndarray] = {}
        self._steps = 0

    @abc.abstractmethod
    def _make_sim(self, render_mode: str | None) -> SawyerXYZEnv: ...

    @abc.abstractmethod
    def _check_pose(self, pose: np.ndarray) -> None:
        """ValueError if the initial pose cannot be placed."""

    @abc.abstractmethod
    def _sample_pose(self, rng: np.random.Generator) -> np.ndarray:
        """A start drawn from the task's ID distribution."""

    @abc.abstractmethod
    def _place(self, pose: np.ndarray) -> None:
        """Put the object at `pose` (writes `data.qpos[OBJ_QPOS]`) and set the simulator's
        reward bookkeeping for the episode."""

    @abc.abstractmethod
    def _mocap_quat(self, action: np.ndarray) -> np.ndarray:
        """The mocap quaternion `(4,)` for this step's action."""

    @abc.abstractmethod
    def _observe(self) -> dict[str, np.ndarray]:
        """The structured observation of the current state (fresh arrays)."""

    @abc.abstractmethod
    def _evaluate(self, action: np.ndarray) -> tuple[float, dict[str, Any]]:
        """Reward and info (`distance`, `is_success`, ...) of the current state."""

    # ---- reset ---------------------------------------------------------------------------

    def _reset_hand(self) -> None:
        if self._hand_state is None:
            mujoco.mj_resetData(self.model, self.data)
            self._sim.hand_init_pos = HAND_INIT.copy()
            self._sim._reset_hand(steps=HAND_RESET_STEPS)
            size = mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_INTEGRATION)
            self._hand_state = np.empty(size)
            mujoco.mj_getState(self.model, self.data, self._hand_state, mujoco.mjtState.mjSTATE_INTEGRATION)
            self._hand_tcp = {
                "init_tcp": self._sim.tcp_center.copy(),
                "init_left_pad": self._sim.get_body_com("leftpad").copy(),
                "init_right_pad": self._sim.get_body_com("rightpad").copy(),
            }
        else:
            mujoco.mj_setState(self.model, self.data, self._hand_state, mujoco.mjtState.mjSTATE_INTEGRATION)
        for name, value in self._hand_tcp.items():
            setattr(self._sim, name, value.copy())

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode; `options={"object_pose": pose}` places the object exactly.

        Returns the structured observation and an info dict with `distance`,
        `initial_distance` and `is_success`.
        """
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"object_pose"}
        if unknown:
            raise ValueError(f"options: unknown keys {sorted(unknown)}; the only option is 'object_pose'")
        if "object_pose" in options:
            pose = np.asarray(options["object_pose"], dtype=np.float64)
            if pose.shape != (self.pose_dim,) or not np.isfinite(pose).all():
                raise ValueError(
                    f"options['object_pose']: expected {self.pose_dim} finite numbers, got {options['object_pose']!r}"
                )
            self._check_pose(pose)
        else:
            pose = self._sample_pose(self.np_random)
        self._reset_hand()
        self.data.qvel[OBJ_QVEL] = 0.0
        self._place(pose)
        mujoco.mj_forward(self.model, self.data)
        self._steps = 0
        _, info = self._evaluate(np.zeros(self.action_space.shape or ()))
        self._initial_distance = info["distance"]
        info["initial_distance"] = self._initial_distance
        return self._observe(), info

    # ---- step ----------------------------------------------------------------------------

    def step(self, action: np.ndarray):
        """Apply one action (layout in the subclass) for 12.5 ms of simulated time.

        Never terminates; truncates once `horizon` steps have run since the reset.
        """
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape or not np.isfinite(a).all():
            raise ValueError(f"action: expected {self.action_space.shape} finite numbers, got {action!r}")
        data = self.data
        target = data.mocap_pos[0] + np.clip(a[:3], -1.0, 1.0) * ACTION_SCALE
        data.mocap_pos[0] = np.clip(target, self.hand_low, self.hand_high)
        data.mocap_quat[0] = self._mocap_quat(a)
        grip = min(max(a[self.gripper_index], -1.0), 1.0)
        data.ctrl[0], data.ctrl[1] = grip, -grip
        mujoco.mj_step(self.model, data, nstep=FRAME_SKIP)
        # mj_step leaves body poses at the start of its last substep; Meta-World recomputes them.
        mujoco.mj_forward(self.model, data)
        self._steps += 1
        reward, info = self._evaluate(a)
        info["initial_distance"] = self._initial_distance
        return self._observe(), reward, False, self._steps >= self.horizon, info

    # ---- shared observation pieces -------------------------------------------------------

    def _hand_pos(self) -> np.ndarray:
        return self.data.xpos[self._hand_body].copy()

    def _gripper_opening(self) -> float:
        """Finger distance / 0.1 m clipped to [0, 1] (Meta-World's `obs[3]`; 1 is open)."""
        right, left = self._claws
        return min(max(float(np.linalg.norm(self.data.xpos[right] - self.data.xpos[left])) / 0.1, 0.0), 1.0)

    def render(self):
        """An RGB frame `(H, W, 3)` uint8 from Meta-World's renderer (render_mode `rgb_array`)."""
        if self.render_mode is None:
            raise ValueError("render_mode: the env was made without one; pass render_mode='rgb_array'")
        return self._sim.render()

    def close(self) -> None:
        self._sim.close()
