"""`pst lambda --obs points`: λ from the reach of each class's cloud points, as a points run chooses it."""

from __future__ import annotations

import json

from pst.cli import main
from pst.tasks import get_task


def test_lambda_on_clouds_reads_each_class_reach(tmp_path, capsys):
    path = tmp_path / "demos.mcap"
    get_task("rust-pusht").record_demos(3, 0, path)
    capsys.readouterr()
    assert main(["lambda", str(path), "--json"]) == 0
    state = json.loads(capsys.readouterr().out)
    assert main(["lambda", str(path), "--obs", "points", "--points", "32", "--json"]) == 0
    cloud = json.loads(capsys.readouterr().out)
    assert set(cloud["quantiles"]) == {"block points", "goal points"}
    # The outline lies 20 px around the target and the T's face reaches past its keypoint: the
    # clouds reach farther than the poses do.
    assert cloud["quantiles"]["goal points"] > state["quantiles"]["goal"]
    assert cloud["quantiles"]["block points"] > state["quantiles"]["block"]


def test_lambda_on_clouds_refuses_bad_sensor_options(tmp_path, capsys):
    path = tmp_path / "demos.mcap"
    get_task("rust-pusht").record_demos(2, 0, path)
    capsys.readouterr()
    assert main(["lambda", str(path), "--obs", "points", "--points", "0"]) == 2
    assert "n_points: expected an int >= 1" in capsys.readouterr().err
    # Cloud options without --obs points: refused, as train.py refuses them, not the state λ.
    assert main(["lambda", str(path), "--points", "32", "--noise", "5"]) == 2
    assert "describe a point-cloud run (--obs points)" in capsys.readouterr().err
