"""The training loop: resume after an interruption ends where an uninterrupted run ends,
checkpoints act alone, normalisation statistics come from the transformed data."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from pst.data.episode import Episode
from pst.data.windows import make_dataset
from pst.policies import DiffusionConfig, MLPConfig
from pst.train import Agent, TrainConfig, load_checkpoint, train
from pst.transforms.observation import Observation
from pst.transforms.problem_space import ProblemSpace

TINY_MLP = MLPConfig(hidden_layers=2, hidden_dim=32)
TINY_DP = DiffusionConfig(
    n_layers=2,
    n_heads=2,
    d_model=32,
    chunk=4,
    n_action_steps=2,
    num_train_timesteps=5,
    num_inference_steps=5,
    warmup_steps=3,
)


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def episodes(n: int = 6, length: int = 15, seed: int = 0) -> list[Episode]:
    """A planar point EE pushing one block towards a fixed goal; the action is the next EE
    position, a smooth function of the observation."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        ee = np.zeros((length, 3))
        ee[0, :2] = rng.uniform(100, 400, 2)
        block = np.tile(np.r_[rng.uniform(150, 350, 2), rng.uniform(-np.pi, np.pi)], (length, 1))
        actions = np.zeros((length, 2))
        for t in range(length):
            actions[t] = ee[t, :2] + 0.2 * (block[t, :2] - ee[t, :2])
            if t + 1 < length:
                ee[t + 1, :2] = actions[t]
        obs = Observation(ee, block[:, None, :], np.tile([[[256.0, 256.0]]], (length, 1, 1)), np.zeros((length, 0)))
        out.append(Episode(obs, actions, np.zeros(length), block[0].copy(), True))
    return out


def pusht_like_space(history: int, chunk: int, kind: str = "P") -> ProblemSpace:
    return ProblemSpace(
        kind=kind,  # type: ignore[arg-type]
        dim=2,
        frame="translation",
        action="absolute",
        entity_names=("block",),
        target_names=("goal",),
        lam=150.0 if kind == "T2" else None,
        history=history,
        chunk=chunk,
    )


def config_for(policy, epochs: int = 4) -> TrainConfig:
    return TrainConfig(policy=policy, epochs=epochs, batch_size=16, checkpoint_every=2)


class Interrupt(Exception):
    pass


def interrupt_at(epoch: int):
    def callback(done: int, loss: float) -> None:
        if done == epoch:
            raise Interrupt

    return callback


@pytest.mark.parametrize("policy", [TINY_MLP, TINY_DP], ids=["mlp", "diffusion"])
def test_interrupted_run_resumes_bit_identical(tmp_path: Path, policy):
    eps = episodes()
    space = pusht_like_space(policy.history, policy.chunk)
    cfg = config_for(policy)
    full = train(cfg, eps, space, tmp_path / "full", seed=3, device="cpu", progress=False)
    # Killed during epoch 3: the checkpoint of epoch 2 is the last one on disk.
    with pytest.raises(Interrupt):
        train(cfg, eps, space, tmp_path / "cut", seed=3, device="cpu", progress=False, on_epoch_end=interrupt_at(3))
    assert load_checkpoint(tmp_path / "cut" / "last.pt")["epoch"] == 2
    resumed = train(cfg, eps, space, tmp_path / "cut", seed=3, device="cpu", progress=False)
    assert resumed.resumed_from == 2 and resumed.epochs == 4
    assert resumed.losses == full.losses
    a, b = load_checkpoint(full.checkpoint), load_checkpoint(resumed.checkpoint)
    for part in ("model", "ema"):
        if a[part] is None:
            assert b[part] is None
            continue
        sa = a[part] if part == "model" else a[part]["model"]
        sb = b[part] if part == "model" else b[part]["model"]
        for k in sa:
            assert torch.equal(sa[k], sb[k]), k
    for k, v in a["optimizer"]["state"].items():
        for name, t in v.items():
            assert torch.equal(torch.as_tensor(t), torch.as_tensor(b["optimizer"]["state"][k][name]))
    assert a["lr_scheduler"]["last_epoch"] == b["lr_scheduler"]["last_epoch"]
    # A different seed gives different weights: the comparison above can fail.
    other = train(cfg, eps, space, tmp_path / "other", seed=4, device="cpu", progress=False)
    assert other.losses != full.losses


def test_checkpoint_holds_everything_and_no_temp_files(tmp_path: Path):
    eps = episodes()
    space = pusht_like_space(2, 4)
    result = train(config_for(TINY_DP, epochs=2), eps, space, tmp_path, seed=0, device="auto", progress=False)
    state = load_checkpoint(result.checkpoint)
    for key in (
        "model",
        "ema",
        "optimizer",
        "lr_scheduler",
        "rng",
        "epoch",
        "train_config",
        "normalizer",
        "space",
        "versions",
    ):
        assert key in state, key
    assert state["ema"]["updates"] == result.steps and state["epoch"] == 2
    # Cosine schedule stepped per batch: it has run all steps and decayed to 0.
    assert state["lr_scheduler"]["last_epoch"] == result.steps == 2 * 6
    assert state["lr_scheduler"]["_last_lr"] == [0.0, 0.0]
    assert ProblemSpace.from_dict(state["space"]) == space
    assert TrainConfig.from_dict(state["train_config"]) == config_for(TINY_DP, epochs=2)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["last.pt", "run.json"]
    record = json.loads((tmp_path / "run.json").read_text())
    assert record["status"] == "finished" and record["seed"] == 0 and record["epochs_completed"] == 2
    assert set(record["versions"]) == {"pst", "torch", "numpy", "python", "platform", "cpu", "git", "native"}
    assert record["feature_names"] == list(space.feature_names) and record["n_samples"] == 6 * 15
    assert len(record["losses"]) == 2 and record["timing"]["steps"] == result.steps


def test_mlp_learning_rate_stays_at_the_papers_value(tmp_path: Path):
    result = train(
        config_for(TINY_MLP, epochs=2),
        episodes(),
        pusht_like_space(1, 1),
        tmp_path,
        seed=0,
        device="cpu",
        progress=False,
    )
    state = load_checkpoint(result.checkpoint)
    assert state["lr_scheduler"]["_last_lr"] == [1e-3] and state["ema"] is None
    assert state["optimizer"]["param_groups"][0]["weight_decay"] == 1e-5


def test_resuming_into_another_runs_directory_is_refused(tmp_path: Path):
    eps = episodes()
    space = pusht_like_space(1, 1)
    train(config_for(TINY_MLP, epochs=2), eps, space, tmp_path, seed=0, device="cpu", progress=False)
    with pytest.raises(ValueError, match="seed"):
        train(config_for(TINY_MLP, epochs=2), eps, space, tmp_path, seed=1, device="cpu", progress=False)
    with pytest.raises(ValueError, match="dataset_sha256"):
        train(config_for(TINY_MLP, epochs=2), episodes(seed=9), space, tmp_path, seed=0, device="cpu", progress=False)
    with pytest.raises(ValueError, match="history, chunk"):
        train(config_for(TINY_MLP), eps, pusht_like_space(2, 1), tmp_path / "x", seed=0, device="cpu", progress=False)


def test_normaliser_statistics_are_those_of_the_transformed_data(tmp_path: Path):
    eps = episodes()
    space = pusht_like_space(1, 1, "T1")
    result = train(config_for(TINY_MLP, epochs=1), eps, space, tmp_path, seed=0, device="cpu", progress=False)
    norm = load_checkpoint(result.checkpoint)["normalizer"]
    data = make_dataset(eps, space)
    rel = data.y.reshape(-1, 2)
    # T1 targets are the next EE position in the current EE's frame: action - ee.
    np.testing.assert_allclose(rel, np.concatenate([e.actions - e.obs.ee[:, :2] for e in eps]), atol=1e-9)
    world = np.concatenate([e.actions for e in eps])
    np.testing.assert_allclose(norm["y"]["scale"].numpy(), 1.0 / rel.std(0), rtol=1e-5)
    np.testing.assert_allclose(norm["y"]["offset"].numpy(), -rel.mean(0) / rel.std(0), rtol=1e-5)
    # World-frame statistics are far from these (the peers' bug would give them).
    assert np.all(np.abs(1.0 / world.std(0) - norm["y"]["scale"].numpy()) > 0.1 / world.std(0))
    np.testing.assert_allclose(norm["x"]["scale"].numpy()[:4], 1.0 / data.x[:, :4].std(0), rtol=1e-5)


@pytest.mark.parametrize("kind", ["P", "T2"])
@pytest.mark.parametrize("policy", [TINY_MLP, TINY_DP], ids=["mlp", "diffusion"])
def test_agent_from_checkpoint_acts_batched_in_world_frame(tmp_path: Path, policy, kind):
    eps = episodes()
    space = pusht_like_space(policy.history, policy.chunk, kind)
    result = train(config_for(policy, epochs=2), eps, space, tmp_path, seed=0, device="cpu", progress=False)
    agent = Agent.from_checkpoint(result.checkpoint, "cpu", seed=11)
    assert (agent.history, agent.n_action_steps, agent.chunk) == (policy.history, policy.n_action_steps, policy.chunk)
    obs = Observation.stack([eps[i % len(eps)].obs[i % 5 : i % 5 + policy.history] for i in range(9)])
    actions = agent.act(obs)
    assert actions.shape == (9, policy.n_action_steps, 2) and actions.dtype == np.float64
    # The same pipeline by hand: transform, normalise, predict, unnormalise, inverse.
    state = load_checkpoint(result.checkpoint)
    x = torch.from_numpy(space.transform_obs(obs)).float()
    x = x * state["normalizer"]["x"]["scale"] + state["normalizer"]["x"]["offset"]
    agent.reset()
    pred = agent.policy.predict_action_chunk(x, generator=agent._generator)
    pred = (pred - state["normalizer"]["y"]["offset"]) / state["normalizer"]["y"]["scale"]
    start = policy.history - 1
    expected = space.inverse_action(obs, pred.double().numpy())[:, start : start + policy.n_action_steps]
    agent.reset()
    np.testing.assert_allclose(agent.act(obs), expected, rtol=1e-6, atol=1e-6)
    # A diffusion agent acts with the EMA weights, and repeats itself after reset.
    if state["ema"] is not None:
        ema_w = state["ema"]["model"]["model.head.weight"]
        assert torch.equal(agent.policy.state_dict()["model.head.weight"], ema_w)
        assert not torch.equal(ema_w, state["model"]["model.head.weight"])
    with pytest.raises(ValueError, match="obs_history"):
        agent.act(Observation.stack([eps[0].obs[0 : policy.history + 1]] * 2))


@pytest.mark.slow
def test_mlp_learns_the_synthetic_expert(tmp_path: Path):
    eps = episodes(n=40, length=30)
    space = pusht_like_space(1, 1)
    cfg = TrainConfig(
        policy=replace(MLPConfig(), hidden_layers=3, hidden_dim=128, dropout=0.0), epochs=150, batch_size=128
    )
    result = train(cfg, eps, space, tmp_path, seed=0, device="cpu", progress=False)
    assert result.losses[-1] < 0.1 * result.losses[0]
    agent = Agent.from_checkpoint(result.checkpoint, "cpu")
    held_out = episodes(n=5, length=30, seed=123)
    obs = Observation.stack([e.obs[t : t + 1] for e in held_out for t in range(0, 30, 5)])
    truth = np.stack([e.actions[t] for e in held_out for t in range(0, 30, 5)])
    err = np.linalg.norm(agent.act(obs)[:, 0] - truth, axis=-1)
    # Against the best constant guess, the mean action, whose error is the actions' spread.
    mean_guess = np.linalg.norm(truth - truth.mean(0), axis=-1)
    assert np.median(err) < 0.05 * np.median(mean_guess), (np.median(err), np.median(mean_guess))


def test_training_restores_subnormal_floats_when_it_returns(tmp_path: Path):
    # train() flushes denormals for speed; the flag is process-wide and must not outlive it.
    tiny = np.array([1e-40], dtype=np.float32)
    train(
        config_for(TINY_MLP, epochs=1),
        episodes(n=2),
        pusht_like_space(1, 1),
        tmp_path,
        seed=0,
        device="cpu",
        progress=False,
    )
    assert (torch.from_numpy(tiny) * 1.0).item() != 0.0
