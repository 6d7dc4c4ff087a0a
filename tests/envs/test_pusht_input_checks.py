"""What the PushT envs and bindings take as counts, seeds and arrays: `RustPushTVec(1.5)` (which
silently made 1 env), `RustPushTVec("3")` and bools are refused naming `num_envs`, numpy integers
are taken as counts and seeds (`reset(seed=np.int64(3))` raised an unrelated `TypeError`), seeds
outside [0, 2**64) are refused naming the seed, `step` before `reset` raises gymnasium's
`ResetNeeded` (it stepped from a hidden default state), and a Fortran-ordered array is refused
instead of read transposed."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from pst.envs import PushTExpert, RustPushTEnv, RustPushTVec, sample_initial_poses


@pytest.mark.parametrize(
    ("num_envs", "error"),
    [(1.5, TypeError), ("3", TypeError), (True, TypeError), (None, TypeError), (0, ValueError), (-2, ValueError)],
)
def test_rust_pusht_vec_refuses_a_count_that_is_not_a_positive_integer(num_envs, error):
    with pytest.raises(error, match="num_envs"):
        RustPushTVec(num_envs)


def test_numpy_integers_are_taken_as_counts_and_seeds():
    vec = RustPushTVec(np.int64(2), horizon=np.int32(5), num_threads=np.int64(1))
    assert vec.num_envs == 2 and type(vec.num_envs) is int
    a, _ = vec.reset(seed=np.int64(3))
    b, _ = RustPushTVec(2).reset(seed=3)
    np.testing.assert_array_equal(a, b)
    c, _ = vec.reset(seed=np.array([3, 4]))
    np.testing.assert_array_equal(c, b)
    single = gymnasium.make("pst/RustPushT-v0")
    np.testing.assert_array_equal(single.reset(seed=np.int64(3))[0], single.reset(seed=3)[0])
    np.testing.assert_array_equal(
        sample_initial_poses("id", np.int64(2), np.uint64(7)), sample_initial_poses("id", 2, 7)
    )
    assert PushTExpert(np.int64(2), np.int64(5)).act(b).shape == (2, 2)


@pytest.mark.parametrize("seed", [-1, 2**64, 1.5, "3"])
def test_seeds_outside_u64_are_refused_naming_the_seed(seed):
    with pytest.raises((ValueError, TypeError), match="seed"):
        sample_initial_poses("id", 2, seed)
    with pytest.raises((ValueError, TypeError), match="seed"):
        PushTExpert(2, seed)


def test_stepping_before_reset_is_refused():
    with pytest.raises(gymnasium.error.ResetNeeded):
        RustPushTVec(2).step(np.full((2, 2), 750.0))
    with pytest.raises(gymnasium.error.ResetNeeded):
        RustPushTEnv().step(np.array([750.0, 750.0]))
    vec = RustPushTVec(2)
    with pytest.raises(ValueError):
        vec.reset(options={"split": "bad"})
    with pytest.raises(gymnasium.error.ResetNeeded):
        vec.step(np.full((2, 2), 750.0))  # a refused reset is not a reset


def test_pusht_bindings_refuse_a_fortran_ordered_array_instead_of_reading_it_transposed():
    # `as_slice` accepted a Fortran-ordered (2, 3) array and read its buffer as rows:
    # poses [[700, 760, 0.5], [800, 700, 0.1]] loaded as [700, 800, 760], ...
    from pst import _native

    batch = _native.PushTBatch(2, "absolute", 1)
    poses = np.asfortranarray([[700.0, 760.0, 0.5], [800.0, 700.0, 0.1]])
    with pytest.raises(ValueError, match="poses: expected a C-contiguous float64 array"):
        batch.reset(np.array([0, 1]), poses)
    with pytest.raises(ValueError, match="obs: expected a C-contiguous"):
        _native.PushTExpert(2, 0).act(np.asfortranarray(np.zeros((2, 5))))
