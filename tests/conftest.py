"""Fixtures shared by several test files."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def train_py(tmp_path: Path) -> Callable[..., tuple[Path, str]]:
    """Run `python train.py --env ENV` at a tiny budget (3 demos, 3 + 5 starts, 1 seed, 1 epoch,
    CPU) into `tmp_path/run`, with extra `args`; asserts it exits 0 and returns (out, stdout)."""

    def run(env: str, *args: str, timeout: int = 600) -> tuple[Path, str]:
        out = tmp_path / "run"
        cmd = [sys.executable, str(ROOT / "train.py"), "--env", env, "--out", str(out), "--device", "cpu"]
        cmd += ["--data-dir", str(tmp_path / "data"), "--demos", "3", "--eval-id", "3", "--eval-ood", "5"]
        cmd += ["--seeds", "1", "--epochs", "1", *args]
        done = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=timeout)
        assert done.returncode == 0, done.stderr[-4000:]
        return out, done.stdout

    return run
