"""`aloha-pusht`: the paper's real-robot PushT (PushT-Real) as a pipeline task, on the simulated
single ALOHA arm of `pst/AlohaPushT-v0` (pst.envs.aloha_pusht; docs/ALOHA_PUSHT.md).

Lengths are metres, angles radians. Initial states are the T's `(x, y, yaw)`: its keypoint
position and heading, as the env's reset option takes them. ID starts are uniform in the
paper's ID rectangle, OOD starts uniform in its OOD rectangle minus the ID one; the heading is
uniform in [0, 2π). Starts whose keypoint lies within `MIN_START_DISTANCE` of the target are
redrawn (already solved, and the relative distance moved is undefined there).

`ood_distance` is the largest normalised outward excess over the four sides of the ID
rectangle (as for the Meta-World tasks): 0 inside, 1 on the OOD rectangle's edge.
"""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np

from pst.data.dataset import Layout
from pst.data.episode import Episode
from pst.envs import aloha_pusht as env_mod
from pst.tasks.base import DEMO_TAIL, BatchEnv, batched_expert_episodes
from pst.tasks.regions import RectangleRegionsTask
from pst.tasks.spec import QUICK, PaperRecipe, QuickProfile, SpaceTemplate, TaskSpec
from pst.transforms.observation import Observation

MIN_START_DISTANCE = 0.05
"""Starts with the keypoint closer than this to the target (metres) are redrawn."""


class AlohaPushTTask(RectangleRegionsTask):
    """Push the T to the fixed target with one ALOHA arm, under tracker noise and actuation error."""

    name = "aloha-pusht"
    id_low, id_high = env_mod.ID_LOW, env_mod.ID_HIGH
    ood_low, ood_high = env_mod.OOD_LOW, env_mod.OOD_HIGH
    layout = Layout(
        pose="SE3",
        entities=("t",),
        targets=("target",),
        extras=("gripper",),
        actions=("x", "y", "z", "qw", "qx", "qy", "qz", "gripper"),
        init=("x", "y", "yaw"),
        dt=env_mod.CONTROL_DT,
    )
    spec = TaskSpec(
        horizon=env_mod.HORIZON,
        n_demos=200,
        # The paper's 15 ID + 15 OOD hardware rollouts; the default profile evaluates far more.
        n_eval_id=15,
        n_eval_ood=15,
        default_lam=0.225,
        # The reward is minus the T's distance to the target (m): 10% of its 3 cm success distance.
        margin=0.1 * env_mod.SUCCESS_DISTANCE,
        # The paper's action space: the absolute EE pose (position, quaternion) and the normalised
        # gripper; T1 and T2 use the whole EE pose as their frame.
        space=SpaceTemplate(dim=3, frame="full", action="absolute", rotation="quat", action_extra_names=("gripper",)),
        paper={
            # The paper trains no MLP on the robot: PushT's simulated recipe.
            "mlp": PaperRecipe(epochs=1200, batch_size=1024, seeds=8),
            # Its PushT-Real column: T_A,p 16, T_A,e 6, 1750 epochs, attention dropout 0.1, DDIM with
            # 16 inference steps (100 in training), one seed.
            "diffusion": PaperRecipe(
                epochs=1750,
                batch_size=256,
                seeds=1,
                policy={
                    "chunk": 16,
                    "n_action_steps": 6,
                    "attn_dropout": 0.1,
                    "sampler": "ddim",
                    "num_inference_steps": 16,
                },
            ),
        },
        quick={
            "mlp": QuickProfile(epochs=60, batch_size=256, seeds=3, eval_id=100, eval_ood=450),
            # The CPU recipe that learns on PushT (`QUICK`), at PushT's optimiser-step budget: 25.9 k
            # demonstrated steps at batch 128 are 203 steps per epoch, 54 epochs ~ PushT's 10,800
            # steps. From the paper's PushT-Real column: T_A,e 6 and DDIM with 16 steps.
            "diffusion": dataclasses.replace(
                QUICK["diffusion"],
                epochs=54,
                eval_id=100,
                eval_ood=450,
                policy={**QUICK["diffusion"].policy, "n_action_steps": 6, "num_inference_steps": 16},
            ),
        },
    )

    def params(self) -> dict:
        return {
            **super().params(),
            "target": env_mod.TARGET.tolist(),
            "success_distance": env_mod.SUCCESS_DISTANCE,
            "id_rectangle": [env_mod.ID_LOW.tolist(), env_mod.ID_HIGH.tolist()],
            "ood_rectangle": [env_mod.OOD_LOW.tolist(), env_mod.OOD_HIGH.tolist()],
            "realism": _realism_params(),
            "demo_tail": DEMO_TAIL,
        }

    def _check_inits(self, inits: np.ndarray) -> np.ndarray:
        arr = np.asarray(inits, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ValueError(f"inits: expected T poses of shape (n, 3) = (x, y, yaw), got {arr.shape}")
        if not np.isfinite(arr).all():
            raise ValueError("inits: contains non-finite values")
        return arr

    def _feasible(self, inits: np.ndarray) -> np.ndarray:
        """Starts with the keypoint at least `MIN_START_DISTANCE` from the target."""
        return np.linalg.norm(inits[:, :2] - env_mod.TARGET, axis=1) >= MIN_START_DISTANCE

    def teleop_binding(self) -> _AlohaTeleop:
        """The mouse moves the pusher in the table plane: the pointer's point of the table (on
        the top camera's view) at pushing height, with the expert's orientation, gripper closed."""
        return _AlohaTeleop()

    def make_batch_env(self, inits: np.ndarray) -> BatchEnv:
        """One env per row of `inits` in worker processes (pst.envs.process_pool), reset to it,
        its noise seeded by the start (`noise_seed`): a start sees the same noise in every run."""
        from pst.envs.process_pool import ProcessBatchEnv

        inits = self._check_inits(inits)
        options = [{"object_pose": tuple(map(float, p)), "noise_seed": noise_seed(p)} for p in inits]
        return ProcessBatchEnv(env_mod.AlohaPushTEnv, options)

    def collect_demos(self, n: int, seed: int) -> list[Episode]:
        """`n` expert episodes (`expert_episodes`) from `sample_initial_states("id", n, seed)`."""
        return self.expert_episodes(self.sample_initial_states("id", n, seed), seed)

    def expert_episodes(self, inits: np.ndarray, seed: int) -> list[Episode]:
        """One expert episode per start of `inits (n, 3)`, stepped together across processes
        (`pst.tasks.base.batched_expert_episodes`). The expert is deterministic and each start's
        noise is seeded by the start (`make_batch_env`); `seed` is recorded."""
        return batched_expert_episodes(self, env_mod.expert, self._check_inits(inits), seed)


class _AlohaTeleop:
    """`pst teleop` on aloha-pusht (pst.tasks.base.TeleopBinding)."""

    def make_env(self):
        import gymnasium

        return gymnasium.make("pst/AlohaPushT-v0", render_mode="rgb_array")

    def reset_options(self, init: np.ndarray) -> dict:
        return {"object_pose": tuple(map(float, init)), "noise_seed": noise_seed(init)}

    def action(self, pos: tuple[float, float], window: int) -> np.ndarray:
        xy = env_mod.table_point(pos[0] / window, pos[1] / window, env_mod.Z_PUSH)
        quat = env_mod.expert_orientation(xy[None])[0]
        return np.concatenate((xy, [env_mod.Z_PUSH], quat, [0.0]))

    def observation(self, obs: dict) -> Observation:
        return Observation(**{k: np.asarray(v) for k, v in obs.items()})


def noise_seed(init: np.ndarray) -> int:
    """The seed of the tracker and actuation noise of the episode from `init (3,)`: a checksum of
    its float64 bytes, so the same start draws the same noise whichever batch it is in."""
    return zlib.crc32(np.ascontiguousarray(init, dtype=np.float64).tobytes())


def _realism_params() -> dict:
    import dataclasses

    return dataclasses.asdict(env_mod.Realism())
