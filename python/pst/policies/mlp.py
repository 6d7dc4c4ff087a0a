"""Deterministic MLP behavioural cloning, as in the paper's appendix."""

from __future__ import annotations

import torch
from torch import nn

from pst.policies.base import Batch, PolicyNetwork
from pst.policies.config import MLPConfig
from pst.policies.point_encoder import step_encoder


class MLPPolicy(PolicyNetwork):
    """`hidden_layers` x (Linear, ReLU, Dropout), then a linear head to the flat chunk.

    With a point cloud in the input (`config.cloud_points`), each observation step first passes
    the PointNet encoder (`pst.policies.point_encoder.StepEncoder`), trained with the MLP.

    Loss: the 2-norm of the action error per predicted step, averaged over the batch
    (and the chunk), `mean_b,k ||y_bk - yhat_bk||_2`, in normalised space.
    """

    def __init__(self, config: MLPConfig, d_in: int, d_out: int):
        super().__init__(d_in, d_out, config.history, config.chunk)
        self.config = config
        self.encoder = step_encoder(config, d_in)
        layers: list[nn.Module] = []
        width = d_in if self.encoder is None else config.history * self.encoder.out_dim
        for _ in range(config.hidden_layers):
            layers += [nn.Linear(width, config.hidden_dim), nn.ReLU(), nn.Dropout(config.dropout)]
            width = config.hidden_dim
        layers.append(nn.Linear(width, config.chunk * d_out))
        self.net = nn.Sequential(*layers)

    def _predict(self, x: torch.Tensor) -> torch.Tensor:
        h = x if self.encoder is None else self.encoder(x).flatten(1)
        return self.net(h).view(x.shape[0], self.chunk, self.d_out)

    def forward(self, batch: Batch) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        x, y = self.check_batch(batch)
        err = torch.linalg.vector_norm(self._predict(x) - y, dim=-1)
        loss = err.mean()
        return loss, {"loss": loss.detach()}

    @torch.no_grad()
    def predict_action_chunk(self, x: torch.Tensor, *, generator: torch.Generator | None = None) -> torch.Tensor:
        self.check_x(x)
        return self._predict(x)

    def make_optimizer(self) -> torch.optim.Optimizer:
        return torch.optim.Adam(self.parameters(), lr=self.config.lr, weight_decay=self.config.weight_decay)
