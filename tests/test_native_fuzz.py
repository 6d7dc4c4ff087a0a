"""A fuzz layer over the bindings (`pst._native`), driven by hypothesis: random shapes, dtypes,
memory layouts and values, extremes included (±1.8e308, subnormals, ±0, NaN, ±inf, quaternions
on, near and far from unit norm, shape mistakes).

The property (issue 11): every call returns a result equal to the numpy reference
(tests/reference_numpy.py, evaluated in extended precision so that it does not overflow where
float64 would), or raises ValueError / TypeError for a reason the input really has. Never a
crash, a RuntimeError (a caught panic), a PanicException or a MemoryError on small input,
never a silent non-finite output from finite input. The PushT batch binding is fuzzed the same
way, with one more property: a refused reset or step changes nothing. The dataset reader gets
damaged files (cut, flipped, spliced bytes; garbled JSON inside intact CRCs): it reads them or
raises DatasetError naming the file, never anything else.

The default suite runs a bounded, derandomized number of examples (a few seconds); the `slow`
marker runs many more, randomly (`pytest -m slow tests/test_native_fuzz.py`).
"""

from __future__ import annotations

import sys

import numpy as np
import pst._native as native
import pytest
from hypothesis import event, given
from hypothesis import strategies as st

from tests import reference_numpy as R
from tests.fuzzing import fuzz_settings


@pytest.fixture(autouse=True, scope="module")
def _ieee_subnormals():
    """IEEE subnormals for this module. `torch.set_flush_denormal(True)` (which `pst.train.train`
    uses while it runs) makes the main thread flush subnormals to zero, and hypothesis then
    refuses to generate them; were it left on by an earlier test, it is turned off here and
    back on after."""
    flushed = (np.array([5e-324]) * np.array([1.0]))[0] == 0.0
    torch = sys.modules.get("torch")
    if flushed and torch is not None:
        torch.set_flush_denormal(False)
    yield
    if flushed and torch is not None:
        torch.set_flush_denormal(True)


FAST, SLOW = fuzz_settings(150, slow=5000)

# name: (frame width F, entity width E, what the entity is)
FRAMES = {
    "se2_to_frame": (3, 3, "pose"),
    "se2_from_frame": (3, 3, "pose"),
    "se2_points_to_frame": (3, 2, "point"),
    "se2_points_from_frame": (3, 2, "point"),
    "se2_vectors_to_frame": (3, 2, "point"),
    "se2_vectors_from_frame": (3, 2, "point"),
    "se3_to_frame": (7, 7, "pose"),
    "se3_from_frame": (7, 7, "pose"),
    "se3_points_to_frame": (7, 3, "point"),
    "se3_points_from_frame": (7, 3, "point"),
    "se3_vectors_to_frame": (7, 3, "point"),
    "se3_vectors_from_frame": (7, 3, "point"),
}
F64_MAX = np.finfo(np.float64).max
SPECIAL = [0.0, -0.0, 5e-324, -5e-324, 1e-308, 1e300, -1e300, 1e308, -1e308, F64_MAX, -F64_MAX, np.nan, np.inf, -np.inf]
SCALES = [1.0, 1e3, 1e-300, 1e150, 1e300, 1e307, 1.7e308]
DTYPES = ["float64"] * 10 + ["float32", "int64", "int32", "uint8", "bool", "complex128", "object", "str", "list"]
LAYOUTS = ["C"] * 4 + ["F", "reversed", "strided", "broadcast", "readonly"]
MISTAKES = [None] * 15 + ["frame_dim", "entity_dim", "leading", "no_entity_axis", "scalar_frame"]
# Extended precision for the reference where the platform has it (x86: 80-bit long double).
WIDE = np.longdouble if np.finfo(np.longdouble).maxexp > np.finfo(np.float64).maxexp else np.float64


def _quaternions(rng: np.random.Generator, shape: tuple[int, ...], kind: str) -> np.ndarray:
    q = rng.normal(size=shape + (4,))
    q /= np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), 1e-300)
    if kind == "near":  # within the 1e-3 tolerance: accepted and normalised
        q *= rng.uniform(1 - 5e-4, 1 + 5e-4, shape + (1,))
    elif kind == "off":  # beyond it: refused
        q *= rng.choice([0.99, 1.01], shape + (1,))
    elif kind == "garbage":
        q = rng.normal(scale=10.0, size=shape + (4,))
    return q


def _rows(
    rng: np.random.Generator, shape: tuple[int, ...], width: int, scale: float, quats: str, angles: float
) -> np.ndarray:
    """Rows of `width` values: positions times `scale`; SE(2) angles; SE(3) quaternions."""
    with np.errstate(over="ignore"):
        out = rng.uniform(-1.0, 1.0, shape + (width,)) * scale
    if width == 3:
        out[..., 2] = rng.uniform(-angles, angles, shape)
    if width == 7:
        out[..., 3:] = _quaternions(rng, shape, quats)
    return out


def _as(value: np.ndarray, dtype: str, layout: str):
    """`value` in `dtype` and memory `layout`, as a caller might pass it."""
    with np.errstate(all="ignore"):
        if dtype == "list":
            return value.tolist()
        if dtype == "str":
            return value.astype(str)
        cast = value.astype(dtype)
    if layout == "F":
        return np.asfortranarray(cast)
    if layout == "reversed" and cast.ndim:
        return np.flip(np.flip(cast, 0).copy(), 0)
    if layout == "strided" and cast.ndim:
        wide = np.zeros((cast.shape[0] * 2,) + cast.shape[1:], dtype=cast.dtype)
        wide[::2] = cast
        return wide[::2]
    if layout == "broadcast" and cast.ndim and cast.shape[0]:
        return np.broadcast_to(cast[:1], cast.shape)
    if layout == "readonly":
        cast.flags.writeable = False
    return cast


def _inject(draw, array: np.ndarray) -> None:
    for _ in range(draw(st.integers(0, 2))):
        if array.size:
            array.flat[draw(st.integers(0, array.size - 1))] = draw(st.sampled_from(SPECIAL))


@st.composite
def frame_cases(draw):
    name = draw(st.sampled_from(sorted(FRAMES)))
    f, e, _ = FRAMES[name]
    # Mostly non-empty batches: an empty one only checks shapes.
    leading = tuple(draw(st.lists(st.sampled_from([1, 1, 2, 3, 0]), max_size=2)))
    k = draw(st.sampled_from([1, 2, 3, 0]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    scale = draw(st.sampled_from(SCALES))
    angles = draw(st.sampled_from([np.pi, 10.0, 1e6, 1e300]))
    quats = draw(st.sampled_from(["unit", "unit", "unit", "near", "near", "off", "garbage"]))
    frame = _rows(rng, leading, f, scale, quats, angles)
    entities = _rows(rng, leading + (k,), e, scale, quats, angles)
    _inject(draw, frame)
    _inject(draw, entities)
    mistake = draw(st.sampled_from(MISTAKES))
    if mistake == "frame_dim":
        frame = np.zeros(leading + (draw(st.sampled_from([0, 2, 4, 6, 8])),))
    elif mistake == "entity_dim":
        entities = np.zeros(leading + (k, draw(st.sampled_from([0, 1, 4, 5, 6, 8]))))
    elif mistake == "leading":
        entities = np.zeros((draw(st.integers(1, 4)),) + leading + (k, e))
    elif mistake == "no_entity_axis":
        entities = entities[..., 0, :] if k else np.zeros(leading + (e,))
    elif mistake == "scalar_frame":
        frame = np.array(1.0)
    dtype = draw(st.sampled_from(DTYPES))
    frame_in = _as(frame, dtype if draw(st.booleans()) else "float64", draw(st.sampled_from(LAYOUTS)))
    entities_in = _as(entities, dtype, draw(st.sampled_from(LAYOUTS)))
    return name, frame_in, entities_in


def _real(value) -> np.ndarray | None:
    """The float64 array the binding reads `value` as; None when it must refuse its type."""
    array = np.asarray(value)
    if array.dtype.kind not in "biuf":
        return None
    return array.astype(np.float64)


def _quat_norm_error(rows: np.ndarray) -> float:
    """The largest distance of a quaternion's norm from 1 (a NaN quaternion counts as
    non-finite, not as off-norm)."""
    with np.errstate(all="ignore"):
        error = np.abs(np.linalg.norm(rows[..., 3:], axis=-1) - 1.0)
    return float(np.max(np.where(np.isnan(error), 0.0, error), initial=0.0))


def _magnitude(*arrays: np.ndarray) -> float:
    """The largest finite absolute value in `arrays` (0 if none)."""
    return max(float(np.max(np.abs(a[np.isfinite(a)]), initial=0.0)) for a in arrays)


def _check_frame_case(name: str, frame, entities) -> None:
    f, e, kind = FRAMES[name]
    fr, en = _real(frame), _real(entities)
    try:
        out = getattr(native, name)(frame, entities)
    except TypeError as err:
        event("refused: TypeError")
        assert fr is None or en is None, f"TypeError for real input: {err}"
        return
    except ValueError as err:
        reason = next(
            (r for r in ("expected shape", "non-finite", "quaternion norm", "overflows") if r in str(err)), "other"
        )
        event(f"refused: {reason}")
        assert fr is not None and en is not None, err
        shape_ok = (
            fr.ndim >= 1
            and fr.shape[-1] == f
            and en.shape[:-2] == fr.shape[:-1]
            and en.ndim == fr.ndim + 1
            and en.shape[-1] == e
        )
        if not shape_ok:
            assert "expected shape" in str(err), err
            return
        # Several rows may be bad in different ways; the reason given (the first bad row's)
        # must be true of the input.
        message = str(err)
        if "non-finite" in message:
            assert not (np.isfinite(fr).all() and np.isfinite(en).all()), err
        elif "quaternion norm" in message:
            assert max(_quat_norm_error(fr) if f == 7 else 0.0, _quat_norm_error(en) if e == 7 else 0.0) > 0.9e-3, err
        elif "overflows float64" in message:
            assert _magnitude(fr, en) >= 1e300, err
        else:
            raise AssertionError(f"valid input refused: {err}") from err
        return
    # Accepted: the input was valid, and the output is finite and equals the reference.
    event("accepted" if out.size else "accepted (empty)")
    assert fr is not None and en is not None
    assert np.isfinite(fr).all() and np.isfinite(en).all(), "non-finite input accepted"
    assert out.shape == en.shape and out.dtype == np.float64
    assert np.isfinite(out).all(), "finite input gave a non-finite output"
    if f == 7:
        assert _quat_norm_error(fr) <= 1.1e-3
    if e == 7:
        assert _quat_norm_error(en) <= 1.1e-3
    with np.errstate(all="ignore"):
        want = getattr(R, name)(fr.astype(WIDE), en.astype(WIDE))
    pos = 3 if f == 7 else 2  # entity positions (and vectors) have the frame's dimension
    scale = max(
        1.0, float(np.max(np.abs(fr[..., :pos]), initial=0.0)), float(np.max(np.abs(en[..., :pos]), initial=0.0))
    )
    got_p, want_p = out[..., :pos].astype(WIDE), want[..., :pos]
    if WIDE is np.float64 and not np.isfinite(want_p).all():
        return  # the float64 reference itself overflowed where the binding did not: nothing to compare
    assert np.all(np.abs(want_p) <= WIDE(F64_MAX) * WIDE(1 + 1e-9)), "a result beyond float64 was returned"
    np.testing.assert_allclose(got_p, want_p, rtol=0, atol=1e-9 * scale)
    if kind == "pose" and e == 3:
        assert np.all((out[..., 2] > -np.pi) & (out[..., 2] <= np.pi))
        # Huge angles lose their value mod 2π to float64 rounding of θ_p - θ_f; compared below 1e6.
        if max(np.max(np.abs(fr[..., 2]), initial=0.0), np.max(np.abs(en[..., 2]), initial=0.0)) <= 1e6:
            np.testing.assert_allclose(R.wrap(out[..., 2] - want[..., 2].astype(np.float64)), 0.0, atol=1e-9)
    if kind == "pose" and e == 7:
        q = out[..., 3:]
        assert np.all(q[..., 0] >= 0.0)
        np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)
        dot = np.sum(q * want[..., 3:].astype(np.float64), axis=-1)
        np.testing.assert_allclose(np.abs(dot), 1.0, atol=1e-9)


@FAST
@given(frame_cases())
def test_frame_changes_equal_the_reference_or_refuse_with_a_reason(case):
    _check_frame_case(*case)


@pytest.mark.slow
@SLOW
@given(frame_cases())
def test_frame_changes_equal_the_reference_or_refuse_with_a_reason_many(case):
    _check_frame_case(*case)


LAMS = st.one_of(
    st.floats(1e-300, 1e300),
    st.floats(1e-3, 1e3),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1.0, 150.0, 1e-300, 5e-324, 1e308, F64_MAX, 0.0, -0.0, -1.0]),
    st.integers(-3, 3),
    st.sampled_from([np.float32(0.5), np.int64(3), "1.0", None, [1.0]]),
)


@st.composite
def ball_cases(draw):
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    shape = tuple(draw(st.lists(st.integers(0, 3), max_size=3)))
    with np.errstate(over="ignore"):
        points = np.asarray(rng.normal(size=shape) * draw(st.sampled_from(SCALES)))
    _inject(draw, points)
    dtype = draw(st.sampled_from(DTYPES))
    return _as(points, dtype, draw(st.sampled_from(LAYOUTS))), draw(LAMS)


def _check_ball_case(points, lam) -> None:
    real = _real(points)
    lam_ok = isinstance(lam, (int, float, np.floating, np.integer)) and not isinstance(lam, str)
    try:
        out = native.project_to_ball(points, lam)
    except TypeError as err:
        event("refused: TypeError")
        assert real is None or not lam_ok, f"TypeError for real input: {err}"
        return
    except ValueError as err:
        event("refused: ValueError")
        assert real is not None
        assert real.ndim == 0 or not np.isfinite(real).all() or not (np.isfinite(float(lam)) and float(lam) > 0), err
        return
    event("accepted" if out.size else "accepted (empty)")
    assert real is not None and real.ndim >= 1 and lam_ok
    lam = float(lam)
    assert np.isfinite(lam) and lam > 0 and np.isfinite(real).all()
    assert out.shape == real.shape and np.isfinite(out).all(), "finite input gave a non-finite output"
    with np.errstate(all="ignore"):
        want = R.project_to_ball(real.astype(WIDE), WIDE(lam))
        norm = np.linalg.norm(out.astype(WIDE), axis=-1)
    # Subnormal points round to multiples of 5e-324: absolute slack of a few of those.
    assert np.all(norm <= WIDE(lam) * WIDE(1 + 1e-12) + WIDE(1e-322))
    np.testing.assert_allclose(out.astype(WIDE), want, rtol=1e-12, atol=1e-322)


@FAST
@given(ball_cases())
def test_project_to_ball_equals_the_reference_or_refuses_with_a_reason(case):
    _check_ball_case(*case)


@pytest.mark.slow
@SLOW
@given(ball_cases())
def test_project_to_ball_equals_the_reference_or_refuses_with_a_reason_many(case):
    _check_ball_case(*case)


@st.composite
def pusht_cases(draw):
    n = draw(st.integers(1, 3))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    calls = []
    for _ in range(draw(st.integers(1, 4))):
        if draw(st.booleans()):
            m = draw(st.integers(0, n + 1))
            indices = rng.integers(-1, n + 1, m) if draw(st.booleans()) else rng.permutation(n)[: min(m, n)]
            poses = np.c_[rng.uniform(-100, 1600, (len(indices), 2)), rng.uniform(-10, 10, len(indices))]
            _inject(draw, poses)
            index_dtype = draw(st.sampled_from(["int64"] * 4 + ["int32", "float64"]))
            calls.append(
                (
                    "reset",
                    indices.astype(index_dtype),
                    _as(poses, draw(st.sampled_from(["float64"] * 4 + ["float32"])), draw(st.sampled_from(LAYOUTS))),
                )
            )
        else:
            actions = rng.uniform(-2000, 3000, (draw(st.sampled_from([n, n, n, n + 1, 0])), 2))
            _inject(draw, actions)
            calls.append(
                (
                    "step",
                    _as(actions, draw(st.sampled_from(["float64"] * 4 + ["int64"])), draw(st.sampled_from(LAYOUTS))),
                )
            )
    return n, draw(st.sampled_from(["absolute", "delta"])), calls


def _check_pusht_case(n: int, mode: str, calls) -> None:
    batch = native.PushTBatch(n, mode, 1)
    obs, reward = np.zeros((n, 5)), np.zeros(n)
    for call in calls:
        before = np.zeros((n, 5))
        batch.observe(before)
        try:
            if call[0] == "reset":
                batch.reset(call[1], call[2])
            else:
                batch.step(call[1], obs, reward)
        except (ValueError, TypeError) as err:
            event(f"{call[0]} refused: {type(err).__name__}")
            after = np.zeros((n, 5))
            batch.observe(after)
            np.testing.assert_array_equal(after, before, err_msg=f"a refused {call[0]} changed the state")
            continue
        event(f"{call[0]} accepted")
        after = np.zeros((n, 5))
        batch.observe(after)
        assert np.isfinite(after).all()
        assert np.all((after[:, :4] >= 0.0) & (after[:, :4] <= 1500.0)), after
        if call[0] == "reset":
            poses = np.asarray(call[2], dtype=np.float64)
            assert np.isfinite(poses).all(), "a non-finite pose was accepted"
            last = {int(i): pose for i, pose in zip(np.asarray(call[1]), poses)}  # a repeated index: the last wins
            for i, pose in last.items():
                np.testing.assert_allclose(after[i, 2:4], pose[:2])
        else:
            assert np.isfinite(np.asarray(call[1], dtype=np.float64)).all(), "non-finite actions accepted"
            np.testing.assert_array_equal(obs, after)
            assert np.isfinite(reward).all() and np.all(reward <= 0.0)


@FAST
@given(pusht_cases())
def test_the_pusht_batch_steps_finitely_or_refuses_without_changing_anything(case):
    _check_pusht_case(*case)


@pytest.mark.slow
@SLOW
@given(pusht_cases())
def test_the_pusht_batch_steps_finitely_or_refuses_without_changing_anything_many(case):
    _check_pusht_case(*case)


# Datasets: damaged bytes and garbled messages. Whatever the bytes, `dataset_read` returns a
# dataset or raises DatasetError naming the file; a file whose CRCs are intact around garbled
# JSON (written with the `mcap` package) reaches the message decoder.


def _dataset_file(steps: list[bytes], episode: bytes) -> bytes:
    import io

    from mcap.writer import Writer

    out = io.BytesIO()
    w = Writer(out)
    w.start(profile="pst", library="fuzz")
    step = w.register_channel("/pst/step", "json", w.register_schema("pst.Step", "jsonschema", b"{}"))
    ep = w.register_channel("/pst/episode", "json", w.register_schema("pst.Episode", "jsonschema", b"{}"))
    for i, s in enumerate(steps):
        w.add_message(step, log_time=i, data=s, publish_time=i, sequence=i)
    w.add_message(ep, log_time=len(steps), data=episode, publish_time=len(steps))
    record = {
        "format_version": "1", "task": "t", "params": "{}", "seed": "0", "source": "x", "pst_version": "0",
        "n_episodes": "1", "pose": "SE2", "pose_convention": "", "dt": "0.1", "entity_names": '["block"]',
        "target_names": '["goal"]', "extra_names": '["g"]', "action_names": '["x","y"]', "init_names": '["x"]',
    }  # fmt: skip
    w.add_metadata("pst.dataset", record)
    w.finish()
    return out.getvalue()


_STEP = b'{"episode":0,"step":%d,"ee":[1.5,-2e-7,3],"entities":{"block":[4,5,6]},"targets":{"goal":[7,8]},"extras":{"g":0.5},"action":[9,10],"reward":-1}'
_EPISODE = b'{"episode":0,"length":2,"init":[0.25],"success":true,"meta":{"k":[1,{"x":null}]}}'
_GOOD = _dataset_file([_STEP % 0, _STEP % 1], _EPISODE)


@st.composite
def dataset_cases(draw):
    """Bytes of a damaged file: cut, flipped, spliced, or with one message garbled (CRCs intact)."""
    kind = draw(st.sampled_from(["cut", "flip", "splice", "step", "episode"]))
    if kind in ("cut", "flip", "splice"):
        data = bytearray(_GOOD)
        at = draw(st.integers(0, len(data) - 1))
        if kind == "cut":
            return kind, bytes(data[:at])
        if kind == "flip":
            data[at] ^= draw(st.integers(1, 255))
            return kind, bytes(data)
        return kind, bytes(data[:at] + draw(st.binary(min_size=1, max_size=16)) + data[at:])
    message = bytearray(_EPISODE if kind == "episode" else _STEP % 1)
    for _ in range(draw(st.integers(1, 3))):
        at = draw(st.integers(0, len(message) - 1))
        piece = draw(
            st.sampled_from([b"", b"]", b"}", b",", b'"', b"\\", b"1e999", b"-", b"0", b" ", b"\xff", b"null"])
        )
        message[at : at + draw(st.integers(0, 3))] = piece
    if kind == "episode":
        return kind, _dataset_file([_STEP % 0, _STEP % 1], bytes(message))
    return kind, _dataset_file([_STEP % 0, bytes(message)], _EPISODE)


def _check_dataset_case(kind: str, data: bytes) -> None:
    try:
        arrays = native.dataset_read(data, "fuzz.mcap")
    except native.DatasetError as err:
        assert str(err).startswith("fuzz.mcap: "), err
        event(f"{kind} refused")
        return
    event(f"{kind} read")
    assert int(arrays.lengths.sum()) == len(arrays.rewards) and np.isfinite(arrays.ee).all()


def test_the_undamaged_fuzz_file_reads():
    arrays = native.dataset_read(_GOOD, "good.mcap")
    np.testing.assert_array_equal(arrays.ee, [[1.5, -2e-7, 3.0]] * 2)
    assert arrays.meta_json == ['{"k":[1,{"x":null}]}']


@FAST
@given(dataset_cases())
def test_dataset_read_reads_or_refuses_with_a_dataset_error(case):
    _check_dataset_case(*case)


@pytest.mark.slow
@SLOW
@given(dataset_cases())
def test_dataset_read_reads_or_refuses_with_a_dataset_error_many(case):
    _check_dataset_case(*case)
