"""`python train.py --env metaworld-pickplace|metaworld-assembly` end to end at a tiny budget:
collection with the expert, training in P/T1/T2, evaluation in worker processes, report.
About two minutes each on 2 cores, hence slow."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from pst.eval.report import EPISODE_KEYS

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.parametrize("env", ["metaworld-pickplace", "metaworld-assembly"])
def test_train_py_runs_end_to_end(tmp_path, env):
    out = tmp_path / "run"
    cmd = [sys.executable, str(ROOT / "train.py"), "--env", env, "--out", str(out), "--device", "cpu",
           "--data-dir", str(tmp_path / "data"), "--demos", "3", "--eval-id", "3", "--eval-ood", "5",
           "--seeds", "1", "--epochs", "1"]  # fmt: skip
    done = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-4000:]
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["env"] == env
    episodes = results["episodes"]
    assert len(episodes) == 3 * 8 and all(tuple(e) == EPISODE_KEYS for e in episodes)
    assert all(e["ood_distance"] == 0 for e in episodes if e["split"] == "id")
    assert all(0 < e["ood_distance"] <= 1 for e in episodes if e["split"] == "ood")
    for name in results["figures"].values():
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert (out / "report.md").exists()
    assert list((tmp_path / "data").glob(f"{env}-3-*.mcap"))
