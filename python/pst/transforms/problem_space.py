"""The problem spaces of the paper: the baseline P and the transformations T1 and T2.

A `ProblemSpace` turns a world-frame observation history (`Observation` with leading
shape `(B, T_X)`) into the network's input `(B, D_in)`, a world-frame action chunk
`(B, T_A, D_a)` into the network's target `(B, T_A, D_out)`, and a predicted target back
into world-frame actions for execution. Conventions, layouts and a worked example are in
docs/PROBLEM_SPACES.md.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from typing import Any, Literal, get_args

import numpy as np

from pst import _native
from pst.transforms.observation import Observation
from pst.transforms.rotations import QUAT_TOL, positive_w, quat_conj, quat_mul, quat_of_yaw, wrap_angle, yaw_of_quat

Kind = Literal["P", "T1", "T2"]
Dim = Literal[2, 3]
Frame = Literal["translation", "yaw", "full"]
ActionKind = Literal["absolute", "delta", "velocity"]
Rotation = Literal["sincos", "quat", "rot6d"]
_MIN_PRED_QUAT_NORM = 1e-6
"""Predicted quaternions are normalised before use; below this norm no rotation can be read off."""
_NAME_FIELDS = ("entity_names", "target_names", "extra_names", "action_extra_names")


def _check_array(name: str, a: Any, shape: tuple[int | None, ...], expected: str) -> np.ndarray:
    """`a` as a C-contiguous float64 array of `shape` (None matches any size), all finite;
    ValueError otherwise. The Rust functions read C-contiguous arrays without copying."""
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, arr.shape)):
        raise ValueError(f"{name}: expected shape {expected}, got {arr.shape}")
    finite = np.isfinite(arr)
    if not finite.all():
        row = np.argwhere(~finite)[0]
        raise ValueError(f"{name}: non-finite value at index {tuple(int(i) for i in row)}")
    return arr


def _check_unit_quats(name: str, q: np.ndarray) -> None:
    """ValueError naming the first `(..., 4)` quaternion whose norm is off 1 by more than `QUAT_TOL`."""
    n2 = np.einsum("...i,...i->...", q, q)
    bad = (n2 < (1.0 - QUAT_TOL) ** 2) | (n2 > (1.0 + QUAT_TOL) ** 2)
    if bad.any():
        row = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name}: quaternion at index {row} has norm {np.linalg.norm(q[row]):.6g}, expected 1")


@dataclass(frozen=True)
class ColumnPool:
    """Input columns that share one normalisation (`pst.policies.Normalizer.fit`): their
    statistics pooled, over the rows where the `weights` columns (one per column, 0 or 1) are 1
    when given; or, with `identity`, left as they are."""

    columns: tuple[int, ...]
    weights: tuple[int, ...] | None = None
    identity: bool = False

    def __post_init__(self) -> None:
        if self.weights is not None and len(self.weights) != len(self.columns):
            raise ValueError(f"weights: expected one per column ({len(self.columns)}), got {len(self.weights)}")


@dataclass(frozen=True)
class ProblemSpace:
    """The space a policy learns in: P (world frame), T1 (EE frame) or T2 (EE frame, λ-ball).

    Attributes:
        kind: `P` keeps world coordinates; `T1` expresses everything in the frame of the most
            recent EE pose of the history; `T2` is T1 followed by projecting every position
            feature (entities, targets and the history's EE positions) onto the λ-ball.
        dim: 2 for SE(2) (poses `x, y, theta`), 3 for SE(3) (poses `x, y, z, qw, qx, qy, qz`).
        frame: which part of the EE pose defines the frame. `translation`: the EE position
            only (its orientation is fixed or meaningless, as for a point mass; it is not a
            feature in any kind). `yaw` (dim 3 only): the EE position and its heading about
            world z. `full`: the whole EE pose.
        action: `absolute` (the next EE pose or position), `delta` (offset to the current EE
            position) or `velocity`. See docs/PROBLEM_SPACES.md for the command layout.
        entity_names: one name per moving entity, in the order of `obs.entities` (K = len).
        target_names: one name per fixed task point, in the order of `obs.targets` (F = len).
        extra_names: one name per pass-through observation scalar, `obs.extras` (E = len).
        action_extra_names: one name per pass-through scalar after the EE command (gripper).
        lam: λ of T2, in the task's length unit; required (> 0) for T2, None otherwise.
        history: T_X, the number of observation steps (>= 1).
        chunk: T_A, the number of actions per prediction (>= 1).
        rotation: how orientations become features: `sincos` (dim 2: cos θ, sin θ), `quat`
            (dim 3: `qw, qx, qy, qz` with qw >= 0) or `rot6d` (dim 3: the first two columns of R).
    """

    kind: Kind
    dim: Dim
    frame: Frame
    action: ActionKind
    entity_names: tuple[str, ...]
    target_names: tuple[str, ...] = ()
    extra_names: tuple[str, ...] = ()
    action_extra_names: tuple[str, ...] = ()
    lam: float | None = None
    history: int = 1
    chunk: int = 1
    rotation: Rotation = "sincos"

    def __post_init__(self) -> None:
        for name, choices in (
            ("kind", get_args(Kind)),
            ("dim", get_args(Dim)),
            ("frame", get_args(Frame)),
            ("action", get_args(ActionKind)),
            ("rotation", get_args(Rotation)),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or value not in choices or type(value) is not type(choices[0]):
                raise ValueError(f"{name}: expected one of {choices}, got {value!r}")
        if self.frame == "yaw" and self.dim != 3:
            raise ValueError("frame: 'yaw' needs dim=3 (in SE(2) the full frame is the yaw frame)")
        if self.dim == 2 and self.rotation != "sincos":
            raise ValueError(f"rotation: dim=2 orientations are fed as 'sincos', got {self.rotation!r}")
        if self.dim == 3 and self.rotation == "sincos":
            raise ValueError("rotation: dim=3 orientations are fed as 'quat' or 'rot6d', got 'sincos'")
        if self.kind == "T2":
            # numpy's scalars too (np.float32(150), np.int64(150)): a λ read from an array is common.
            if isinstance(self.lam, (bool, np.bool_)) or not isinstance(self.lam, numbers.Real):
                raise ValueError(f"lam: T2 needs a real number lam > 0, got {type(self.lam).__name__} {self.lam!r}")
            if not math.isfinite(self.lam) or self.lam <= 0:
                raise ValueError(f"lam: T2 needs a finite lam > 0, got {self.lam!r}")
        elif self.lam is not None:
            raise ValueError(f"lam: only T2 takes lam; {self.kind} needs lam=None, got {self.lam!r}")
        for name in ("history", "chunk"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {value!r}")
        # Input and action columns are named separately, so an observed and a commanded
        # "gripper" may share a name.
        obs_seen: set[str] = {"ee"}
        action_seen: set[str] = set()
        for group in _NAME_FIELDS:
            names = getattr(self, group)
            seen = action_seen if group == "action_extra_names" else obs_seen
            if not isinstance(names, tuple):
                raise ValueError(f"{group}: expected a tuple of str, got {type(names).__name__}")
            for n in names:
                if not isinstance(n, str) or not n or any(c in n for c in ".[] "):
                    raise ValueError(f"{group}: names must be non-empty str without '.', '[', ']' or spaces, got {n!r}")
                if n in seen:
                    raise ValueError(f"{group}: name {n!r} is used twice (or is the reserved 'ee')")
                seen.add(n)

    # ---- sizes -------------------------------------------------------------------------

    @property
    def pose_dim(self) -> int:
        """Numbers per pose: 3 (SE(2)) or 7 (SE(3))."""
        return 3 if self.dim == 2 else 7

    @property
    def drops_ee(self) -> bool:
        """Whether the EE's own pose is left out of the input: under T1/T2 with T_X = T_A = 1
        it is the identity in its own frame."""
        return self.kind != "P" and self.history == 1 and self.chunk == 1

    @property
    def command_dim(self) -> int:
        """Numbers in the EE command at the front of an action."""
        if self.frame == "translation":
            return self.dim
        if self.frame == "yaw":
            return 4
        if self.dim == 2:
            return 3
        return 6 if self.action == "velocity" else 7

    @property
    def action_dim(self) -> int:
        """D_a = D_out: the EE command followed by the pass-through action extras."""
        return self.command_dim + len(self.action_extra_names)

    @property
    def step_dim(self) -> int:
        """Input features per history step; `x.reshape(B, T_X, step_dim)` gives one token per step."""
        return len(self._step_feature_names(""))

    @property
    def input_dim(self) -> int:
        """D_in = T_X * step_dim."""
        return self.history * self.step_dim

    def input_pools(self) -> tuple[ColumnPool, ...]:
        """Input columns normalised together (none here: every column on its own)."""
        return ()

    # ---- names -------------------------------------------------------------------------

    def _rot_names(self) -> tuple[str, ...]:
        if self.rotation == "sincos":
            return ("cos_theta", "sin_theta")
        if self.rotation == "quat":
            return ("qw", "qx", "qy", "qz")
        return ("r00", "r10", "r20", "r01", "r11", "r21")

    def _step_feature_names(self, suffix: str) -> list[str]:
        pos = ("x", "y", "z")[: self.dim]
        names: list[str] = []
        if not self.drops_ee:
            ee_parts = pos if self.frame == "translation" else pos + self._rot_names()
            names += [f"ee{suffix}.{p}" for p in ee_parts]
        for e in self.entity_names:
            names += [f"{e}{suffix}.{p}" for p in pos + self._rot_names()]
        for t in self.target_names:
            names += [f"{t}{suffix}.{p}" for p in pos]
        names += [f"{x}{suffix}" for x in self.extra_names]
        return names

    @property
    def feature_names(self) -> tuple[str, ...]:
        """One name per input column, `D_in` in all: oldest history step first, the current
        step's names unsuffixed (`block.x`), older ones suffixed (`ee[t-1].x`)."""
        names: list[str] = []
        for i in range(self.history):
            k = self.history - 1 - i
            names += self._step_feature_names(f"[t-{k}]" if k else "")
        return tuple(names)

    @property
    def action_names(self) -> tuple[str, ...]:
        """One name per target column (`D_out`), the same for every chunk step."""
        pos = ("x", "y", "z")[: self.dim]
        if self.action == "absolute":
            lin = tuple(f"ee.{p}" for p in pos)
        elif self.action == "delta":
            lin = tuple(f"ee.d{p}" for p in pos)
        else:
            lin = tuple(f"ee.v{p}" for p in pos)
        if self.frame == "translation":
            ang: tuple[str, ...] = ()
        elif self.frame == "yaw":
            ang = ("ee.yaw",)
        elif self.dim == 2:
            ang = {"absolute": ("ee.theta",), "delta": ("ee.dtheta",), "velocity": ("ee.omega",)}[self.action]
        elif self.action == "velocity":
            ang = ("ee.wx", "ee.wy", "ee.wz")
        else:
            prefix = "ee.d" if self.action == "delta" else "ee."
            ang = tuple(f"{prefix}{c}" for c in ("qw", "qx", "qy", "qz"))
        return lin + ang + self.action_extra_names

    # ---- checks ------------------------------------------------------------------------

    def _check_obs(self, obs: Observation) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        T, d, pd = self.history, self.dim, self.pose_dim
        K, F, E = len(self.entity_names), len(self.target_names), len(self.extra_names)
        ee = _check_array("obs.ee", obs.ee, (None, T, pd), f"(B, T_X={T}, {pd})")
        B = ee.shape[0]
        ent = _check_array("obs.entities", obs.entities, (B, T, K, pd), f"(B={B}, T_X={T}, K={K}, {pd})")
        tgt = _check_array("obs.targets", obs.targets, (B, T, F, d), f"(B={B}, T_X={T}, F={F}, {d})")
        ext = _check_array("obs.extras", obs.extras, (B, T, E), f"(B={B}, T_X={T}, E={E})")
        if d == 3:
            _check_unit_quats("obs.ee", ee[..., 3:])
            _check_unit_quats("obs.entities", ent[..., 3:])
        return ee, ent, tgt, ext

    def _check_chunk(self, name: str, a: Any, batch: int) -> np.ndarray:
        shape = (batch, self.chunk, self.action_dim)
        return _check_array(name, a, shape, f"(B={batch}, T_A={self.chunk}, D_a={self.action_dim})")

    # ---- the frame ---------------------------------------------------------------------

    def _frame(self, ee_now: np.ndarray) -> np.ndarray:
        """`(B, pose_dim)` the frame E of T1/T2 from the current EE pose `(B, pose_dim)`:
        its position, and its orientation as far as `frame` says."""
        f = ee_now.copy()
        if self.frame == "full":
            return f
        if self.dim == 2:
            f[:, 2] = 0.0
        elif self.frame == "translation":
            f[:, 3:] = (1.0, 0.0, 0.0, 0.0)
        else:
            f[:, 3:] = quat_of_yaw(yaw_of_quat(ee_now[:, 3:]))
        return f

    # ---- observations ------------------------------------------------------------------

    def _write_rot(self, out: np.ndarray, poses: np.ndarray) -> None:
        """Write the orientation features of `poses (..., pose_dim)` into the view `out (..., r)`."""
        if self.dim == 2:
            np.cos(poses[..., 2], out=out[..., 0])
            np.sin(poses[..., 2], out=out[..., 1])
        elif self.rotation == "quat":
            q = poses[..., 3:]
            np.multiply(q, np.where(q[..., :1] < 0.0, -1.0, 1.0), out=out)
        else:
            # R is quadratic in q, so both hemispheres give the same features.
            # Entries of R are sums of products 2·q_i·q_j: form them once from 2q and q.
            w, x, y, z = np.moveaxis(2.0 * poses[..., 3:], -1, 0)
            hx, hy, hz = 0.5 * x, 0.5 * y, 0.5 * z
            xy, zz = x * hy, z * hz
            out[..., 0] = 1.0 - y * hy - zz
            out[..., 1] = xy + w * hz
            out[..., 2] = x * hz - w * hy
            out[..., 3] = xy - w * hz
            out[..., 4] = 1.0 - x * hx - zz
            out[..., 5] = y * hz + w * hx

    def transform_obs(self, obs: Observation) -> np.ndarray:
        """The network input `(B, D_in)` (float64) of a world-frame history.

        Args:
            obs: leading shape `(B, T_X)`: `ee (B, T_X, 3|7)`, `entities (B, T_X, K, 3|7)`,
                `targets (B, T_X, F, 2|3)`, `extras (B, T_X, E)`; the last step is the current one.
                A single history `h` is passed as `h[None]`.

        Columns are named by `feature_names`; step i of the history fills columns
        `[i * step_dim, (i + 1) * step_dim)`.
        """
        ee, ent, tgt, ext = self._check_obs(obs)
        B, T, d, pd = ee.shape[0], self.history, self.dim, self.pose_dim
        K, F = ent.shape[2], tgt.shape[2]
        ee_pos, ent_pos, tgt_pos = ee[..., :d], ent[..., :d], tgt
        if self.kind != "P":
            frame = self._frame(ee[:, -1])
            group = "se2" if d == 2 else "se3"
            # Each Rust call takes the frame (B, pose_dim) and its entities (B, M, ·).
            to_frame, points_to_frame = (
                getattr(_native, f"{group}_to_frame"),
                getattr(_native, f"{group}_points_to_frame"),
            )
            ee = to_frame(frame, ee)
            ent = to_frame(frame, ent.reshape(B, T * K, pd)).reshape(B, T, K, pd)
            tgt_pos = points_to_frame(frame, tgt.reshape(B, T * F, d)).reshape(B, T, F, d)
            ee_pos, ent_pos = ee[..., :d], ent[..., :d]
            if self.kind == "T2":
                assert self.lam is not None  # __post_init__ requires λ for T2
                lam = float(self.lam)
                ee_pos, ent_pos, tgt_pos = (
                    _native.project_to_ball(np.ascontiguousarray(p), lam) for p in (ee_pos, ent_pos, tgt_pos)
                )
        r = len(self._rot_names())
        out = np.empty((B, T, self.step_dim))
        col = 0
        if not self.drops_ee:
            out[..., col : col + d] = ee_pos
            col += d
            if self.frame != "translation":
                self._write_rot(out[..., col : col + r], ee)
                col += r
        for k in range(K):
            out[..., col : col + d] = ent_pos[:, :, k]
            self._write_rot(out[..., col + d : col + d + r], ent[:, :, k])
            col += d + r
        out[..., col : col + F * d] = tgt_pos.reshape(B, T, F * d)
        out[..., col + F * d :] = ext
        return out.reshape(B, T * self.step_dim)

    # ---- actions -----------------------------------------------------------------------

    def transform_actions(self, obs: Observation, actions: np.ndarray) -> np.ndarray:
        """The network target `(B, T_A, D_out)` of a world-frame action chunk.

        Args:
            obs: the history the chunk follows (see `transform_obs`); only its current EE pose is read.
            actions: `(B, T_A, D_a)` world-frame actions: the EE command, then the action extras.

        Angles in the target are wrapped relative angles, quaternions unit with qw >= 0.
        """
        ee, _, _, _ = self._check_obs(obs)
        a = self._check_chunk("actions", actions, ee.shape[0])
        if self.dim == 3 and self.frame == "full" and self.action != "velocity":
            _check_unit_quats("actions", a[..., 3:7])
        return self._map_actions(ee[:, -1], a, inverse=False)

    def inverse_action(self, obs: Observation, pred: np.ndarray) -> np.ndarray:
        """World-frame actions `(B, T_A, D_a)` for execution from a predicted target `(B, T_A, D_out)`.

        The exact inverse of `transform_actions`: angles come back wrapped to (-π, π] and
        quaternions normalised with qw >= 0 (a network's predicted quaternion need not be unit;
        one with norm below 1e-6 raises ValueError).
        """
        ee, _, _, _ = self._check_obs(obs)
        p = self._check_chunk("pred", pred, ee.shape[0])
        if self.dim == 3 and self.frame == "full" and self.action != "velocity":
            norm = np.linalg.norm(p[..., 3:7], axis=-1, keepdims=True)
            if (norm < _MIN_PRED_QUAT_NORM).any():
                row = tuple(int(i) for i in np.argwhere(norm[..., 0] < _MIN_PRED_QUAT_NORM)[0])
                raise ValueError(f"pred: quaternion at index {row} has norm below {_MIN_PRED_QUAT_NORM}")
            p = p.copy()
            p[..., 3:7] /= norm
        return self._map_actions(ee[:, -1], p, inverse=True)

    def _map_actions(self, ee_now: np.ndarray, a: np.ndarray, inverse: bool) -> np.ndarray:
        """World actions to targets (`inverse=False`) or back, for `a (B, T_A, D_a)`; `ee_now (B, pose_dim)`."""
        out = a.copy()
        d, c = self.dim, self.command_dim
        if self.kind == "P":
            self._canonicalise_command(out)
            return out
        frame = self._frame(ee_now)
        direction = "from" if inverse else "to"
        group = "se2" if d == 2 else "se3"
        if self.frame == "full" and self.action == "absolute":
            out[..., :c] = getattr(_native, f"{group}_{direction}_frame")(frame, np.ascontiguousarray(a[..., :c]))
            return out
        kind = "points" if self.action == "absolute" else "vectors"
        move = getattr(_native, f"{group}_{kind}_{direction}_frame")
        out[..., :d] = move(frame, np.ascontiguousarray(a[..., :d]))
        if self.frame == "yaw":
            yaw = yaw_of_quat(ee_now[:, 3:])[:, None]
            out[..., 3] = wrap_angle(a[..., 3] + yaw if inverse else a[..., 3] - yaw)
        elif self.frame == "full" and d == 3:
            if self.action == "velocity":
                out[..., 3:6] = move(frame, np.ascontiguousarray(a[..., 3:6]))
            else:
                # A delta rotation q_d acts in the world (new = q_d ⊗ q_ee), so in the frame it
                # is conjugated: q_fᶜ ⊗ q_d ⊗ q_f.
                qf = frame[:, None, 3:]
                left, right = (qf, quat_conj(qf)) if inverse else (quat_conj(qf), qf)
                out[..., 3:7] = positive_w(quat_mul(quat_mul(left, a[..., 3:7]), right))
        return out

    def _canonicalise_command(self, out: np.ndarray) -> None:
        """Under P, bring the angles and quaternions of `out (B, T_A, D_a)` to the canonical form
        the transformed kinds produce: wrapped absolute angles, qw >= 0."""
        if self.frame == "yaw":
            out[..., 3] = wrap_angle(out[..., 3])
        elif self.frame == "full" and self.dim == 2 and self.action == "absolute":
            out[..., 2] = wrap_angle(out[..., 2])
        elif self.frame == "full" and self.dim == 3 and self.action != "velocity":
            out[..., 3:7] = positive_w(out[..., 3:7])

    # ---- serialisation -----------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict of every field (it travels inside checkpoints)."""
        d: dict[str, Any] = {f.name: getattr(self, f.name) for f in fields(self)}
        for name in _NAME_FIELDS:
            d[name] = list(d[name])
        if d["lam"] is not None:
            d["lam"] = float(d["lam"])
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ProblemSpace:
        """The problem space `to_dict` described; ValueError on unknown or missing keys."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"d: unknown ProblemSpace fields {unknown}")
        missing = sorted(known - set(d))
        if missing:
            raise ValueError(f"d: missing ProblemSpace fields {missing}")
        kwargs = dict(d)
        for name in _NAME_FIELDS:
            if not isinstance(kwargs[name], (list, tuple)):
                raise ValueError(f"{name}: expected a list of str, got {type(kwargs[name]).__name__}")
            kwargs[name] = tuple(kwargs[name])
        return cls(**kwargs)


__all__ = ["ColumnPool", "ProblemSpace"]
