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
