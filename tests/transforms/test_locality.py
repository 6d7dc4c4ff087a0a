"""EE distances of entities and targets (what T2's λ-ball clips), checked against the T1
features of the problem space itself, and `pst info`'s table of them."""

from __future__ import annotations

import numpy as np
import pytest
from pst.cli import main
from pst.data.dataset import Layout, write_dataset
from pst.data.episode import Episode
from pst.transforms import ProblemSpace
from pst.transforms.locality import ee_distances
from pst.transforms.observation import Observation


def random_obs(rng: np.random.Generator, dim: int, n: int) -> Observation:
    if dim == 2:
        pose = lambda *s: np.concatenate([rng.uniform(-2, 2, (*s, 2)), rng.uniform(-3, 3, (*s, 1))], -1)  # noqa: E731
    else:

        def pose(*s):
            q = rng.normal(size=(*s, 4))
            return np.concatenate([rng.uniform(-2, 2, (*s, 3)), q / np.linalg.norm(q, axis=-1, keepdims=True)], -1)

    return Observation(pose(n, 1), pose(n, 1, 2), rng.uniform(-2, 2, (n, 1, 1, dim)), np.zeros((n, 1, 0)))


@pytest.mark.parametrize("dim, frame", [(2, "translation"), (2, "full"), (3, "yaw"), (3, "full")])
def test_distances_are_the_norms_of_t1_positions_and_beyond_counts_what_t2_clips(dim, frame):
    obs = random_obs(np.random.default_rng(dim), dim, 300)
    names = ("block", "tool"), ("goal",)
    spaces = {
        kind: ProblemSpace(
            kind=kind,
            dim=dim,
            frame=frame,
            action="delta",
            entity_names=names[0],
            target_names=names[1],
            lam=1.5 if kind == "T2" else None,
            history=1,
            chunk=1,
            rotation="sincos" if dim == 2 else "quat",
        )
        for kind in ("T1", "T2")
    }
    t1, t2 = (spaces[k].transform_obs(obs) for k in ("T1", "T2"))
    dist = ee_distances(obs, *names)
    assert dist.names == ("block", "tool", "goal") and dist.distances.shape == (300, 3)
    axes = ("x", "y", "z")[:dim]
    for i, name in enumerate(dist.names):
        cols = [spaces["T1"].feature_names.index(f"{name}.{a}") for a in axes]
        np.testing.assert_allclose(dist.distances[:, i], np.linalg.norm(t1[:, cols], axis=1), atol=1e-9)
        moved = np.abs(t2[:, cols] - t1[:, cols]).max(axis=1) > 1e-12
        assert dist.beyond(1.5)[i] == pytest.approx(moved.mean())
    assert 0 < dist.beyond(1.5).min() and dist.beyond(1.5).max() < 1
    assert (dist.beyond(100.0) == 0).all()


def test_bad_names_and_radii_are_refused():
    obs = random_obs(np.random.default_rng(0), 2, 4)
    with pytest.raises(ValueError, match="entity_names, target_names"):
        ee_distances(obs, ("block",), ("goal",))
    dist = ee_distances(obs, ("a", "b"), ("goal",))
    for lam in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="lam"):
            dist.beyond(lam)


def test_info_prints_the_share_beyond_each_lambda(tmp_path, capsys):
    layout = Layout("SE2", ("block",), ("goal",), (), ("x", "y"), ("x", "y", "theta"), 0.1)
    T = 4
    block = np.zeros((T, 1, 3))
    block[:, 0, 0] = [10.0, 20.0, 30.0, 40.0]
    obs = Observation(np.zeros((T, 3)), block, np.full((T, 1, 2), [0.0, 100.0]), np.zeros((T, 0)))
    episode = Episode(obs, np.zeros((T, 2)), np.zeros(T), np.array([10.0, 0.0, 0.0]), True)
    path = write_dataset(
        tmp_path / "d.mcap", [episode], layout=layout, task="rust-pusht", params={}, seed=0, source="scripted expert"
    )
    assert main(["info", str(path), "--lam", "25,150"]) == 0
    rows = {line.split()[0]: line.split()[1:] for line in capsys.readouterr().out.splitlines() if line.strip()}
    assert rows["block"][-2:] == ["50.0%", "0.0%"] and rows["goal"][-2:] == ["100.0%", "0.0%"]
    assert rows["block"][3] == "40"  # max
    # Without --lam: the task's own λ (PushT 150 px).
    assert main(["info", str(path)]) == 0
    assert "beyond λ=150" in capsys.readouterr().out
