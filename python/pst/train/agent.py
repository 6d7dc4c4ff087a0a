"""A trained policy that acts in the world, rebuilt from its checkpoint alone."""

from __future__ import annotations

import os
from dataclasses import replace
from typing import Any

import numpy as np
import torch

from pst.device import autocast, resolve_device, resolve_precision
from pst.policies import Normalizer, PolicyNetwork, make_policy
from pst.train.checkpoint import load_checkpoint
from pst.train.config import TrainConfig
from pst.transforms.observation import Observation
from pst.transforms.point_clouds import space_from_dict
from pst.transforms.problem_space import ProblemSpace


class Agent:
    """World-frame observation histories in, world-frame actions out, batched over envs.

    `act` runs: `space.transform_obs` -> normalise -> `policy.predict_action_chunk` ->
    unnormalise -> `space.inverse_action`, and returns the `n_action_steps` actions from the
    current step on (chunk entries `history - 1 ...`, see `pst.data.windows`).

    Attributes:
        history: T_X, observation steps `act` expects.
        n_action_steps: T_exec, actions `act` returns per env.
        chunk: T_A, actions the policy predicts.
        space: the problem space the policy was trained in.
        policy: the network (the EMA weights when the run kept an EMA and `use_ema`), in eval mode.
    """

    def __init__(
        self,
        policy: PolicyNetwork,
        x_norm: Normalizer,
        y_norm: Normalizer,
        space: ProblemSpace,
        n_action_steps: int,
        *,
        device: str = "auto",
        precision: str = "fp32",
        seed: int = 0,
    ):
        self.device = resolve_device(device)
        self.precision = resolve_precision(precision, self.device)
        self.policy = policy.to(self.device).eval()
        self.x_norm = x_norm.to(self.device)
        self.y_norm = y_norm.to(self.device)
        self.space = space
        self.history = int(space.history)
        self.chunk = int(space.chunk)
        self.n_action_steps = int(n_action_steps)
        self.seed = seed
        self._generator = torch.Generator(device=self.device)
        self.reset()

    @classmethod
    def from_checkpoint(
        cls,
        path: str | os.PathLike,
        device: str = "auto",
        *,
        use_ema: bool = True,
        seed: int = 0,
        precision: str | None = None,
        num_inference_steps: int | None = None,
        sampler: str | None = None,
    ) -> Agent:
        """The agent of a training checkpoint (`last.pt`).

        Args:
            path: the checkpoint.
            device: `auto` (CUDA if available), `cpu`, `cuda`, ...
            use_ema: act with the EMA weights when the run kept an EMA (Diffusion Policy).
            seed: seeds the sampling noise of diffusion policies (see `reset`).
            precision: `fp32`, `bf16` or `auto` for inference; None: the run's training precision.
            num_inference_steps: denoising steps of a diffusion policy; None: the checkpoint's.
            sampler: `ddpm` or `ddim` for a diffusion policy; None: the checkpoint's. The
                training noise schedule is kept either way.
        """
        state = load_checkpoint(path)
        config = TrainConfig.from_dict(state["train_config"])
        sampling: dict[str, Any] = {"num_inference_steps": num_inference_steps, "sampler": sampler}
        sampling = {k: v for k, v in sampling.items() if v is not None}
        if sampling:
            if config.policy.type != "diffusion":
                raise ValueError(f"{', '.join(sampling)}: only a diffusion policy denoises")
            config = replace(config, policy=replace(config.policy, **sampling))
        space = space_from_dict(state["space"])
        policy = make_policy(config.policy, state["dims"]["d_in"], state["dims"]["d_out"])
        weights = state["ema"]["model"] if use_ema and state["ema"] is not None else state["model"]
        policy.load_state_dict(weights)
        return cls(
            policy,
            Normalizer.from_state_dict(state["normalizer"]["x"]),
            Normalizer.from_state_dict(state["normalizer"]["y"]),
            space,
            config.policy.n_action_steps,
            device=device,
            precision=config.precision if precision is None else precision,
            seed=seed,
        )

    def reset(self) -> None:
        """Restart the sampling noise from `seed`, so that an evaluation repeats exactly."""
        self._generator.manual_seed(self.seed)

    def noise_state(self) -> torch.Tensor:
        """A copy of the sampling noise's state: `set_noise_state` with it undoes the noise an
        `act` drew, for a caller that refuses that act's result (`pst.deploy.PolicyRunner`)."""
        return self._generator.get_state()

    def set_noise_state(self, state: torch.Tensor) -> None:
        """Put back a state from `noise_state`."""
        self._generator.set_state(state)

    def act(self, obs_history: Observation) -> np.ndarray:
        """World-frame actions `(B, n_action_steps, D_a)` (float64) for `obs_history`, an
        `Observation` with leading shape `(B, T_X)` (the last step the current one)."""
        if obs_history.ee.ndim < 2 or obs_history.ee.shape[1] != self.history:
            raise ValueError(
                f"obs_history: expected leading shape (B, T_X={self.history}), got ee {obs_history.ee.shape}"
            )
        x = torch.from_numpy(np.asarray(self.space.transform_obs(obs_history), dtype=np.float32)).to(self.device)
        with torch.no_grad():
            with autocast(self.device, self.precision):
                pred = self.policy.predict_action_chunk(self.x_norm.normalize(x), generator=self._generator)
            pred = self.y_norm.unnormalize(pred.float())
        actions = self.space.inverse_action(obs_history, pred.double().cpu().numpy())
        # The chunk starts at the oldest observation step; execution starts at the current one.
        start = self.history - 1
        return actions[:, start : start + self.n_action_steps]
