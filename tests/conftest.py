"""Fixtures shared by several test files."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def pytest_sessionstart(session: pytest.Session) -> None:
    """Stop before any test when the installed pst is not this checkout's python/pst: a
    non-editable install left from an older commit would be what the tests import and check."""
    import pst

    installed, checkout = Path(pst.__file__).resolve().parent, ROOT / "python" / "pst"
    if installed == checkout.resolve():
        return
    stale = sorted(
        str(path.relative_to(checkout))
        for path in checkout.rglob("*.py")
        if not (installed / path.relative_to(checkout)).is_file()
        or (installed / path.relative_to(checkout)).read_bytes() != path.read_bytes()
    )
    if stale:
        pytest.exit(
            f"pst imported from {installed} differs from this checkout's python/pst in "
            f"{', '.join(stale[:5])}{' ...' if len(stale) > 5 else ''}: `make install` (or `make develop`) "
            "installs this checkout",
            returncode=4,
        )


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


def _tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory, policy) -> str:
    """A policy trained 2 epochs on 2 rust-pusht demos in T2: seconds on a CPU, enough to act."""
    import torch
    from pst.tasks import get_task
    from pst.train import TrainConfig, train

    pusht = get_task("rust-pusht")
    space = pusht.problem_space("T2", None, policy.history, policy.chunk)
    out = tmp_path_factory.mktemp(policy.type)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny networks: a second thread only waits on a loaded machine
    try:
        config = TrainConfig(policy=policy, epochs=2, batch_size=64)
        result = train(config, pusht.collect_demos(2, 0), space, out, seed=0, progress=False)
    finally:
        torch.set_num_threads(threads)
    return str(result.checkpoint)


@pytest.fixture(scope="session")
def mlp_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> str:
    """A tiny MLP checkpoint (`last.pt`) for the deployment tests."""
    from pst.policies.config import MLPConfig

    # A history and a chunk, so that the observation history and the action queue both matter.
    config = MLPConfig(hidden_layers=2, hidden_dim=32, history=2, chunk=5, n_action_steps=3)
    return _tiny_checkpoint(tmp_path_factory, config)


@pytest.fixture(scope="session")
def dp_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> str:
    """A tiny Diffusion Policy checkpoint (DDIM 3 steps) for the deployment tests."""
    from pst.policies.config import DiffusionConfig

    config = DiffusionConfig(
        n_layers=1,
        d_model=16,
        n_heads=2,
        chunk=6,
        n_action_steps=4,
        num_train_timesteps=10,
        sampler="ddim",
        num_inference_steps=3,
    )
    return _tiny_checkpoint(tmp_path_factory, config)
