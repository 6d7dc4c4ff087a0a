"""bf16 autocast: resolved per device, recorded, and harmless to learning; DDPM and DDIM
sampling of a trained diffusion policy give actions inside the demonstrated range."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from pst.device import bf16_native, resolve_precision
from pst.train import Agent, TrainConfig, train

from tests.train.test_loop import TINY_DP, _one_thread, episodes, pusht_like_space  # noqa: F401 (autouse fixture)


def test_precision_resolves_per_device():
    cpu = torch.device("cpu")
    assert resolve_precision("fp32", cpu) == "fp32" and resolve_precision("bf16", cpu) == "bf16"
    assert resolve_precision("auto", cpu) == ("bf16" if bf16_native(cpu) else "fp32")
    with pytest.raises(ValueError, match="precision"):
        resolve_precision("fp16", cpu)
    with pytest.raises(ValueError, match="precision"):
        TrainConfig(policy=TINY_DP, epochs=1, batch_size=4, precision="half")  # type: ignore[arg-type]


def _losses(tmp: Path, precision: str, seed: int) -> np.ndarray:
    policy = replace(TINY_DP, prediction_type="sample", lr=1e-3)
    cfg = TrainConfig(policy=policy, epochs=12, batch_size=16, checkpoint_every=12, precision=precision)  # type: ignore[arg-type]
    space = pusht_like_space(policy.history, policy.chunk)
    res = train(cfg, episodes(n=8), space, tmp / f"{precision}-{seed}", seed=seed, device="cpu", progress=False)
    assert json.loads(res.run_json.read_text())["precision"] == precision
    return np.array(res.losses)


def test_bf16_loss_curve_agrees_with_fp32_within_seed_noise(tmp_path: Path):
    fp32, bf16, other_seed = _losses(tmp_path, "fp32", 0), _losses(tmp_path, "bf16", 0), _losses(tmp_path, "fp32", 1)
    assert not np.array_equal(fp32, bf16)  # autocast did change the arithmetic
    assert np.abs(bf16 - fp32).mean() < np.abs(other_seed - fp32).mean()
    for curve in (fp32, bf16):
        assert curve[-3:].mean() < 0.75 * curve[:3].mean()


@pytest.mark.parametrize("sampler, steps", [("ddpm", 5), ("ddim", 5), ("ddim", 2)])
def test_trained_model_samples_actions_inside_the_demonstrated_range(tmp_path: Path, sampler, steps):
    policy = replace(TINY_DP, prediction_type="sample", lr=1e-3, sampler=sampler, num_inference_steps=steps)
    cfg = TrainConfig(policy=policy, epochs=6, batch_size=16, checkpoint_every=6)
    eps = episodes(n=8)
    space = pusht_like_space(policy.history, policy.chunk)  # P: actions are world positions
    res = train(cfg, eps, space, tmp_path / "run", seed=0, device="cpu", progress=False)
    agent = Agent.from_checkpoint(res.checkpoint, device="cpu", seed=3)
    obs = eps[0].obs
    history = type(obs)(*(np.stack([a[:2]] * 5) for a in (obs.ee, obs.entities, obs.targets, obs.extras)))
    actions = agent.act(history)
    demo = np.concatenate([e.actions for e in eps])
    assert actions.shape == (5, policy.n_action_steps, 2) and np.isfinite(actions).all()
    # clip_sample keeps the normalised chunk in [-1, 1], the min-max range of the demonstrations.
    assert (actions >= demo.min(0) - 1e-3).all() and (actions <= demo.max(0) + 1e-3).all()
    # Sampling is seeded: the same agent seed repeats, another one differs.
    agent.reset()
    np.testing.assert_array_equal(agent.act(history), actions)
    other = Agent.from_checkpoint(res.checkpoint, device="cpu", seed=4).act(history)
    assert not np.array_equal(other, actions)


def test_sampler_and_steps_can_be_overridden_at_load(tmp_path: Path):
    policy = replace(TINY_DP, prediction_type="sample")
    cfg = TrainConfig(policy=policy, epochs=1, batch_size=16)
    res = train(
        cfg,
        episodes(n=4),
        pusht_like_space(policy.history, policy.chunk),
        tmp_path / "run",
        seed=0,
        device="cpu",
        progress=False,
    )
    agent = Agent.from_checkpoint(res.checkpoint, device="cpu", sampler="ddim", num_inference_steps=2)
    assert type(agent.policy.sampler).__name__ == "DDIMScheduler"
    assert agent.policy.config.num_inference_steps == 2
    # The training noise schedule is the checkpoint's.
    assert agent.policy.noise_scheduler.config.num_train_timesteps == policy.num_train_timesteps
    assert type(Agent.from_checkpoint(res.checkpoint, device="cpu").policy.sampler).__name__ == "DDPMScheduler"
    with pytest.raises(ValueError, match="sampler"):
        Agent.from_checkpoint(res.checkpoint, device="cpu", sampler="euler")


def test_cpu_info_names_the_widest_isa_it_found():
    from pst.device import cpu_info, cpu_summary

    info = cpu_info()
    order = ["AMX-BF16", "AVX-512-BF16", "AVX-512", "AVX2"]
    assert set(info["flags"]) <= set(order) and info["cores"] >= 1
    # The widest flag present is the ISA; none present is `none` (or `unknown` without /proc/cpuinfo).
    assert info["isa"] == (min(info["flags"], key=order.index) if info["flags"] else info["isa"])
    assert info["isa"] in [*order, "none", "unknown"]
    assert cpu_summary() == f"{info['model']}, {info['isa']}, {info['cores']} cores"
