"""The denoising transformer of Chi et al.'s Diffusion Policy (their `TransformerForDiffusion`
with `time_as_cond=True, obs_as_cond=True`), written from their description and code.

Encoder-decoder: the condition tokens (one diffusion-time token, then one token per
observation step) pass an encoder (a 2-layer Mish MLP, or transformer layers); the noisy
action chunk, one token per step, is decoded with self-attention over the chunk and
cross-attention onto the condition tokens. Pre-LayerNorm layers, GELU, feed-forward 4x.

The layers compute what `nn.TransformerDecoderLayer(norm_first=True)` computes (Chi et al.'s
choice), written out over `F.scaled_dot_product_attention`: torch's own layers break
`torch.compile`'s graph at every call (they inspect the mask's values to detect causality),
and this one does not, so the whole denoiser compiles into one graph.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


class SinusoidalPosEmb(nn.Module):
    """`(B,)` diffusion steps to `(B, dim)` sinusoidal features (sin half, then cos half)."""

    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        freq = torch.exp(torch.arange(half, device=t.device) * -(math.log(10000.0) / (half - 1)))
        arg = t.float()[:, None] * freq[None, :]
        return torch.cat((arg.sin(), arg.cos()), dim=-1)


class Attention(nn.Module):
    """Multi-head attention of `x (B, T_q, d)` onto `context (B, T_k, d)`; `mask (T_q, T_k)`
    is True where attention is allowed, None for all. `dropout` acts on the attention weights."""

    def __init__(self, d_model: int, n_heads: int, dropout: float):
        super().__init__()
        self.n_heads = n_heads
        self.dropout = dropout
        self.q_proj = nn.Linear(d_model, d_model)
        self.kv_proj = nn.Linear(d_model, 2 * d_model)
        self.out_proj = nn.Linear(d_model, d_model)

    def forward(self, x: torch.Tensor, context: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        b, t_q, d = x.shape
        h = self.n_heads
        q = self.q_proj(x).view(b, t_q, h, d // h).transpose(1, 2)
        k, v = self.kv_proj(context).view(b, context.shape[1], 2, h, d // h).permute(2, 0, 3, 1, 4)
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=self.dropout if self.training else 0.0)
        return self.out_proj(y.transpose(1, 2).reshape(b, t_q, d))


class DecoderLayer(nn.Module):
    """Pre-LN decoder layer: self-attention over the action tokens, cross-attention onto the
    condition tokens, a 4x GELU feed-forward; dropout on each residual branch as in torch's
    `TransformerDecoderLayer`."""

    def __init__(self, d_model: int, n_heads: int, dropout: float):
        super().__init__()
        self.norm1 = nn.LayerNorm(d_model)
        self.self_attn = Attention(d_model, n_heads, dropout)
        self.norm2 = nn.LayerNorm(d_model)
        self.cross_attn = Attention(d_model, n_heads, dropout)
        self.norm3 = nn.LayerNorm(d_model)
        self.ff = _feed_forward(d_model, dropout)
        self.dropout = nn.Dropout(dropout)

    def forward(
        self, x: torch.Tensor, memory: torch.Tensor, self_mask: torch.Tensor | None, memory_mask: torch.Tensor | None
    ) -> torch.Tensor:
        h = self.norm1(x)
        x = x + self.dropout(self.self_attn(h, h, self_mask))
        x = x + self.dropout(self.cross_attn(self.norm2(x), memory, memory_mask))
        return x + self.dropout(self.ff(self.norm3(x)))


class EncoderLayer(nn.Module):
    """Pre-LN encoder layer over the condition tokens (no mask)."""

    def __init__(self, d_model: int, n_heads: int, dropout: float):
        super().__init__()
        self.norm1 = nn.LayerNorm(d_model)
        self.self_attn = Attention(d_model, n_heads, dropout)
        self.norm2 = nn.LayerNorm(d_model)
        self.ff = _feed_forward(d_model, dropout)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.norm1(x)
        x = x + self.dropout(self.self_attn(h, h, None))
        return x + self.dropout(self.ff(self.norm2(x)))


class TransformerForDiffusion(nn.Module):
    """Predicts the noise (or the clean sample) of an action chunk.

    Args:
        action_dim: D_out, features per action step.
        horizon: T_A, action tokens.
        cond_dim: features per observation step.
        n_obs_steps: T_X, observation condition tokens.
        n_layers, n_heads, d_model: decoder depth, heads, token width.
        attn_dropout: dropout inside the layers; emb_dropout: on the embeddings.
        causal_attn: action token k sees action tokens <= k and condition tokens <= k + 1
            (the time token and observation steps <= k), as Chi et al. mask it.
        n_cond_layers: 0 for the MLP condition encoder, else transformer encoder layers.
    """

    def __init__(
        self,
        *,
        action_dim: int,
        horizon: int,
        cond_dim: int,
        n_obs_steps: int,
        n_layers: int,
        n_heads: int,
        d_model: int,
        attn_dropout: float,
        emb_dropout: float,
        causal_attn: bool,
        n_cond_layers: int,
    ):
        super().__init__()
        t_cond = 1 + n_obs_steps
        self.horizon = horizon
        self.n_obs_steps = n_obs_steps
        self.input_emb = nn.Linear(action_dim, d_model)
        self.pos_emb = nn.Parameter(torch.zeros(1, horizon, d_model))
        self.drop = nn.Dropout(emb_dropout)
        self.time_emb = SinusoidalPosEmb(d_model)
        self.cond_obs_emb = nn.Linear(cond_dim, d_model)
        self.cond_pos_emb = nn.Parameter(torch.zeros(1, t_cond, d_model))
        if n_cond_layers > 0:
            self.encoder: nn.Module = nn.Sequential(
                *(EncoderLayer(d_model, n_heads, attn_dropout) for _ in range(n_cond_layers))
            )
        else:
            self.encoder = nn.Sequential(nn.Linear(d_model, 4 * d_model), nn.Mish(), nn.Linear(4 * d_model, d_model))
        # Pre-LN is what keeps this deep decoder stable (Chi et al.).
        self.layers = nn.ModuleList(DecoderLayer(d_model, n_heads, attn_dropout) for _ in range(n_layers))
        if causal_attn:
            k, s = torch.meshgrid(torch.arange(horizon), torch.arange(t_cond), indexing="ij")
            self.register_buffer(
                "self_mask", torch.tril(torch.ones(horizon, horizon, dtype=torch.bool)), persistent=False
            )
            self.register_buffer("memory_mask", k >= s - 1, persistent=False)
        else:
            self.self_mask = None
            self.memory_mask = None
        self.ln_f = nn.LayerNorm(d_model)
        self.head = nn.Linear(d_model, action_dim)
        self.apply(_init_weights)
        nn.init.normal_(self.pos_emb, mean=0.0, std=0.02)
        nn.init.normal_(self.cond_pos_emb, mean=0.0, std=0.02)

    def forward(self, sample: torch.Tensor, timestep: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """`sample (B, T_A, D_out)`, `timestep (B,)` or scalar, `cond (B, T_X, cond_dim)`
        to `(B, T_A, D_out)`."""
        b = sample.shape[0]
        timestep = torch.as_tensor(timestep, device=sample.device).reshape(-1).expand(b)
        cond_tokens = torch.cat([self.time_emb(timestep)[:, None, :], self.cond_obs_emb(cond)], dim=1)
        memory = self.encoder(self.drop(cond_tokens + self.cond_pos_emb))
        x = self.drop(self.input_emb(sample) + self.pos_emb)
        for layer in self.layers:
            x = layer(x, memory, self.self_mask, self.memory_mask)
        return self.head(self.ln_f(x))

    def optim_groups(self, weight_decay: float) -> list[dict]:
        """AdamW groups as Chi et al. build them: decay on the weights of linear layers
        (attention projections included), none on biases, LayerNorms and positional embeddings."""
        decay: list[torch.nn.Parameter] = []
        no_decay: list[torch.nn.Parameter] = []
        for module in self.modules():
            for name, p in module.named_parameters(recurse=False):
                (decay if name == "weight" and isinstance(module, nn.Linear) else no_decay).append(p)
        return [{"params": decay, "weight_decay": weight_decay}, {"params": no_decay, "weight_decay": 0.0}]


def _feed_forward(d_model: int, dropout: float) -> nn.Sequential:
    """The 4x GELU feed-forward of a layer, with dropout after the activation (torch's layers)."""
    return nn.Sequential(
        nn.Linear(d_model, 4 * d_model), nn.GELU(), nn.Dropout(dropout), nn.Linear(4 * d_model, d_model)
    )


def _init_weights(module: nn.Module) -> None:
    if isinstance(module, nn.Linear):
        nn.init.normal_(module.weight, mean=0.0, std=0.02)
        if module.bias is not None:
            nn.init.zeros_(module.bias)
    elif isinstance(module, nn.LayerNorm):
        nn.init.zeros_(module.bias)
        nn.init.ones_(module.weight)
