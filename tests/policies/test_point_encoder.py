"""pst.policies.point_encoder: the PointNet encoder (order-blind, mask-aware), the MLP and the
Diffusion Policy on cloud inputs, and the pooled normalisation of the points."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from pst.policies import DiffusionConfig, MLPConfig, Normalizer, config_from_dict, config_to_dict, make_policy
from pst.policies.point_encoder import PointNetEncoder, StepEncoder
from pst.transforms.problem_space import ColumnPool


def encoder() -> PointNetEncoder:
    torch.manual_seed(0)
    return PointNetEncoder(3, (16, 32), 8).eval()


def test_the_encoding_ignores_the_order_of_the_points():
    enc = encoder()
    pts, mask = torch.randn(4, 10, 3), torch.rand(4, 10) > 0.3
    perm = torch.randperm(10)
    torch.testing.assert_close(enc(pts, mask), enc(pts[:, perm], mask[:, perm]))


def test_empty_slots_do_not_count_whatever_they_hold():
    enc = encoder()
    pts, mask = torch.randn(4, 10, 3), torch.rand(4, 10) > 0.3
    mask[:, 0] = True
    other = pts.clone()
    other[~mask] = 1e3  # huge values in empty slots would win an unmasked max
    torch.testing.assert_close(enc(pts, mask), enc(other, mask))
    # The same cloud with its empty slots removed gives the same feature.
    one = enc(pts[:1, mask[0]], mask[:1, mask[0]])
    torch.testing.assert_close(enc(pts[:1], mask[:1]), one)


def test_a_cloud_with_no_point_has_one_fixed_feature():
    enc = encoder()
    none = torch.zeros(2, 10, dtype=torch.bool)
    out = enc(torch.randn(2, 10, 3), none)
    assert torch.isfinite(out).all()
    torch.testing.assert_close(out[0], out[1])


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="points, mask"):
        encoder()(torch.randn(2, 10, 3), torch.ones(2, 9, dtype=torch.bool))
    with pytest.raises(ValueError, match="n_points, channels"):
        StepEncoder(1, 10, 4, 4, (8,), 8)
    with pytest.raises(ValueError, match="cloud_points"):
        MLPConfig(cloud_points=-1)


def cloud_batch(b: int, n: int, proprio: int = 0) -> torch.Tensor:
    x = torch.randn(b, proprio + n * 4)
    cloud = x[:, proprio:].view(b, n, 4)
    cloud[..., 2] = (torch.rand(b, n) > 0.5).float()
    cloud[..., 3] = (torch.rand(b, n) > 0.2).float()
    return x


def test_the_mlp_on_clouds_learns_where_the_points_are():
    # The target is the mean position of the cloud's points: the encoder must read them.
    torch.manual_seed(0)
    cfg = MLPConfig(
        cloud_points=16, hidden_layers=2, hidden_dim=64, dropout=0.0, encoder_widths=(16, 32), encoder_dim=32
    )
    policy = make_policy(cfg, 2 + 16 * 4, 2)
    opt = policy.make_optimizer()
    x = cloud_batch(256, 16, proprio=2)
    c = x[:, 2:].view(256, 16, 4)
    w = c[..., 3:]
    y = ((c[..., :2] * w).sum(1) / w.sum(1).clamp(min=1))[:, None]
    losses = []
    for _ in range(150):
        loss, _ = policy({"x": x, "y": y})
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.5 * losses[0]
    assert policy.predict_action_chunk(x).shape == (256, 1, 2)


def test_the_diffusion_policy_encodes_each_step_and_trains_its_encoder():
    torch.manual_seed(0)
    cfg = DiffusionConfig(
        cloud_points=8, n_layers=1, d_model=16, n_heads=2, chunk=4, n_action_steps=2, num_inference_steps=2
    )
    policy = make_policy(cfg, 2 * 8 * 4, 2)
    params = {id(p) for g in policy.make_optimizer().param_groups for p in g["params"]}
    assert all(id(p) in params for p in policy.encoder.parameters())
    x = cloud_batch(5, 16)  # two steps of 8 slots
    loss, _ = policy({"x": x, "y": torch.randn(5, 4, 2)})
    loss.backward()
    assert all(p.grad is not None for p in policy.encoder.parameters())
    assert policy.predict_action_chunk(x).shape == (5, 4, 2)


def test_configs_without_a_cloud_read_as_before():
    d = config_to_dict(MLPConfig())
    assert "cloud_points" not in d and "encoder_widths" not in d
    cloud = MLPConfig(cloud_points=32, encoder_widths=(8, 16))
    assert config_from_dict(config_to_dict(cloud)) == cloud


def test_pooled_columns_share_one_map_from_the_points_alone():
    rng = np.random.default_rng(0)
    data = np.zeros((100, 6))  # proprio, then 2 slots of (x, mask) + one constant column
    data[:, 0] = rng.normal(5, 2, 100)
    data[:, 1], data[:, 3] = rng.normal(100, 10, 100), rng.normal(100, 10, 100)
    data[:, 2], data[:, 4] = rng.random(100) < 0.7, rng.random(100) < 0.7
    data[:, 1][data[:, 2] == 0] = 0.0  # empty slots hold zeros
    data[:, 3][data[:, 4] == 0] = 0.0
    pools = (ColumnPool((1, 3), weights=(2, 4)), ColumnPool((2, 4), identity=True))
    norm = Normalizer.fit(data, "standard", pools)
    points = np.concatenate([data[data[:, 2] == 1, 1], data[data[:, 4] == 1, 3]])
    scale, offset = norm.scale.numpy(), norm.offset.numpy()
    assert scale[1] == scale[3] and offset[1] == offset[3]
    np.testing.assert_allclose(scale[1], 1 / points.std(), rtol=1e-5)
    np.testing.assert_allclose(offset[1], -points.mean() / points.std(), rtol=1e-5)
    assert (scale[[2, 4]] == 1).all() and (offset[[2, 4]] == 0).all()
    np.testing.assert_allclose(scale[0], 1 / data[:, 0].std(), rtol=1e-5)  # its own column
    mm = Normalizer.fit(data, "minmax", pools)
    np.testing.assert_allclose(
        mm.normalize(torch.tensor([[0.0, points.min(), 0, points.max(), 0, 0]]))[0, [1, 3]], [-1, 1], atol=1e-5
    )
