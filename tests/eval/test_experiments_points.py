"""Point-cloud runs are experiments of their own (one per sensor and ball), never merged with
the state runs of the same recipe, and not in the paper's grid (the statistics figure, the claims)."""

from __future__ import annotations

import copy
import json
from pathlib import Path

from pst.eval.experiments import group_experiments

ROOT = Path(__file__).resolve().parents[2]


def test_points_runs_group_by_sensor_and_ball_apart_from_the_state_run():
    state = json.loads((ROOT / "docs" / "runs" / "pusht-mlp-default" / "results.json").read_text())
    points = copy.deepcopy(state)
    cloud = {"n_points": 64, "goal_fraction": 0.25, "noise": 2.0, "dropout": 0.05, "seed": 0}
    points["config"].update(obs="points", cloud=cloud, ball="project")
    for r in points["episodes"]:
        r["final_reward"] -= 1.0  # other results for the same space, λ and seed
    crop = copy.deepcopy(points)
    crop["config"]["ball"] = "crop"
    experiments = group_experiments([("state", state), ("points", points), ("crop", crop)])
    by_obs = {e.observation: e for e in experiments}
    assert set(by_obs) == {
        "state",
        "points (64 slots, noise 2 px, dropout 0.05, project)",
        "points (64 slots, noise 2 px, dropout 0.05, crop)",
    }
    assert [e.in_figure for e in experiments] == [e.observation == "state" for e in experiments]
    assert by_obs["points (64 slots, noise 2 px, dropout 0.05, crop)"].slug.endswith(
        "-points-64-slots-noise-2-px-dropout-0.05-crop"
    )
    assert "points (64 slots" in by_obs["points (64 slots, noise 2 px, dropout 0.05, project)"].label
