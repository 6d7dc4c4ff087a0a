"""Policies and the normaliser: the papers' settings, shapes, masks, losses."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import torch
from pst.policies import (
    DiffusionConfig,
    DiffusionPolicy,
    MLPConfig,
    MLPPolicy,
    Normalizer,
    config_from_dict,
    config_to_dict,
    make_policy,
)
from torch import nn

TINY_DP = DiffusionConfig(
    n_layers=2, n_heads=2, d_model=32, chunk=6, n_action_steps=3, num_train_timesteps=5, num_inference_steps=5
)


# ---- normaliser ----------------------------------------------------------------------------


def test_standard_normaliser_zero_mean_unit_std_and_constant_columns():
    rng = np.random.default_rng(0)
    data = np.stack([rng.normal(5.0, 3.0, 500), np.full(500, 7.0), rng.uniform(-1, 1, 500)], axis=-1)
    norm = Normalizer.fit(data, "standard")
    z = norm.normalize(torch.from_numpy(data).float()).double().numpy()
    np.testing.assert_allclose(z[:, [0, 2]].mean(0), 0.0, atol=1e-5)
    np.testing.assert_allclose(z[:, [0, 2]].std(0), 1.0, atol=1e-5)
    # A constant feature is shifted to 0, not blown up by 1/std.
    np.testing.assert_allclose(z[:, 1], 0.0, atol=1e-6)
    assert norm.scale[1] == 1.0
    back = norm.unnormalize(torch.from_numpy(z).float()).double().numpy()
    np.testing.assert_allclose(back, data, rtol=1e-5, atol=1e-4)


def test_minmax_normaliser_maps_range_to_unit_interval_pooled_over_chunk():
    rng = np.random.default_rng(1)
    data = rng.uniform(-50, 250, size=(100, 4, 3))
    data[..., 2] = -2.0
    norm = Normalizer.fit(data, "minmax")
    z = norm.normalize(torch.from_numpy(data).float()).numpy()
    np.testing.assert_allclose(z[..., :2].reshape(-1, 2).min(0), -1.0, atol=1e-5)
    np.testing.assert_allclose(z[..., :2].reshape(-1, 2).max(0), 1.0, atol=1e-5)
    np.testing.assert_allclose(z[..., 2], 0.0, atol=1e-6)
    restored = Normalizer.from_state_dict(norm.state_dict())
    torch.testing.assert_close(restored.scale, norm.scale)
    torch.testing.assert_close(restored.offset, norm.offset)


def test_normaliser_bad_input():
    with pytest.raises(ValueError, match="data"):
        Normalizer.fit(np.zeros((0, 3)), "standard")
    with pytest.raises(ValueError, match="data"):
        Normalizer.fit(np.array([[np.nan, 1.0]]), "minmax")
    with pytest.raises(ValueError, match="mode"):
        Normalizer.fit(np.ones((3, 2)), "zscore")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"\(\.\.\., 2\)"):
        Normalizer.fit(np.ones((3, 2)), "minmax").normalize(torch.ones(4, 3))


# ---- MLP -----------------------------------------------------------------------------------


def test_mlp_paper_architecture_and_optimiser():
    policy = make_policy(MLPConfig(), d_in=10, d_out=2)
    assert isinstance(policy, MLPPolicy)
    linears = [m for m in policy.modules() if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(10, 512)] + [(512, 512)] * 4 + [(512, 2)]
    assert sum(isinstance(m, nn.ReLU) for m in policy.modules()) == 5
    assert [m.p for m in policy.modules() if isinstance(m, nn.Dropout)] == [0.05] * 5
    opt = policy.make_optimizer()
    assert isinstance(opt, torch.optim.Adam)
    assert opt.defaults["lr"] == 1e-3 and opt.defaults["weight_decay"] == 1e-5


def test_mlp_loss_is_mean_two_norm_of_action_error():
    torch.manual_seed(0)
    policy = MLPPolicy(MLPConfig(hidden_layers=2, hidden_dim=16, chunk=3, n_action_steps=2), d_in=4, d_out=2).eval()
    x, y = torch.randn(5, 4), torch.randn(5, 3, 2)
    loss, info = policy({"x": x, "y": y})
    pred = policy.predict_action_chunk(x)
    assert pred.shape == (5, 3, 2)
    expected = (pred - y).pow(2).sum(-1).sqrt().mean()
    torch.testing.assert_close(loss, expected)
    torch.testing.assert_close(info["loss"], expected)


# ---- Diffusion Policy ----------------------------------------------------------------------


def test_diffusion_full_size_has_about_nine_million_parameters():
    # PushT under P with T_X = 2: 2 x (ee 2 + block 4 + goal 2) inputs, 2 action features.
    policy = make_policy(DiffusionConfig(), d_in=16, d_out=2)
    n = sum(p.numel() for p in policy.parameters())
    assert 8.9e6 < n < 9.1e6, n
    layers = policy.model.layers
    assert len(layers) == 8 and layers[0].self_attn.n_heads == 4 and layers[0].self_attn.q_proj.in_features == 256
    assert layers[0].ff[0].out_features == 1024 and layers[0].dropout.p == 0.01 and layers[0].self_attn.dropout == 0.01


def test_decoder_layer_computes_what_torch_pre_ln_decoder_layer_computes():
    # Chi et al. use nn.TransformerDecoderLayer(norm_first=True, activation="gelu"); ours is
    # written out for torch.compile. With the same weights and masks they must agree.
    from pst.policies.transformer import DecoderLayer

    torch.manual_seed(0)
    d, h = 32, 4
    ours = DecoderLayer(d, h, dropout=0.0).eval()
    ref = nn.TransformerDecoderLayer(d, h, 4 * d, 0.0, activation="gelu", batch_first=True, norm_first=True).eval()
    with torch.no_grad():
        for mine, theirs in ((ours.self_attn, ref.self_attn), (ours.cross_attn, ref.multihead_attn)):
            theirs.in_proj_weight.copy_(torch.cat([mine.q_proj.weight, mine.kv_proj.weight]))
            theirs.in_proj_bias.copy_(torch.cat([mine.q_proj.bias, mine.kv_proj.bias]))
            theirs.out_proj.weight.copy_(mine.out_proj.weight)
            theirs.out_proj.bias.copy_(mine.out_proj.bias)
        for mine, theirs in ((ours.ff[0], ref.linear1), (ours.ff[3], ref.linear2)):
            theirs.weight.copy_(mine.weight)
            theirs.bias.copy_(mine.bias)
        for mine, theirs in ((ours.norm1, ref.norm1), (ours.norm2, ref.norm2), (ours.norm3, ref.norm3)):
            mine.weight.normal_()
            mine.bias.normal_()
            theirs.load_state_dict(mine.state_dict())
    x, memory = torch.randn(3, 6, d), torch.randn(3, 3, d)
    self_mask = torch.tril(torch.ones(6, 6, dtype=torch.bool))
    memory_mask = torch.rand(6, 3) > 0.3
    memory_mask[:, 0] = True
    expected = ref(x, memory, tgt_mask=~self_mask, memory_mask=~memory_mask)
    torch.testing.assert_close(ours(x, memory, self_mask, memory_mask), expected, atol=1e-5, rtol=1e-5)


def test_diffusion_schedulers_follow_chi_et_al():
    policy = make_policy(DiffusionConfig(), d_in=16, d_out=2)
    cfg = policy.noise_scheduler.config
    assert (cfg.num_train_timesteps, cfg.beta_schedule, cfg.variance_type) == (100, "squaredcos_cap_v2", "fixed_small")
    assert cfg.clip_sample and cfg.prediction_type == "epsilon"
    assert policy.sampler is policy.noise_scheduler
    ddim = make_policy(replace(DiffusionConfig(), sampler="ddim", num_inference_steps=16), d_in=16, d_out=2)
    assert type(ddim.sampler).__name__ == "DDIMScheduler" and ddim.sampler.config.num_train_timesteps == 100


def test_diffusion_weight_decay_only_on_linear_and_attention_weights():
    policy = make_policy(TINY_DP, d_in=8, d_out=2)
    opt = policy.make_optimizer()
    assert isinstance(opt, torch.optim.AdamW) and opt.defaults["betas"] == (0.9, 0.95) and opt.defaults["lr"] == 1e-4
    names = {id(p): n for n, p in policy.named_parameters()}
    decay = {names[id(p)] for p in opt.param_groups[0]["params"]}
    no_decay = {names[id(p)] for p in opt.param_groups[1]["params"]}
    assert opt.param_groups[0]["weight_decay"] == 0.1 and opt.param_groups[1]["weight_decay"] == 0.0
    assert decay | no_decay == set(names.values()) and not decay & no_decay
    assert all(n.endswith("weight") and "norm" not in n for n in decay)
    assert {"model.pos_emb", "model.cond_pos_emb", "model.ln_f.weight"} <= no_decay
    assert "model.layers.0.self_attn.kv_proj.weight" in decay
    assert "model.layers.0.cross_attn.out_proj.weight" in decay
    assert all(("bias" in n or "norm" in n or "ln_f" in n or "pos_emb" in n) for n in no_decay)


def test_diffusion_attention_is_causal_over_actions_and_observation_steps():
    torch.manual_seed(0)
    policy = make_policy(TINY_DP, d_in=8, d_out=2).eval()
    model = policy.model
    sample, t = torch.randn(3, 6, 2), torch.tensor([1, 2, 3])
    cond = torch.randn(3, 2, 4)
    base = model(sample, t, cond)
    later = sample.clone()
    later[:, 4:] += 1.0
    out = model(later, t, cond)
    torch.testing.assert_close(out[:, :4], base[:, :4])
    assert not torch.allclose(out[:, 4:], base[:, 4:])
    # Action token 0 sees the time token and observation step 0 only (Chi et al.'s memory mask).
    newer_obs = cond.clone()
    newer_obs[:, 1] += 1.0
    out = model(sample, t, newer_obs)
    torch.testing.assert_close(out[:, 0], base[:, 0])
    assert not torch.allclose(out[:, 1:], base[:, 1:])


def test_diffusion_loss_regresses_the_noise():
    policy = make_policy(TINY_DP, d_in=8, d_out=2).eval()
    x, y = torch.randn(4, 8), torch.rand(4, 6, 2) * 2 - 1
    torch.manual_seed(3)
    loss, _ = policy({"x": x, "y": y})
    torch.manual_seed(3)
    noise = torch.randn_like(y)
    t = torch.randint(0, 5, (4,))
    pred = policy.model(policy.noise_scheduler.add_noise(y, noise, t), t, x.view(4, 2, 4))
    torch.testing.assert_close(loss, (pred - noise).pow(2).mean())
    loss.backward()
    assert policy.model.head.weight.grad is not None


@pytest.mark.parametrize("sampler", ["ddpm", "ddim"])
def test_diffusion_sampling_is_seeded_and_clipped(sampler):
    policy = make_policy(replace(TINY_DP, sampler=sampler), d_in=8, d_out=2).eval()
    x = torch.randn(7, 8)
    a = policy.predict_action_chunk(x, generator=torch.Generator().manual_seed(5))
    b = policy.predict_action_chunk(x, generator=torch.Generator().manual_seed(5))
    c = policy.predict_action_chunk(x, generator=torch.Generator().manual_seed(6))
    assert a.shape == (7, 6, 2)
    torch.testing.assert_close(a, b)
    assert not torch.allclose(a, c)
    assert a.abs().max() <= 1.0


def test_diffusion_needs_step_major_inputs():
    with pytest.raises(ValueError, match="d_in"):
        make_policy(TINY_DP, d_in=7, d_out=2)
    with pytest.raises(ValueError, match=r"x: expected \(B, 8\)"):
        make_policy(TINY_DP, d_in=8, d_out=2).predict_action_chunk(torch.zeros(2, 6))


# ---- configs and registry ------------------------------------------------------------------


def test_configs_round_trip_and_validate():
    for cfg in (MLPConfig(dropout=0.1), TINY_DP, DiffusionConfig(chunk=10, attn_dropout=0.3)):
        assert config_from_dict(config_to_dict(cfg)) == cfg
    assert isinstance(make_policy(TINY_DP, 8, 2), DiffusionPolicy)
    with pytest.raises(ValueError, match="n_action_steps"):
        DiffusionConfig(chunk=4, n_action_steps=8)
    # Execution starts at chunk entry history - 1, so 8 of 8 do not fit with two observations.
    with pytest.raises(ValueError, match="n_action_steps"):
        DiffusionConfig(chunk=8, n_action_steps=8)
    assert DiffusionConfig(chunk=9, n_action_steps=8).n_action_steps == 8
    with pytest.raises(ValueError, match="d_model"):
        DiffusionConfig(d_model=30, n_heads=4)
    with pytest.raises(ValueError, match="config"):
        config_from_dict({"type": "vae"})
    with pytest.raises(ValueError, match="config"):
        make_policy("mlp", 3, 2)  # type: ignore[arg-type]


def test_an_mlp_policy_and_the_agent_do_not_import_diffusers():
    """diffusers costs seconds to import; acting from (or building) an MLP checkpoint must not pay it."""
    child = (
        "import sys\n"
        "from pst.train.agent import Agent\n"
        "from pst.policies import MLPConfig, make_policy\n"
        "make_policy(MLPConfig(hidden_layers=1, hidden_dim=8), 4, 2)\n"
        "assert 'diffusers' not in sys.modules, 'diffusers imported'\n"
        "from pst.policies import DiffusionPolicy\n"
        "assert 'diffusers' in sys.modules and DiffusionPolicy.__name__ == 'DiffusionPolicy'\n"
    )
    result = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
