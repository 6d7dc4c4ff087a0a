"""A refused reset changes nothing in the env.

Before (issue 11, defect 4), `RustPushTVec.reset` stored a bad `block_pose` (or `split`) before it was
checked, and reused it at every autoreset, so later `step` calls raised the old error. Every
option of every env is now checked before anything changes: a refused reset leaves the env
exactly as it was."""

from __future__ import annotations

import gymnasium
import numpy as np
import pst.envs  # noqa: F401  (registers pst/RustPushT-v0)
import pytest
from pst.envs import RustPushTEnv, RustPushTVec

GOOD = np.array([[900.0, 700.0, 0.3], [600.0, 820.0, -1.0]])
BAD_OPTIONS = [
    ({"block_pose": [[np.nan, 700.0, 0.0], [600.0, 820.0, -1.0]]}, "block_pose: not finite"),
    ({"block_pose": [[5.0, 5.0, 0.0], [600.0, 820.0, -1.0]]}, "outside the walls"),
    ({"block_pose": [750.0, 750.0, 0.0]}, "overlaps the agent"),
    ({"block_pose": [[1.0, 2.0]]}, "block_pose: expected shape"),
    ({"block_pose": ["a", "b", "c"]}, "block_pose: expected numbers"),
    ({"split": "odd"}, "split: expected 'id' or 'ood'"),
    ({"blok_pose": GOOD}, "options: unknown keys"),
]


def _run_to_autoreset(vec: RustPushTVec) -> np.ndarray:
    """Steps to the end of the episodes in progress and through the autoreset step; returns
    the observations that the autoreset produced."""
    action = np.full((vec.num_envs, 2), 750.0)
    for _ in range(vec.horizon):
        if vec.step(action)[3].all():
            break
    obs, reward, _, truncated, _ = vec.step(action)
    assert np.all(reward == 0.0) and not truncated.any()
    return obs


@pytest.mark.parametrize(("options", "message"), BAD_OPTIONS)
def test_a_refused_reset_leaves_the_vector_env_and_its_autoresets_as_they_were(options, message):
    vec = RustPushTVec(2, horizon=2, num_threads=1)
    first, _ = vec.reset(seed=1, options={"block_pose": GOOD})
    stepped, *_ = vec.step(np.full((2, 2), 760.0))
    with pytest.raises(ValueError, match=message):
        vec.reset(seed=5, options=options)
    # The episode in progress goes on to its end, then the autoreset restores the good poses.
    after = _run_to_autoreset(vec)
    np.testing.assert_allclose(after[:, 2:], GOOD)
    np.testing.assert_allclose(first[:, 2:], GOOD)
    assert not np.array_equal(stepped[:, :2], first[:, :2])


def test_a_refused_reset_keeps_the_split_and_the_seeds_of_the_draws():
    a, b = RustPushTVec(2, horizon=1, num_threads=1), RustPushTVec(2, horizon=1, num_threads=1)
    a.reset(seed=3, options={"split": "ood"})
    b.reset(seed=3, options={"split": "ood"})
    with pytest.raises(ValueError, match="split"):
        a.reset(seed=99, options={"split": "nope"})
    # Both draw their next OOD starts from the same generators: the refused reset used none.
    np.testing.assert_array_equal(_run_to_autoreset(a), _run_to_autoreset(b))
    d = np.linalg.norm(_run_to_autoreset(a)[:, 2:4] - 750.0, axis=1)
    assert np.all(d >= 180.0), d


def test_a_refused_seed_leaves_the_vector_env_as_it_was():
    vec = RustPushTVec(2, horizon=1, num_threads=1)
    vec.reset(options={"block_pose": GOOD})
    for seed, error in [([1], ValueError), ([1, -2], ValueError), ("3", TypeError), (1.5, TypeError)]:
        with pytest.raises(error, match="seed"):
            vec.reset(seed=seed, options={"split": "ood"})
    np.testing.assert_allclose(_run_to_autoreset(vec)[:, 2:], GOOD)


BAD_SINGLE = [
    ({"block_pose": [np.nan, 700.0, 0.0]}, "block_pose: not finite"),
    ({"block_pose": [5.0, 5.0, 0.0]}, "outside the walls"),
    ({"block_pose": [750.0, 750.0, 0.0]}, "overlaps the agent"),
    ({"block_pose": [1.0, 2.0]}, "block_pose: expected shape"),
    ({"block_pose": ["a", "b", "c"]}, "block_pose: expected numbers"),
    ({"split": "odd"}, "split: expected 'id' or 'ood'"),
    ({"blok_pose": GOOD[0]}, "options: unknown keys"),
]


@pytest.mark.parametrize(("options", "message"), BAD_SINGLE)
def test_a_refused_reset_leaves_the_single_env_as_it_was(options, message):
    env = gymnasium.make("pst/RustPushT-v0")
    env.reset(seed=0, options={"block_pose": GOOD[0]})
    with pytest.raises(ValueError, match=message):
        env.reset(seed=1, options=options)
    # The world is where the good reset put it: a step from there matches a fresh env's.
    fresh = gymnasium.make("pst/RustPushT-v0")
    fresh.reset(seed=0, options={"block_pose": GOOD[0]})
    action = np.array([700.0, 700.0])
    np.testing.assert_array_equal(env.step(action)[0], fresh.step(action)[0])


def test_the_single_env_refuses_unknown_options_and_bad_seeds_before_reseeding():
    env = RustPushTEnv()
    env.reset(seed=4)
    state = env.np_random.bit_generator.state
    with pytest.raises(ValueError, match="unknown keys"):
        env.reset(seed=5, options={"pose": (1, 2, 3)})
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)
    assert env.np_random.bit_generator.state == state
