"""λ from demonstrations alone (`pst.transforms.locality.choose_lam`): hand-made datasets with
known answers, and `pst lambda`'s output and refusals (`train.py --lam auto`, which resolves λ
this way, is tests/run/test_job_lam_auto.py)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from pst.cli import main
from pst.data.dataset import Layout, write_dataset
from pst.data.episode import Episode
from pst.transforms.locality import DEFAULT_QUANTILE, choose_lam, ee_distances, episode_distances
from pst.transforms.observation import Observation

LAYOUT = Layout("SE2", ("block",), ("goal",), (), ("x", "y"), ("x", "y", "theta"), 0.1)


def episode(block_x, goal_x, ee_x=0.0) -> Episode:
    """An SE(2) episode whose EE is at (ee_x, 0) and whose block and goal lie on the x axis."""
    block_x, goal_x = np.broadcast_arrays(np.asarray(block_x, dtype=float), np.asarray(goal_x, dtype=float))
    T = len(block_x)
    ee = np.zeros((T, 3))
    ee[:, 0] = ee_x
    block = np.zeros((T, 1, 3))
    block[:, 0, 0] = block_x
    goal = np.zeros((T, 1, 2))
    goal[:, 0, 0] = goal_x
    return Episode(Observation(ee, block, goal, np.zeros((T, 0))), np.zeros((T, 2)), np.zeros(T), np.zeros(3), True)


def write(tmp_path, episodes, layout=LAYOUT, name="d.mcap"):
    return write_dataset(
        tmp_path / name, episodes, layout=layout, task="rust-pusht", params={}, seed=0, source="scripted expert"
    )


# --- the statistic -------------------------------------------------------------------------


def test_one_entity_at_known_distances():
    # The block at 1, 2, ..., 100 from the EE (over two episodes), the goal at the EE.
    eps = [episode(np.arange(1.0, 51.0), 0.0), episode(np.arange(51.0, 101.0), 0.0)]
    dist = episode_distances(eps, ("block",), ("goal",))
    choice = choose_lam(dist)
    # numpy's 0.99 quantile of 1..100 is 99.01, rounded up to 3 significant digits: 99.1.
    assert choice.quantiles[0] == pytest.approx(99.01)
    assert choice.lam == 99.1 and choice.binding == "block" and choice.n_steps == 100
    assert choice.clipped.tolist() == [0.01, 0.0]  # only the step at 100 lies beyond
    assert choose_lam(dist, 1.0).lam == 100.0 and choose_lam(dist, 1.0).clipped.tolist() == [0.0, 0.0]
    assert choose_lam(dist, 0.5).lam == 50.5
    # The EE's own position does not matter, only the distances: the same data moved along x.
    moved = [episode(np.arange(1.0, 51.0) + 7, 7.0, ee_x=7.0), episode(np.arange(51.0, 101.0) + 7, 7.0, ee_x=7.0)]
    assert choose_lam(episode_distances(moved, ("block",), ("goal",))).lam == 99.1


def test_an_entity_never_near_the_ee_sets_lambda_so_it_is_never_clipped_beyond_one_percent():
    # The goal walks from 1 to 100 away; the block stays 500 away all the time.
    dist = episode_distances([episode(500.0, np.arange(1.0, 101.0))], ("block",), ("goal",))
    choice = choose_lam(dist)
    assert choice.lam == 500.0 and choice.binding == "block"
    assert choice.clipped.tolist() == [0.0, 0.0]
    assert "block's distance" in choice.describe() and "0.99 quantile" in choice.describe()
    record = choice.to_dict()
    assert record["lam"] == 500.0 and record["quantiles"]["goal"] == pytest.approx(99.01)


def test_rounding_up_never_clips_more_than_the_quantile():
    rng = np.random.default_rng(3)
    for scale in (1e-3, 0.3, 7.0, 150.0, 4e4):
        d = rng.uniform(0, scale, 1000)
        dist = episode_distances([episode(d, 0.0)], ("block",), ("goal",))
        choice = choose_lam(dist)
        assert choice.quantiles[0] <= choice.lam <= choice.quantiles[0] * 1.01
        assert float(f"{choice.lam:.3g}") == choice.lam
        assert choice.clipped[0] <= 1 - DEFAULT_QUANTILE + 1e-12


def test_bad_input_is_refused_naming_the_argument():
    empty_layout = Observation(np.zeros((3, 3)), np.zeros((3, 0, 3)), np.zeros((3, 0, 2)), np.zeros((3, 0)))
    with pytest.raises(ValueError, match="entity_names, target_names: the dataset names no entities"):
        choose_lam(ee_distances(empty_layout, (), ()))
    with pytest.raises(ValueError, match="episodes: the dataset has no episodes"):
        episode_distances([], ("block",), ("goal",))
    dist = episode_distances([episode(np.arange(1.0, 5.0), 0.0)], ("block",), ("goal",))
    for q in (0.0, -0.5, 1.5, float("nan"), True):
        with pytest.raises(ValueError, match="quantile"):
            choose_lam(dist, q)
    with pytest.raises(ValueError, match="lies at the EE"):
        choose_lam(episode_distances([episode(np.zeros(4), 0.0)], ("block",), ("goal",)))


# --- pst lambda ------------------------------------------------------------------------------


def test_pst_lambda_prints_the_value_the_curve_and_writes_the_figure(tmp_path, capsys):
    path = write(tmp_path, [episode(np.arange(1.0, 101.0), 0.0)])
    assert main(["lambda", str(path), "--json"]) == 0
    out = capsys.readouterr().out
    payload = json.loads(out)  # one JSON object, nothing else
    assert payload["lam"] == 99.1 and payload["binding"] == "block" and payload["quantile"] == 0.99
    assert payload["task_lam"] == 150.0 and payload["clipped_at_task_lam"] == {"block": 0.0, "goal": 0.0}
    curve = payload["curve"]
    assert len(curve["lam"]) == 50 and curve["lam"][-1] == 100.0 and curve["clipped"]["block"][-1] == 0.0
    assert curve["clipped"]["block"][0] == pytest.approx(0.98)  # beyond λ = 2: 3..100

    figure = tmp_path / "fig" / "lam.png"
    assert main(["lambda", str(path), "--quantile", "1", "--plot", str(figure)]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[1].startswith("λ = 100: the 1 quantile of block's distance")
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines()[3:5]}
    assert rows["block"][:2] == ["100", "100"] and rows["goal"][:2] == ["0", "0"]


@pytest.mark.parametrize("case", ["no episodes", "no entities", "missing", "bad quantile"])
def test_pst_lambda_refuses_bad_input_in_one_line(tmp_path, capsys, case):
    if case == "no episodes":
        argv, match = ["lambda", str(write(tmp_path, []))], "dataset: .* holds no episodes"
    elif case == "no entities":
        layout = Layout("SE2", (), (), (), ("x", "y"), ("x", "y", "theta"), 0.1)
        obs = Observation(np.zeros((3, 3)), np.zeros((3, 0, 3)), np.zeros((3, 0, 2)), np.zeros((3, 0)))
        path = write(tmp_path, [Episode(obs, np.zeros((3, 2)), np.zeros(3), np.zeros(3), True)], layout=layout)
        argv, match = ["lambda", str(path)], "names no entities and no targets"
    elif case == "missing":
        argv, match = ["lambda", str(tmp_path / "nope.mcap")], "dataset: .* does not exist"
    else:
        path = write(tmp_path, [episode(np.arange(1.0, 5.0), 0.0)])
        argv, match = ["lambda", str(path), "--quantile", "0"], "quantile"
    if case == "bad quantile":
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        assert exit_.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()[-1]  # argparse's usage line, then the error
    else:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1
    assert re.search(match, err), err
