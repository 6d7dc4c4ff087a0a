"""The denoising transformer of Chi et al.'s Diffusion Policy (their `TransformerForDiffusion`
with `time_as_cond=True, obs_as_cond=True`), written from their description and code.

Encoder-decoder: the condition tokens (one diffusion-time token, then one token per
observation step) pass an encoder (a 2-layer Mish MLP, or transformer layers); the noisy
action chunk, one token per step, is decoded with self-attention over the chunk and
cross-attention onto the condition tokens. Pre-LayerNorm layers, GELU, feed-forward 4x.
"""

from __future__ import annotations

import math

import torch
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
            enc_layer = nn.TransformerEncoderLayer(
                d_model, n_heads, 4 * d_model, attn_dropout, activation="gelu", batch_first=True, norm_first=True
            )
            self.encoder: nn.Module = nn.TransformerEncoder(enc_layer, n_cond_layers, enable_nested_tensor=False)
        else:
            self.encoder = nn.Sequential(nn.Linear(d_model, 4 * d_model), nn.Mish(), nn.Linear(4 * d_model, d_model))
        # Pre-LN ("norm_first") is what keeps this deep decoder stable (Chi et al.).
        dec_layer = nn.TransformerDecoderLayer(
            d_model, n_heads, 4 * d_model, attn_dropout, activation="gelu", batch_first=True, norm_first=True
        )
        self.decoder = nn.TransformerDecoder(dec_layer, n_layers)
        if causal_attn:
            # Additive masks: 0 where attention is allowed, -inf where it is not.
            tgt = torch.tril(torch.ones(horizon, horizon, dtype=torch.bool))
            k, s = torch.meshgrid(torch.arange(horizon), torch.arange(t_cond), indexing="ij")
            mem = k >= s - 1
            self.register_buffer("tgt_mask", _additive(tgt), persistent=False)
            self.register_buffer("memory_mask", _additive(mem), persistent=False)
        else:
            self.tgt_mask = None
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
        x = self.decoder(tgt=x, memory=memory, tgt_mask=self.tgt_mask, memory_mask=self.memory_mask)
        return self.head(self.ln_f(x))

    def optim_groups(self, weight_decay: float) -> list[dict]:
        """AdamW groups as Chi et al. build them: decay on the weights of linear and
        attention layers, none on biases, LayerNorms and positional embeddings."""
        decay, no_decay = [], []
        for module in self.modules():
            for name, p in module.named_parameters(recurse=False):
                is_weight = name.endswith("weight") and not name.startswith("bias")
                if is_weight and isinstance(module, (nn.Linear, nn.MultiheadAttention)):
                    decay.append(p)
                else:
                    no_decay.append(p)
        return [{"params": decay, "weight_decay": weight_decay}, {"params": no_decay, "weight_decay": 0.0}]


def _additive(allowed: torch.Tensor) -> torch.Tensor:
    return torch.zeros(allowed.shape).masked_fill(~allowed, float("-inf"))


def _init_weights(module: nn.Module) -> None:
    if isinstance(module, nn.Linear):
        nn.init.normal_(module.weight, mean=0.0, std=0.02)
        if module.bias is not None:
            nn.init.zeros_(module.bias)
    elif isinstance(module, nn.MultiheadAttention):
        for name in ("in_proj_weight", "q_proj_weight", "k_proj_weight", "v_proj_weight"):
            if getattr(module, name) is not None:
                nn.init.normal_(getattr(module, name), mean=0.0, std=0.02)
        for name in ("in_proj_bias", "bias_k", "bias_v"):
            if getattr(module, name) is not None:
                nn.init.zeros_(getattr(module, name))
    elif isinstance(module, nn.LayerNorm):
        nn.init.zeros_(module.bias)
        nn.init.ones_(module.weight)
