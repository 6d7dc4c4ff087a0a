"""The end-to-end example (integrations/lerobot_env_pst/examples/pusht_t2.py) at a tiny budget:
LeRobot's own `lerobot-train` trains through pst's T2 steps, the checkpoint reloads with them,
and `lerobot-eval` rolls it out on pst's OOD starts through the env plugin. Slow: two LeRobot
CLIs and full 300-step episodes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

# A submodule: in an env without LeRobot, tests/lerobot itself imports as a namespace package `lerobot`.
pytest.importorskip("lerobot.processor", reason="needs lerobot (Python >= 3.12): make lerobot-env && make test-lerobot")

EXAMPLE = Path(__file__).resolve().parents[2] / "integrations" / "lerobot_env_pst" / "examples" / "pusht_t2.py"


@pytest.mark.slow
def test_example_trains_reloads_and_evaluates_through_lerobot(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, str(EXAMPLE), "--out", str(out), "--demos", "4", "--steps", "6", "--episodes", "2"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stderr[-4000:]
    assert "LeRobotDataset v3.0" in done.stdout
    assert "checkpoints/last/pretrained_model: T2, lambda" in done.stdout
    preprocessor = json.loads((out / "train/checkpoints/last/pretrained_model/policy_preprocessor.json").read_text())
    assert "pst_problem_space_observation" in [s["registry_name"] for s in preprocessor["steps"]]
    overall = json.loads((out / "eval" / "eval_info.json").read_text())["overall"]
    assert overall["n_episodes"] == 2
