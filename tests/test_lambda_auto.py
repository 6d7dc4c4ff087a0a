"""λ from demonstrations alone: `choose_lam` on hand-made datasets with known answers, `pst
lambda`, and `train.py --lam auto` resolving λ from the run's own demonstrations before any
training or evaluation set, and recording it."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from pst.cli import main
from pst.cli.args import lam_values
from pst.data.dataset import Layout, write_dataset
from pst.data.episode import Episode
from pst.run import job
from pst.run.config import make_run_config
from pst.transforms.locality import DEFAULT_QUANTILE, choose_lam, ee_distances, episode_distances
from pst.transforms.observation import Observation
from test_pipeline import ReachTask, tiny_base, tiny_config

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


# --- --lam auto ------------------------------------------------------------------------------


def test_lam_values_parse_auto_and_refuse_the_rest():
    import argparse

    assert lam_values("auto") == ("auto",)
    assert lam_values("auto,150, 300") == ("auto", 150.0, 300.0)
    for bad in ("auto,auto", "0", "-1,auto", "x", ""):
        with pytest.raises(argparse.ArgumentTypeError):
            lam_values(bad)


def test_run_config_keeps_auto_until_resolved(tmp_path):
    cfg = tiny_config(tmp_path, lams=("auto", 5.0))
    assert cfg.lams == ("auto", 5.0) and cfg.auto_lam is None
    with pytest.raises(ValueError, match="not resolved"):
        cfg.jobs()
    for bad in (("auto", "auto"), (0.0, "auto")):
        with pytest.raises(ValueError, match="lam"):
            tiny_config(tmp_path, lams=bad)
    # Without --lam, the default profile chooses λ from the data; the paper's profile, and a run
    # without T2 (where λ is unused), keep the task's own.
    assert tiny_config(tmp_path).lams == ("auto",)
    assert tiny_config(tmp_path, spaces=("P", "T1")).lams == (ReachTask.spec.default_lam,)
    paper = make_run_config("toy-reach", "mlp", "paper", task=ReachTask(), base=tiny_base(), device="cpu")
    assert paper.lams == (ReachTask.spec.default_lam,)


def test_lam_auto_resolves_from_the_demonstrations_before_training_and_is_recorded(tmp_path, monkeypatch):
    order, trained = [], []
    real_resolve, real_sets, real_train = job.resolve_lam, job.load_or_make_eval_sets, job.train_all

    def resolve(cfg, episodes, task):
        order.append("resolve")
        return real_resolve(cfg, episodes, task)

    def sets(*a, **k):
        order.append("eval sets")
        return real_sets(*a, **k)

    def train_all(train_cfg, episodes, jobs, **k):
        order.append("train")
        trained.append({j.tag for j in jobs})
        return real_train(train_cfg, episodes, jobs, **k)

    task = ReachTask()
    episodes = task.collect_demos(tiny_config(tmp_path).demos, 0)
    auto = choose_lam(episode_distances(episodes, task.layout.entities, task.layout.targets)).lam
    monkeypatch.setattr(job, "resolve_lam", resolve)
    monkeypatch.setattr(job, "load_or_make_eval_sets", sets)
    monkeypatch.setattr(job, "train_all", train_all)

    cfg = tiny_config(tmp_path, spaces=("T2",), seeds=(0,), lams=("auto", 5.0))
    out = tmp_path / "run"
    results = job.run(cfg, out, task=task, log=lambda *_: None)
    assert order == ["resolve", "eval sets", "train"] and trained == [{f"T2-lam{auto:g}", "T2-lam5"}]
    assert results["lam_choice"]["lam"] == auto and results["lam_choice"]["task_lam"] == task.spec.default_lam
    assert list(results["config"]["lams"]) == [auto, 5.0] and results["config"]["auto_lam"] == auto
    stored = json.loads((out / "run_config.json").read_text())
    assert stored["lams"] == [auto, 5.0] and stored["auto_lam"] == auto
    report = (out / "report.md").read_text()
    assert f"T2's λ = {auto:g} was chosen from the demonstrations alone (`--lam auto`)" in report
    assert f"The task's own λ (the paper's) is {task.spec.default_lam:g}" in report
    assert f"T2's λ = {auto:g} from the demonstrations" in job.summary_screen(results, out)
    # Resuming with the same command resolves to the same λ and is accepted; the resolved
    # numbers without `auto` are another configuration.
    again = job.run(cfg, out, task=task, log=lambda *_: None)
    assert again["episodes"] == results["episodes"]
    with pytest.raises(ValueError, match="differs in auto_lam"):
        job.run(
            tiny_config(tmp_path, spaces=("T2",), seeds=(0,), lams=(auto, 5.0)), out, task=task, log=lambda *_: None
        )


def test_a_run_without_auto_records_no_choice(tmp_path):
    cfg = tiny_config(tmp_path, spaces=("T2",), seeds=(0,), lams=(ReachTask.spec.default_lam,))
    results = job.run(cfg, tmp_path / "run", task=ReachTask(), log=lambda *_: None)
    assert "lam_choice" not in results and results["config"]["auto_lam"] is None
    assert "--lam auto" not in (tmp_path / "run" / "report.md").read_text()
