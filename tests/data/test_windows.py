"""Training windows: histories, chunks, padding at both episode edges, one batched transform."""

from __future__ import annotations

import numpy as np
import pytest
from pst.data.episode import Episode
from pst.data.windows import gather_windows, make_dataset, window_index
from pst.transforms.observation import Observation


def coded_episode(e: int, length: int) -> Episode:
    """Every value encodes (episode, step): obs ee.x = 100 e + t, action[0] = 100 e + t + 0.5."""
    t = np.arange(length, dtype=np.float64)
    code = 100.0 * e + t
    ee = np.stack([code, -code, np.zeros(length)], axis=-1)
    ent = np.stack([code + 1000.0, code, np.zeros(length)], axis=-1)[:, None, :]
    tgt = np.tile([[[3.0, 4.0]]], (length, 1, 1))
    ext = code[:, None]
    actions = np.stack([code + 0.5, -code], axis=-1)
    return Episode(Observation(ee, ent, tgt, ext), actions, np.zeros(length), np.zeros(3), True)


class CountingSpace:
    """A space whose input is the flattened (ee.x, extra) history and whose target is the
    action minus the current ee.x; it counts its calls."""

    def __init__(self, history: int, chunk: int):
        self.history, self.chunk = history, chunk
        self.calls: list[tuple[str, int]] = []

    @property
    def feature_names(self) -> tuple[str, ...]:
        return tuple(f"{n}[{k}]" for k in range(self.history) for n in ("ee.x", "extra"))

    def transform_obs(self, obs: Observation) -> np.ndarray:
        self.calls.append(("obs", obs.ee.shape[0]))
        return np.stack([obs.ee[..., 0], obs.extras[..., 0]], axis=-1).reshape(obs.ee.shape[0], -1)

    def transform_actions(self, obs: Observation, actions: np.ndarray) -> np.ndarray:
        self.calls.append(("actions", actions.shape[0]))
        rel = actions.copy()
        rel[..., 0] -= obs.ee[:, -1, None, 0]
        return rel


def test_window_index_pads_both_edges():
    idx = window_index([3, 2], history=2, chunk=3)
    # Episode 0 occupies rows 0..2, episode 1 rows 3..4.
    np.testing.assert_array_equal(idx.episode, [0, 0, 0, 1, 1])
    np.testing.assert_array_equal(idx.step, [0, 1, 2, 0, 1])
    np.testing.assert_array_equal(idx.obs, [[0, 0], [0, 1], [1, 2], [3, 3], [3, 4]])
    # The chunk starts at the oldest observation step, t - 1.
    np.testing.assert_array_equal(idx.actions, [[0, 0, 1], [0, 1, 2], [1, 2, 2], [3, 3, 4], [3, 4, 4]])


def test_gather_windows_histories_and_chunks():
    eps = [coded_episode(0, 6), coded_episode(1, 4)]
    obs, actions, idx = gather_windows(eps, history=3, chunk=4)
    assert obs.ee.shape == (10, 3, 3) and obs.entities.shape == (10, 3, 1, 3)
    assert obs.targets.shape == (10, 3, 1, 2) and obs.extras.shape == (10, 3, 1)
    assert actions.shape == (10, 4, 2)
    for n, (e, t) in enumerate(zip(idx.episode, idx.step)):
        L = len(eps[e])
        hist = [100 * e + max(t - k, 0) for k in (2, 1, 0)]
        chunk = [100 * e + min(max(t - 2 + k, 0), L - 1) + 0.5 for k in range(4)]
        np.testing.assert_array_equal(obs.ee[n, :, 0], hist)
        np.testing.assert_array_equal(obs.entities[n, :, 0, 0], np.array(hist) + 1000)
        np.testing.assert_array_equal(obs.extras[n, :, 0], hist)
        np.testing.assert_array_equal(actions[n, :, 0], chunk)
    # The first sample of an episode repeats its first observation and action; the last
    # sample repeats its last action.
    first = np.flatnonzero(idx.step == 0)
    np.testing.assert_array_equal(obs.ee[first, :, 0], [[0, 0, 0], [100, 100, 100]])
    np.testing.assert_array_equal(actions[first, :, 0], [[0.5, 0.5, 0.5, 1.5], [100.5, 100.5, 100.5, 101.5]])
    last = [5, 9]
    np.testing.assert_array_equal(obs.ee[last, :, 0], [[3, 4, 5], [101, 102, 103]])
    np.testing.assert_array_equal(actions[last, :, 0], [[3.5, 4.5, 5.5, 5.5], [101.5, 102.5, 103.5, 103.5]])


def test_make_dataset_transforms_whole_dataset_once():
    eps = [coded_episode(0, 5), coded_episode(1, 7), coded_episode(2, 3)]
    space = CountingSpace(history=2, chunk=3)
    data = make_dataset(eps, space)
    assert space.calls == [("obs", 15), ("actions", 15)]
    assert data.x.shape == (15, 4) and data.y.shape == (15, 3, 2) and len(data) == 15
    assert data.feature_names == space.feature_names
    # Sample (episode 1, t = 6, the last step): history ee.x = [105, 106], actions 105.5,
    # 106.5 and the repeated 106.5, relative to the current ee.x = 106.
    n = int(np.flatnonzero((data.episode == 1) & (data.step == 6))[0])
    np.testing.assert_array_equal(data.x[n], [105, 105, 106, 106])
    np.testing.assert_array_equal(data.y[n, :, 0], [-0.5, 0.5, 0.5])
    assert data.transform_s >= 0.0


def test_mismatched_episodes_raise():
    a = coded_episode(0, 4)
    b = coded_episode(1, 4)
    b = Episode(
        Observation(b.obs.ee, b.obs.entities[:, [0, 0]], b.obs.targets, b.obs.extras),
        b.actions,
        b.rewards,
        b.init,
        True,
    )
    with pytest.raises(ValueError, match="episodes"):
        gather_windows([a, b], 1, 1)
    with pytest.raises(ValueError, match="episodes"):
        gather_windows([], 1, 1)
    with pytest.raises(ValueError, match="history, chunk"):
        window_index([3], 0, 1)


def test_space_with_wrong_output_shape_raises():
    class Bad(CountingSpace):
        def transform_actions(self, obs, actions):
            return actions[:, :1]

    with pytest.raises(ValueError, match="transform_actions"):
        make_dataset([coded_episode(0, 4)], Bad(history=1, chunk=2))
