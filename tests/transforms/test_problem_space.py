"""ProblemSpace (P, T1, T2) against a per-sample reference written with rotation matrices
(scipy for quaternion conversions), plus round trips, equivariance, T2's clipping, names,
serialisation and bad input."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
from pst.transforms.observation import Observation
from pst.transforms.problem_space import ProblemSpace
from scipy.spatial.transform import Rotation

# (dim, frame, rotation) combinations a ProblemSpace accepts.
GEOMETRIES = [
    (2, "translation", "sincos"),
    (2, "full", "sincos"),
    (3, "translation", "quat"),
    (3, "yaw", "quat"),
    (3, "yaw", "rot6d"),
    (3, "full", "quat"),
    (3, "full", "rot6d"),
]
KINDS = ["P", "T1", "T2"]
ACTIONS = ["absolute", "delta", "velocity"]
LAM = 0.8


def make_space(kind, dim, frame, rotation, action, history=2, chunk=3, extras=True) -> ProblemSpace:
    return ProblemSpace(
        kind=kind,
        dim=dim,
        frame=frame,
        action=action,
        entity_names=("block", "tool"),
        target_names=("goal",),
        extra_names=("gripper",) if extras else (),
        action_extra_names=("gripper",) if extras else (),
        lam=LAM if kind == "T2" else None,
        history=history,
        chunk=chunk,
        rotation=rotation,
    )


# ---- the reference: one sample at a time, with matrices ---------------------------------


def wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


def rot2(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def mat_of_quat(q):
    """Rotation matrix of a `w, x, y, z` quaternion (via scipy, which is `x, y, z, w`)."""
    return Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()


def quat_of_mat(m):
    x, y, z, w = Rotation.from_matrix(m).as_quat()
    q = np.array([w, x, y, z])
    return -q if w < 0 else q


def pose_parts(pose, dim):
    """(position, rotation matrix) of one pose."""
    if dim == 2:
        return np.asarray(pose[:2]), rot2(pose[2])
    return np.asarray(pose[:3]), mat_of_quat(pose[3:])


def ref_frame(ps, ee_now):
    """(t_f, R_f) of the problem space's frame for one current EE pose."""
    d = ps.dim
    if ps.kind == "P":
        return np.zeros(d), np.eye(d)
    t, R = pose_parts(ee_now, d)
    if ps.frame == "translation":
        return t, np.eye(d)
    if ps.frame == "yaw":
        heading = math.atan2(R[1, 0], R[0, 0])
        return t, Rotation.from_euler("z", heading).as_matrix()
    return t, R


def ref_rot_features(ps, R):
    if ps.dim == 2:
        theta = math.atan2(R[1, 0], R[0, 0])
        return {"cos_theta": math.cos(theta), "sin_theta": math.sin(theta)}
    if ps.rotation == "quat":
        return dict(zip(("qw", "qx", "qy", "qz"), quat_of_mat(R)))
    return {f"r{i}{j}": R[i, j] for j in (0, 1) for i in (0, 1, 2)}


def ref_project(p, lam):
    n = np.linalg.norm(p)
    return p if n < lam else lam * p / n


def ref_features(ps, obs, b):
    """{feature name: value} of sample b, built independently of the module's layout code."""
    t_f, R_f = ref_frame(ps, obs.ee[b, -1])
    out = {}
    axes = ("x", "y", "z")[: ps.dim]
    for i in range(ps.history):
        k = ps.history - 1 - i
        sfx = f"[t-{k}]" if k else ""
        items = [] if (ps.kind != "P" and ps.history == ps.chunk == 1) else [("ee", obs.ee[b, i], True)]
        items += [(n, obs.entities[b, i, j], True) for j, n in enumerate(ps.entity_names)]
        items += [(n, obs.targets[b, i, j], False) for j, n in enumerate(ps.target_names)]
        for name, value, is_pose in items:
            if is_pose:
                p, R = pose_parts(value, ps.dim)
            else:
                p, R = np.asarray(value), None
            p_f = R_f.T @ (p - t_f)
            if ps.kind == "T2":
                p_f = ref_project(p_f, ps.lam)
            out.update({f"{name}{sfx}.{a}": v for a, v in zip(axes, p_f)})
            if R is not None and not (name == "ee" and ps.frame == "translation"):
                out.update({f"{name}{sfx}.{c}": v for c, v in ref_rot_features(ps, R_f.T @ R).items()})
        out.update({f"{n}{sfx}": obs.extras[b, i, j] for j, n in enumerate(ps.extra_names)})
    return out


def ref_target(ps, obs, actions, b, s):
    """The target row of sample b, chunk step s."""
    t_f, R_f = ref_frame(ps, obs.ee[b, -1])
    a = actions[b, s]
    d = ps.dim
    if ps.action == "absolute":
        lin = R_f.T @ (a[:d] - t_f)
    else:
        lin = R_f.T @ a[:d]
    rest = a[ps.command_dim :]
    if ps.frame == "translation":
        ang = []
    elif ps.frame == "yaw":
        _, R_ee = pose_parts(obs.ee[b, -1], 3)
        yaw_f = math.atan2(R_ee[1, 0], R_ee[0, 0]) if ps.kind != "P" else 0.0
        ang = [wrap(a[3] - yaw_f)]
    elif d == 2:
        if ps.action == "absolute":
            ang = [wrap(math.atan2(*(R_f.T @ rot2(a[2]))[[1, 0], 0]))]
        else:
            ang = [a[2]]
    elif ps.action == "velocity":
        ang = list(R_f.T @ a[3:6])
    elif ps.action == "absolute":
        ang = list(quat_of_mat(R_f.T @ mat_of_quat(a[3:7])))
    else:
        ang = list(quat_of_mat(R_f.T @ mat_of_quat(a[3:7]) @ R_f))
    return np.concatenate([lin, ang, rest])


# ---- random world data ------------------------------------------------------------------


def random_quats(rng, shape):
    """Unit quaternions of either sign (observations may come in either hemisphere)."""
    q = rng.normal(size=(*shape, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def random_poses(rng, shape, dim):
    if dim == 2:
        return np.concatenate((rng.uniform(-2, 2, (*shape, 2)), rng.uniform(-math.pi, math.pi, (*shape, 1))), -1)
    return np.concatenate((rng.uniform(-2, 2, (*shape, 3)), random_quats(rng, shape)), -1)


def random_obs(rng, ps, B) -> Observation:
    T, K, F, E = ps.history, len(ps.entity_names), len(ps.target_names), len(ps.extra_names)
    ee = random_poses(rng, (B, T), ps.dim)
    # Some entities near the EE so that T2 leaves some inside the ball and clips others.
    ent = random_poses(rng, (B, T, K), ps.dim)
    ent[:, :, 0, : ps.dim] = ee[:, :, : ps.dim] + rng.uniform(-0.4, 0.4, (B, T, ps.dim))
    goal = rng.uniform(-2, 2, (B, 1, F, ps.dim))
    return Observation(ee=ee, entities=ent, targets=np.repeat(goal, T, axis=1), extras=rng.uniform(0, 1, (B, T, E)))


def random_actions(rng, ps, B):
    d, T_A = ps.dim, ps.chunk
    lin = rng.uniform(-2, 2, (B, T_A, d))
    if ps.frame == "translation":
        ang = np.zeros((B, T_A, 0))
    elif ps.frame == "yaw" or d == 2:
        ang = rng.uniform(-math.pi + 1e-6, math.pi, (B, T_A, 1))
    elif ps.action == "velocity":
        ang = rng.uniform(-2, 2, (B, T_A, 3))
    else:
        # The canonical hemisphere qw >= 0, in which inverse_action returns them.
        q = random_quats(rng, (B, T_A))
        ang = np.where(q[..., :1] < 0, -q, q)
    extra = rng.uniform(-1, 1, (B, T_A, len(ps.action_extra_names)))
    return np.concatenate((lin, ang, extra), -1)


ALL = [
    (kind, dim, frame, rot, action) for kind, (dim, frame, rot), action in itertools.product(KINDS, GEOMETRIES, ACTIONS)
]


@pytest.mark.parametrize("kind,dim,frame,rot,action", ALL)
def test_matches_per_sample_reference(kind, dim, frame, rot, action):
    rng = np.random.default_rng(0)
    ps = make_space(kind, dim, frame, rot, action)
    obs, B = random_obs(rng, ps, 6), 6
    actions = random_actions(rng, ps, B)
    if dim == 3 and frame == "full" and action != "velocity":
        actions[..., 3:7] *= rng.choice([-1.0, 1.0], (B, ps.chunk, 1))
    x = ps.transform_obs(obs)
    y = ps.transform_actions(obs, actions)
    assert x.shape == (B, ps.input_dim) and x.dtype == np.float64
    assert y.shape == (B, ps.chunk, ps.action_dim)
    assert len(ps.feature_names) == ps.input_dim == len(set(ps.feature_names))
    assert len(ps.action_names) == ps.action_dim
    for b in range(B):
        ref = ref_features(ps, obs, b)
        assert set(ref) == set(ps.feature_names)
        np.testing.assert_allclose(x[b], [ref[n] for n in ps.feature_names], atol=1e-10)
        for s in range(ps.chunk):
            np.testing.assert_allclose(y[b, s], ref_target(ps, obs, actions, b, s), atol=1e-10)


@pytest.mark.parametrize("kind,dim,frame,rot,action", ALL)
@pytest.mark.parametrize("history,chunk", [(1, 1), (3, 4)])
def test_inverse_action_recovers_world_actions(kind, dim, frame, rot, action, history, chunk):
    rng = np.random.default_rng(1)
    ps = make_space(kind, dim, frame, rot, action, history, chunk)
    obs = random_obs(rng, ps, 50)
    actions = random_actions(rng, ps, 50)
    back = ps.inverse_action(obs, ps.transform_actions(obs, actions))
    np.testing.assert_allclose(back, actions, rtol=0, atol=1e-9)


def random_motion(rng, dim, frame):
    """A global rigid motion (t, R) of the kind the frame is equivariant to."""
    t = rng.uniform(-3, 3, dim)
    if frame == "translation":
        return t, np.eye(dim)
    if dim == 2:
        return t, rot2(rng.uniform(-math.pi, math.pi))
    if frame == "yaw":
        return t, Rotation.from_euler("z", rng.uniform(-math.pi, math.pi)).as_matrix()
    return t, Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()


def move_poses(poses, t, R, dim):
    out = poses.copy()
    out[..., :dim] = poses[..., :dim] @ R.T + t
    if dim == 2:
        out[..., 2] = np.angle(np.exp(1j * (poses[..., 2] + math.atan2(R[1, 0], R[0, 0]))))
    else:
        qg = quat_of_mat(R)
        rots = Rotation.from_quat(qg[[1, 2, 3, 0]]) * Rotation.from_quat(poses[..., [4, 5, 6, 3]].reshape(-1, 4))
        xyzw = rots.as_quat().reshape(*poses.shape[:-1], 4)
        out[..., 3:] = xyzw[..., [3, 0, 1, 2]]
    return out


def move_actions(ps, actions, t, R):
    out = actions.copy()
    d = ps.dim
    out[..., :d] = actions[..., :d] @ R.T + (t if ps.action == "absolute" else 0.0)
    psi = math.atan2(R[1, 0], R[0, 0])
    if ps.frame == "yaw" or (ps.frame == "full" and d == 2 and ps.action == "absolute"):
        out[..., d] += psi  # the yaw command (d = 3) or the SE(2) heading (d = 2)
    elif ps.frame == "full" and d == 3 and ps.action == "velocity":
        out[..., 3:6] = actions[..., 3:6] @ R.T
    elif ps.frame == "full" and d == 3:
        g = Rotation.from_matrix(R)
        q = Rotation.from_quat(actions[..., [4, 5, 6, 3]].reshape(-1, 4))
        q = g * q * g.inv() if ps.action == "delta" else g * q
        out[..., 3:7] = q.as_quat().reshape(*actions.shape[:-1], 4)[..., [3, 0, 1, 2]]
    return out


@pytest.mark.parametrize("kind,dim,frame,rot,action", ALL)
def test_transformed_kinds_are_invariant_to_a_global_motion(kind, dim, frame, rot, action):
    rng = np.random.default_rng(2)
    ps = make_space(kind, dim, frame, rot, action)
    obs = random_obs(rng, ps, 20)
    actions = random_actions(rng, ps, 20)
    t, R = random_motion(rng, dim, frame)
    moved = Observation(
        ee=move_poses(obs.ee, t, R, dim),
        entities=move_poses(obs.entities, t, R, dim),
        targets=obs.targets @ R.T + t,
        extras=obs.extras,
    )
    x, x_moved = ps.transform_obs(obs), ps.transform_obs(moved)
    y, y_moved = ps.transform_actions(obs, actions), ps.transform_actions(moved, move_actions(ps, actions, t, R))
    if kind == "P":
        assert np.abs(x - x_moved).max() > 1e-3
        if action == "absolute" or frame != "translation":
            assert np.abs(y - y_moved).max() > 1e-3
    else:
        np.testing.assert_allclose(x_moved, x, atol=1e-9)
        np.testing.assert_allclose(y_moved, y, atol=1e-9)


@pytest.mark.parametrize("dim,frame,rot", GEOMETRIES)
def test_t2_clips_positions_to_the_ball_and_keeps_the_rest(dim, frame, rot):
    rng = np.random.default_rng(3)
    t1 = make_space("T1", dim, frame, rot, "delta")
    t2 = make_space("T2", dim, frame, rot, "delta")
    obs = random_obs(rng, t1, 200)
    x1, x2 = t1.transform_obs(obs), t2.transform_obs(obs)
    names = t2.feature_names
    axes = ("x", "y", "z")[:dim]
    groups = {n.rsplit(".", 1)[0] for n in names if n.endswith(".x")}
    clipped = 0
    for g in groups:
        cols = [names.index(f"{g}.{a}") for a in axes]
        n1, n2 = np.linalg.norm(x1[:, cols], axis=1), np.linalg.norm(x2[:, cols], axis=1)
        assert (n2 <= LAM * (1 + 1e-12)).all()
        inside = n1 < LAM
        np.testing.assert_allclose(x2[inside][:, cols], x1[inside][:, cols], atol=1e-12)
        np.testing.assert_allclose(n2[~inside], LAM, rtol=1e-12)
        # Clipping keeps the direction.
        np.testing.assert_allclose(x2[~inside][:, cols] * n1[~inside, None], x1[~inside][:, cols] * LAM, atol=1e-9)
        clipped += (~inside).sum()
    assert clipped > 0 and clipped < len(groups) * 200
    other = [i for i, n in enumerate(names) if n.rsplit(".", 1)[-1] not in axes]
    np.testing.assert_array_equal(x2[:, other], x1[:, other])
    # Actions are never projected.
    actions = random_actions(rng, t2, 200)
    actions[..., :dim] *= 10.0
    np.testing.assert_array_equal(t2.transform_actions(obs, actions), t1.transform_actions(obs, actions))


def test_pusht_worked_example():
    """The example of docs/PROBLEM_SPACES.md: EE at (100, 200), the T at (250, 200, π/2), the goal at (256, 256)."""
    obs = Observation(
        ee=np.array([[[100.0, 200.0, 0.0]]]),
        entities=np.array([[[[250.0, 200.0, math.pi / 2]]]]),
        targets=np.array([[[[256.0, 256.0]]]]),
        extras=np.zeros((1, 1, 0)),
    )
    action = np.array([[[110.0, 190.0]]])
    spaces = {
        k: ProblemSpace(k, 2, "translation", "absolute", ("block",), ("goal",), lam=100.0 if k == "T2" else None)
        for k in KINDS
    }
    assert spaces["P"].feature_names == (
        "ee.x",
        "ee.y",
        "block.x",
        "block.y",
        "block.cos_theta",
        "block.sin_theta",
        "goal.x",
        "goal.y",
    )
    assert spaces["T1"].feature_names == spaces["P"].feature_names[2:]
    np.testing.assert_allclose(spaces["P"].transform_obs(obs), [[100, 200, 250, 200, 0, 1, 256, 256]], atol=1e-12)
    np.testing.assert_allclose(spaces["T1"].transform_obs(obs), [[150, 0, 0, 1, 156, 56]], atol=1e-12)
    g = 100.0 / math.hypot(156, 56)
    np.testing.assert_allclose(spaces["T2"].transform_obs(obs), [[100, 0, 0, 1, 156 * g, 56 * g]], atol=1e-12)
    np.testing.assert_allclose(spaces["P"].transform_actions(obs, action), [[[110, 190]]])
    np.testing.assert_allclose(spaces["T1"].transform_actions(obs, action), [[[10, -10]]])
    np.testing.assert_allclose(spaces["T2"].transform_actions(obs, action), [[[10, -10]]])


def test_assembly_yaw_worked_example():
    """EE at (0.1, 0.6, 0.2) turned 90° about z; the tool 0.2 m ahead in world y, also at 90°."""
    q90 = [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)]
    obs = Observation(
        ee=np.array([[[0.1, 0.6, 0.2, *q90]]]),
        entities=np.array([[[[0.1, 0.8, 0.02, *q90]]]]),
        targets=np.zeros((1, 1, 0, 3)),
        extras=np.array([[[1.0]]]),
    )
    ps = ProblemSpace("T1", 3, "yaw", "delta", ("tool",), (), ("grip",), ("gripper",), rotation="quat")
    assert ps.feature_names == ("tool.x", "tool.y", "tool.z", "tool.qw", "tool.qx", "tool.qy", "tool.qz", "grip")
    np.testing.assert_allclose(ps.transform_obs(obs), [[0.2, 0, -0.18, 1, 0, 0, 0, 1]], atol=1e-12)
    assert ps.action_names == ("ee.dx", "ee.dy", "ee.dz", "ee.yaw", "gripper")
    y = ps.transform_actions(obs, np.array([[[0.01, 0.0, 0.0, math.pi, -1.0]]]))
    np.testing.assert_allclose(y, [[[0, -0.01, 0, math.pi / 2, -1.0]]], atol=1e-12)


def test_history_layout_reshapes_to_one_token_per_step():
    rng = np.random.default_rng(4)
    ps = make_space("T1", 2, "full", "sincos", "absolute", history=3, chunk=2)
    obs = random_obs(rng, ps, 5)
    x = ps.transform_obs(obs).reshape(5, 3, ps.step_dim)
    # The current EE is the frame's origin, with identity orientation, in the last token only.
    np.testing.assert_allclose(x[:, -1, :4], np.tile([0, 0, 1, 0], (5, 1)), atol=1e-12)
    assert np.abs(x[:, 0, :2]).max() > 1e-3
    assert ps.feature_names[: ps.step_dim][0] == "ee[t-2].x"
    assert [n.replace("[t-2]", "") for n in ps.feature_names[: ps.step_dim]] == list(ps.feature_names[-ps.step_dim :])


def test_ee_is_dropped_only_for_single_step_transformed_spaces():
    for kind, history, chunk in itertools.product(KINDS, (1, 2), (1, 2)):
        ps = make_space(kind, 3, "full", "quat", "absolute", history, chunk)
        dropped = kind != "P" and history == chunk == 1
        assert ("ee.x" not in ps.feature_names) == dropped
    # Under the translation frame the EE's orientation is never a feature.
    ps = make_space("P", 3, "translation", "quat", "absolute", 1, 1)
    assert "ee.qw" not in ps.feature_names and "ee.x" in ps.feature_names


@pytest.mark.parametrize("kind", KINDS)
def test_to_dict_from_dict_round_trip(kind):
    ps = make_space(kind, 3, "yaw", "rot6d", "velocity", 2, 8)
    d = json.loads(json.dumps(ps.to_dict()))
    assert ProblemSpace.from_dict(d) == ps
    with pytest.raises(ValueError, match="unknown"):
        ProblemSpace.from_dict({**d, "lambda": 1.0})
    with pytest.raises(ValueError, match="missing"):
        ProblemSpace.from_dict({k: v for k, v in d.items() if k != "chunk"})


@pytest.mark.parametrize(
    "overrides,arg",
    [
        ({"kind": "T3"}, "kind"),
        ({"dim": 4}, "dim"),
        ({"dim": 2.0}, "dim"),
        ({"frame": "yaw", "dim": 2}, "frame"),
        ({"action": "position"}, "action"),
        ({"kind": "T2", "lam": None}, "lam"),
        ({"kind": "T2", "lam": 0.0}, "lam"),
        ({"kind": "T2", "lam": -1.0}, "lam"),
        ({"kind": "T2", "lam": float("nan")}, "lam"),
        ({"kind": "T1", "lam": 1.0}, "lam"),
        ({"history": 0}, "history"),
        ({"chunk": 0}, "chunk"),
        ({"chunk": True}, "chunk"),
        ({"history": 1.5}, "history"),
        ({"rotation": "quat"}, "rotation"),
        ({"dim": 3, "rotation": "sincos"}, "rotation"),
        ({"entity_names": ["block"]}, "entity_names"),
        ({"entity_names": ("block", "block")}, "entity_names"),
        ({"target_names": ("ee",)}, "target_names"),
        ({"extra_names": ("a.b",)}, "extra_names"),
        ({"extra_names": ("block",)}, "extra_names"),
        ({"action_extra_names": ("g", "g")}, "action_extra_names"),
    ],
)
def test_bad_config_raises_naming_the_argument(overrides, arg):
    kwargs = dict(kind="T1", dim=2, frame="full", action="delta", entity_names=("block",))
    kwargs.update(overrides)
    with pytest.raises(ValueError, match=rf"^{arg}:"):
        ProblemSpace(**kwargs)


def test_bad_input_raises_naming_the_argument_and_shape():
    rng = np.random.default_rng(5)
    ps = make_space("T2", 3, "full", "quat", "absolute", history=2, chunk=3)
    obs = random_obs(rng, ps, 4)
    actions = random_actions(rng, ps, 4)

    def replaced(**kw):
        return Observation(**{**obs.__dict__, **kw})

    with pytest.raises(ValueError, match=r"obs\.ee: expected shape \(B, T_X=2, 7\), got \(4, 1, 7\)"):
        ps.transform_obs(replaced(ee=obs.ee[:, :1]))
    with pytest.raises(ValueError, match=r"obs\.entities: expected shape \(B=4, T_X=2, K=2, 7\)"):
        ps.transform_obs(replaced(entities=obs.entities[:, :, :1]))
    with pytest.raises(ValueError, match=r"obs\.targets: expected shape"):
        ps.transform_obs(replaced(targets=obs.targets[..., :2]))
    with pytest.raises(ValueError, match=r"obs\.extras: expected shape"):
        ps.transform_obs(replaced(extras=obs.extras[:3]))
    bad = obs.entities.copy()
    bad[2, 1, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"obs\.entities: non-finite value at index \(2, 1, 0, 0\)"):
        ps.transform_obs(replaced(entities=bad))
    bad = obs.ee.copy()
    bad[1, 0, 3:] *= 1.01
    with pytest.raises(ValueError, match=r"obs\.ee: quaternion at index \(1, 0\)"):
        ps.transform_obs(replaced(ee=bad))
    with pytest.raises(ValueError, match=r"actions: expected shape \(B=4, T_A=3, D_a=8\)"):
        ps.transform_actions(obs, actions[:, :2])
    bad = actions.copy()
    bad[3, 2, 3:7] = 2.0
    with pytest.raises(ValueError, match=r"actions: quaternion at index \(3, 2\)"):
        ps.transform_actions(obs, bad)
    pred = ps.transform_actions(obs, actions)
    pred[0, 1, 3:7] = 0.0
    with pytest.raises(ValueError, match=r"pred: quaternion at index \(0, 1\)"):
        ps.inverse_action(obs, pred)


def test_inverse_action_normalises_predicted_quaternions():
    rng = np.random.default_rng(6)
    ps = make_space("T1", 3, "full", "quat", "absolute")
    obs = random_obs(rng, ps, 10)
    actions = random_actions(rng, ps, 10)
    pred = ps.transform_actions(obs, actions)
    pred[..., 3:7] *= rng.uniform(0.5, 2.0, (10, ps.chunk, 1))
    np.testing.assert_allclose(ps.inverse_action(obs, pred), actions, atol=1e-9)
