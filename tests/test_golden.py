"""Golden test: a seeded tiny MLP training on a committed PushT dataset reproduces committed
numbers (the loss of each epoch, and the actions of the trained agent on fixed inputs).

It runs the whole path a real training runs: the dataset reader, the T2 problem space (Rust
frame changes and the λ-ball projection), training windows, the normaliser, the MLP with
dropout, Adam with a cosine schedule after warm-up, the EMA, the checkpoint and the `Agent`
rebuilt from it. A change that alters training results fails here. A change meant to alter
them regenerates both files, and the JSON's diff shows by how much:

    PYTHONPATH=python python tests/test_golden.py --regen

Tolerance: `RTOL` = 1e-5 relative, on the losses and on the actions (px). On one machine the
run is bit-identical (one thread, fp32, seeded). Elsewhere (another CPU's vector kernels,
another torch build) float32 results may round differently: the same run on observations
jittered by 1e-7 relative, a float32 rounding, moves the losses by 1.7e-7 and the actions by
2.3e-7 (`--noise` measures both), so 1e-5 leaves a factor of 40; a 1% higher learning rate
moves the losses by 4.2e-4 and the actions by 4.0e-5, and fails the test.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from pst.data.dataset import read_dataset
from pst.policies import MLPConfig
from pst.tasks.pusht import RustPushTTask
from pst.train import Agent, TrainConfig, train
from pst.transforms.observation import Observation

DATA = Path(__file__).parent / "fixtures"
DATASET = DATA / "golden-pusht.mcap"
EXPECTED = DATA / "golden-pusht.json"

N_EPISODES = 4
"""Expert demonstrations in the dataset, each cut to its first `EPISODE_STEPS` steps (the
file stays ~20 kB; the numbers need no solved episode, only fixed data)."""
EPISODE_STEPS = 40
SEED = 0
RTOL = 1e-5
"""Relative tolerance of every compared number (see the module's docstring)."""
CONFIG = TrainConfig(
    policy=MLPConfig(
        hidden_layers=2,
        hidden_dim=32,
        history=2,
        chunk=4,
        n_action_steps=2,
        lr_schedule="cosine",
        warmup_steps=2,
        ema=True,
    ),
    epochs=4,
    batch_size=32,
    checkpoint_every=4,
)
SPACE = RustPushTTask().problem_space("T2", 150.0, history=2, chunk=4)
"""The task's own T2 space: a change to how the task builds it is seen too."""
INPUT_STEPS = (1, 20, EPISODE_STEPS - 1)
"""The agent acts on the 2-step history ending at each of these steps of every episode."""


def run(out_dir: Path, config: TrainConfig = CONFIG, jitter: float = 0.0) -> dict[str, list]:
    """Train on the committed dataset in `out_dir`; the losses and the agent's actions.
    `jitter`: relative noise on the demonstrations' observations (`--noise`)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        episodes = read_dataset(DATASET).episodes
        if jitter:
            rng = np.random.default_rng(1)
            episodes = [replace(ep, obs=_jittered(ep.obs, jitter, rng)) for ep in episodes]
        result = train(config, episodes, SPACE, out_dir, seed=SEED, device="cpu", progress=False)
        agent = Agent.from_checkpoint(result.checkpoint, device="cpu")
        actions = agent.act(Observation.stack([ep.obs[t - 1 : t + 1] for ep in episodes for t in INPUT_STEPS]))
    finally:
        torch.set_num_threads(before)
    return {"losses": list(result.losses), "actions": actions.tolist()}


def test_training_reproduces_the_golden_numbers(tmp_path: Path):
    expected = json.loads(EXPECTED.read_text())
    got = run(tmp_path)
    np.testing.assert_allclose(got["losses"], expected["losses"], rtol=RTOL, err_msg="losses per epoch")
    np.testing.assert_allclose(got["actions"], expected["actions"], rtol=RTOL, err_msg="agent's actions (px)")


def test_the_golden_files_are_small_and_describe_the_run():
    assert DATASET.stat().st_size < 50_000
    data = read_dataset(DATASET)
    assert [len(ep) for ep in data.episodes] == [EPISODE_STEPS] * N_EPISODES
    expected = json.loads(EXPECTED.read_text())
    assert len(expected["losses"]) == CONFIG.epochs
    assert np.shape(expected["actions"]) == (N_EPISODES * len(INPUT_STEPS), CONFIG.policy.n_action_steps, 2)


def _jittered(obs: Observation, jitter: float, rng: np.random.Generator) -> Observation:
    return Observation(
        *(v * (1 + jitter * rng.standard_normal(v.shape)) for v in (obs.ee, obs.entities, obs.targets)), obs.extras
    )


def _relative_change(a: dict, b: dict) -> str:
    changes = {k: np.max(np.abs(np.subtract(a[k], b[k])) / np.abs(b[k])) for k in ("losses", "actions")}
    return ", ".join(f"{k} {v:.1e}" for k, v in changes.items())


def regenerate() -> None:
    """Collect the dataset with PushT's expert, then record the numbers of `run` on it."""
    from pst.data.dataset import write_dataset
    from pst.tasks import get_task

    task = get_task("rust-pusht")
    demos = task.collect_demos(N_EPISODES, SEED)
    if min(len(ep) for ep in demos) < EPISODE_STEPS:
        raise ValueError(f"EPISODE_STEPS: a demonstration is shorter than {EPISODE_STEPS} steps")
    episodes = [
        replace(
            ep,
            obs=ep.obs[:EPISODE_STEPS],
            actions=ep.actions[:EPISODE_STEPS],
            rewards=ep.rewards[:EPISODE_STEPS],
            success=False,
        )
        for ep in demos
    ]
    DATA.mkdir(exist_ok=True)
    write_dataset(
        DATASET,
        episodes,
        layout=task.layout,
        task=task.name,
        params=task.params(),
        seed=SEED,
        source=f"tests/test_golden.py --regen: expert demonstrations cut to {EPISODE_STEPS} steps",
    )
    with tempfile.TemporaryDirectory() as tmp:
        numbers = run(Path(tmp))
    EXPECTED.write_text(json.dumps(numbers, indent=1) + "\n")
    print(f"wrote {DATASET} ({DATASET.stat().st_size} bytes) and {EXPECTED}")


def noise() -> None:
    """How far float32 rounding noise and a 1% higher learning rate move the numbers."""
    with tempfile.TemporaryDirectory() as tmp:
        base = run(Path(tmp) / "base")
        rounding = run(Path(tmp) / "rounding", jitter=1e-7)
        lr = run(Path(tmp) / "lr", replace(CONFIG, policy=replace(CONFIG.policy, lr=CONFIG.policy.lr * 1.01)))
    print(f"inputs jittered by 1e-7 (float32 rounding): {_relative_change(rounding, base)}")
    print(f"learning rate +1%: {_relative_change(lr, base)}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--regen", action="store_true", help="rewrite tests/fixtures/golden-pusht.{mcap,json}")
    group.add_argument("--noise", action="store_true", help="measure the float noise and a small real change")
    args = parser.parse_args()
    if args.regen:
        regenerate()
    else:
        noise()
