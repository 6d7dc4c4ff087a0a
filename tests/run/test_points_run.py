"""`train.py --obs points`: the run configuration of a point-cloud run, and a tiny run end to end
(trained, evaluated, its checkpoint acting from the cloud alone, resumed)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pst.run.config import make_run_config
from pst.tasks import get_task
from pst.transforms.point_clouds import PointCloudSpace, PushTSensor


def test_a_points_run_gets_the_sensor_the_encoder_and_cloud_spaces():
    cfg = make_run_config("rust-pusht", obs="points", points=32, noise=0.0, ball="crop")
    assert cfg.cloud == PushTSensor(n_points=32, noise=0.0)
    assert cfg.train.policy.cloud_points == 32
    space = cfg.space(get_task("rust-pusht"), "T2", 150.0)
    assert isinstance(space, PointCloudSpace) and space.ball == "crop" and space.n_points == 32
    d = cfg.to_dict()
    assert d["obs"] == "points" and d["cloud"]["n_points"] == 32 and d["train"]["policy"]["cloud_points"] == 32


def test_a_state_run_reads_as_before_clouds():
    d = make_run_config("rust-pusht").to_dict()
    assert not {"obs", "cloud", "ball"} & set(d)
    assert "cloud_points" not in d["train"]["policy"]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"noise": 2.0}, "points: --points, --noise"),
        ({"ball": "crop"}, "points: --points, --noise"),
        ({"obs": "pixels"}, "obs: expected one of state, points"),
        ({"obs": "points", "points": 0}, "n_points: expected an int >= 1"),
        ({"obs": "points", "dropout": 1.0}, "dropout: expected a value in"),
    ],
)
def test_bad_cloud_options_are_refused_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message):
        make_run_config("rust-pusht", **kwargs)


def test_a_task_without_a_sensor_refuses_points():
    with pytest.raises(ValueError, match="obs: aloha-pusht: no point-cloud sensor"):
        make_run_config("aloha-pusht", obs="points")


def test_a_tiny_points_run_trains_evaluates_acts_and_resumes(train_py):
    from pst.train import Agent

    out, stdout = train_py("rust-pusht", "--obs", "points", "--points", "16", "--ball", "crop")
    results = json.loads((out / "results.json").read_text())
    assert {r["space"] for r in results["summary"]} == {"P", "T1", "T2"}
    assert results["config"]["obs"] == "points" and results["config"]["ball"] == "crop"
    agent = Agent.from_checkpoint(out / "train" / "T2" / "seed0" / "last.pt", device="cpu")
    assert isinstance(agent.space, PointCloudSpace) and agent.space.n_points == 16
    obs = get_task("rust-pusht").observation(np.array([[[100.0, 100.0, 600.0, 900.0, 0.5]]]))
    assert agent.act(obs).shape == (1, 1, 2)
    run_json = json.loads((out / "train" / "T2" / "seed0" / "run.json").read_text())
    assert run_json["dims"]["d_in"] == 16 * 4
    # The same command again finds everything done.
    _, again = train_py("rust-pusht", "--obs", "points", "--points", "16", "--ball", "crop")
    assert "mlp on rust-pusht" in again


def test_auto_lam_on_clouds_does_not_depend_on_the_policys_history(tmp_path):
    """λ from the demonstrated clouds is the same for the MLP (history 1) and the DP (history 2):
    each step's cloud is measured on its own (the DP's run once failed here, asking a one-step
    cloud for two steps)."""
    from pst.run.job import resolve_lam

    task = get_task("rust-pusht")
    episodes = task.record_demos(2, 0, tmp_path / "demos.mcap")
    lams = {}
    for policy in ("mlp", "diffusion"):
        cfg = make_run_config("rust-pusht", policy, obs="points", points=16)
        assert cfg.lams == ("auto",)
        resolved, record = resolve_lam(cfg, episodes, task)
        assert record is not None and resolved.auto_lam == record["lam"] > 0
        lams[policy] = resolved.auto_lam
    assert lams["mlp"] == lams["diffusion"]
