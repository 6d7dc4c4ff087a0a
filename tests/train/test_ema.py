"""`pst.train.ema`: the EMA of the weights follows Chi et al.'s decay schedule (no averaging in
the first steps, then 1 - k^-power up to max_decay), and its copy is never trained."""

from __future__ import annotations

import pytest
import torch
from pst.train.ema import EMA
from torch import nn


def test_ema_follows_chi_et_al_decay_schedule():
    model = nn.Linear(2, 1)
    ema = EMA(model, power=0.75, max_decay=0.9999)
    history = []
    for k in range(4):
        with torch.no_grad():
            model.weight.fill_(float(k + 1))
        expected_decay = 0.0 if k < 2 else 1 - k**-0.75
        assert ema.decay() == pytest.approx(expected_decay)
        prev = ema.averaged.weight.clone()
        ema.update(model)
        history.append(ema.averaged.weight.clone())
        torch.testing.assert_close(history[-1], prev * expected_decay + (k + 1) * (1 - expected_decay))
    ema.updates = 10**9
    assert ema.decay() == 0.9999
    assert not any(p.requires_grad for p in ema.averaged.parameters())


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_the_update_is_bit_identical_to_the_per_tensor_loop(dtype):
    """One foreach call over all tensors does what `ema_p.mul_(d).add_(p, alpha=1 - d)` did per
    tensor, to the bit, on the weights' float32 (training keeps them float32, bf16 autocast
    included) and float64 (in bfloat16 the foreach path rounds once where the loop rounds twice)."""
    torch.manual_seed(0)
    model = nn.Sequential(nn.Linear(5, 7), nn.LayerNorm(7), nn.Linear(7, 3)).to(dtype)
    ema = EMA(model, power=0.75, max_decay=0.9999)
    loop = [p.detach().clone() for p in ema.averaged.parameters()]
    for _ in range(6):
        with torch.no_grad():
            for p in model.parameters():
                p.add_(torch.randn_like(p))
        d = ema.decay()
        for avg, p in zip(loop, model.parameters()):
            avg.mul_(d).add_(p.detach(), alpha=1.0 - d)
        ema.update(model)
    assert all(torch.equal(a, b) for a, b in zip(loop, ema.averaged.parameters()))
