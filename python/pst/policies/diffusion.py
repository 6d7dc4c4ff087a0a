"""Diffusion Policy, transformer variant (Chi et al.), with diffusers' DDPM/DDIM schedulers.

Training: noise the normalised action chunk at a uniformly drawn diffusion step and regress,
conditioned on the observation steps, what `DiffusionConfig.prediction_type` names (MSE): the
noise (`epsilon`, the paper's and the config's default) or the clean chunk (`sample`, which the
default profile of `pst.tasks.spec.QUICK` trains: it learns in few CPU steps). Inference: start
from Gaussian noise and denoise `num_inference_steps` times.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from diffusers import DDIMScheduler, DDPMScheduler

from pst.policies.base import Batch, PolicyNetwork
from pst.policies.config import DiffusionConfig
from pst.policies.point_encoder import step_encoder
from pst.policies.transformer import TransformerForDiffusion


class DiffusionPolicy(PolicyNetwork):
    """Observation tokens come from the flat problem-space input `x (B, D_in)`: the problem
    space lays features out step-major (oldest step first), so `x.view(B, T_X, D_in / T_X)`
    gives one token per observation step."""

    def __init__(self, config: DiffusionConfig, d_in: int, d_out: int):
        super().__init__(d_in, d_out, config.history, config.chunk)
        if d_in % config.history:
            raise ValueError(f"d_in: expected a multiple of history={config.history} (step-major features), got {d_in}")
        self.config = config
        # A point cloud in the input: each observation token is its step's encoded cloud.
        self.encoder = step_encoder(config, d_in)
        self.model = TransformerForDiffusion(
            action_dim=d_out,
            horizon=config.chunk,
            cond_dim=d_in // config.history if self.encoder is None else self.encoder.out_dim,
            n_obs_steps=config.history,
            n_layers=config.n_layers,
            n_heads=config.n_heads,
            d_model=config.d_model,
            attn_dropout=config.attn_dropout,
            emb_dropout=config.emb_dropout,
            causal_attn=config.causal_attn,
            n_cond_layers=config.n_cond_layers,
        )
        sched = dict(
            num_train_timesteps=config.num_train_timesteps,
            beta_schedule=config.beta_schedule,
            clip_sample=config.clip_sample,
            prediction_type=config.prediction_type,
        )
        self.noise_scheduler = DDPMScheduler(variance_type="fixed_small", **sched)
        self.sampler = (
            self.noise_scheduler
            if config.sampler == "ddpm"
            else DDIMScheduler(set_alpha_to_one=True, steps_offset=0, **sched)
        )

    def _cond(self, x: torch.Tensor) -> torch.Tensor:
        if self.encoder is not None:
            return self.encoder(x)
        return x.view(x.shape[0], self.history, self.d_in // self.history)

    def forward(self, batch: Batch) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        x, y = self.check_batch(batch)
        noise = torch.randn_like(y)
        t = torch.randint(0, self.config.num_train_timesteps, (y.shape[0],), device=y.device)
        noisy = self.noise_scheduler.add_noise(y, noise, t)
        pred = self.model(noisy, t, self._cond(x))
        target = noise if self.config.prediction_type == "epsilon" else y
        loss = F.mse_loss(pred, target)
        return loss, {"loss": loss.detach()}

    @torch.no_grad()
    def predict_action_chunk(self, x: torch.Tensor, *, generator: torch.Generator | None = None) -> torch.Tensor:
        self.check_x(x)
        cond = self._cond(x)
        sample = torch.randn((x.shape[0], self.chunk, self.d_out), generator=generator, device=x.device)
        # set_timesteps mutates the scheduler; it is idempotent for a fixed step count.
        self.sampler.set_timesteps(self.config.num_inference_steps, device=x.device)
        for t in self.sampler.timesteps:
            # Under bf16 autocast the network's output is bf16; the sampler's update stays fp32.
            out = self.model(sample, t, cond).float()
            sample = self.sampler.step(out, t, sample, generator=generator).prev_sample
        return sample

    def make_optimizer(self) -> torch.optim.Optimizer:
        groups = self.model.optim_groups(self.config.weight_decay)
        if self.encoder is not None:
            # As the transformer's: weight decay on the linear weights, none on biases and LayerNorms.
            linear = [m.weight for m in self.encoder.modules() if isinstance(m, torch.nn.Linear)]
            ids = {id(p) for p in linear}
            groups[0]["params"] = list(groups[0]["params"]) + linear
            groups[1]["params"] = list(groups[1]["params"]) + [p for p in self.encoder.parameters() if id(p) not in ids]
        return torch.optim.AdamW(groups, lr=self.config.lr, betas=self.config.betas)
