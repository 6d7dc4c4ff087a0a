"""ProblemSpace throughput on whole datasets and latency at one control step.

For each configuration of the paper's tasks it times, in this one process and run,
`transform_obs`, `transform_actions` and `inverse_action`, and prints each against a plain copy
of the same input bytes (the physical floor) and against kind P (validation and feature
assembly without any frame change). Run: `python benches/bench_problem_space.py`.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from pst.transforms.observation import Observation
from pst.transforms.problem_space import ProblemSpace


def best_of(fn, repeats: int) -> float:
    """The fastest of `repeats` calls, in seconds."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def world_data(ps: ProblemSpace, B: int, rng: np.random.Generator) -> tuple[Observation, np.ndarray]:
    T, K, F, E, d = ps.history, len(ps.entity_names), len(ps.target_names), len(ps.extra_names), ps.dim

    def poses(shape):
        if d == 2:
            return np.concatenate((rng.uniform(0, 512, (*shape, 2)), rng.uniform(-np.pi, np.pi, (*shape, 1))), -1)
        yaw = rng.uniform(-np.pi, np.pi, shape)
        q = np.stack((np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)), -1)
        return np.concatenate((rng.uniform(-0.5, 0.5, (*shape, 3)), q), -1)

    obs = Observation(poses((B, T)), poses((B, T, K)), rng.uniform(0, 1, (B, T, F, d)), rng.uniform(0, 1, (B, T, E)))
    actions = rng.uniform(-1, 1, (B, ps.chunk, ps.action_dim))
    return obs, actions


CONFIGS = {
    # PushT with Chi et al.'s DP windows: T_X = 2, T_A = 16.
    "pusht T2 translation/absolute T_X=2 T_A=16": dict(
        dim=2,
        frame="translation",
        action="absolute",
        entity_names=("block",),
        target_names=("goal",),
        lam=150.0,
        history=2,
        chunk=16,
    ),
    # Assembly with the MLP: T_X = T_A = 1, yaw frame, rot6d features.
    "assembly T2 yaw/delta rot6d T_X=1 T_A=1": dict(
        dim=3,
        frame="yaw",
        action="delta",
        entity_names=("tool",),
        target_names=("peg",),
        extra_names=("gripper",),
        action_extra_names=("gripper",),
        lam=0.2,
        rotation="rot6d",
    ),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=100_000, help="dataset-sized batch")
    parser.add_argument("--step-batch", type=int, default=50, help="one control step of a batched evaluation")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    for label, cfg in CONFIGS.items():
        t2 = ProblemSpace(kind="T2", **cfg)
        p = ProblemSpace(kind="P", **{**cfg, "lam": None})
        for B in (args.batch, args.step_batch):
            obs, actions = world_data(t2, B, rng)
            target = t2.transform_actions(obs, actions)
            in_bytes = [obs.ee, obs.entities, obs.targets, obs.extras]
            t_copy = best_of(lambda: [a.copy() for a in in_bytes], args.repeats)
            t_copy_act = best_of(lambda: [a.copy() for a in in_bytes] + [actions.copy()], args.repeats)
            rows = [
                (
                    "transform_obs",
                    best_of(lambda: t2.transform_obs(obs), args.repeats),
                    best_of(lambda: p.transform_obs(obs), args.repeats),
                    t_copy,
                ),
                (
                    "transform_actions",
                    best_of(lambda: t2.transform_actions(obs, actions), args.repeats),
                    best_of(lambda: p.transform_actions(obs, actions), args.repeats),
                    t_copy_act,
                ),
                (
                    "inverse_action",
                    best_of(lambda: t2.inverse_action(obs, target), args.repeats),
                    best_of(lambda: p.inverse_action(obs, target), args.repeats),
                    t_copy_act,
                ),
            ]
            print(f"{label}, B={B}")
            for name, t, t_p, t_c in rows:
                print(
                    f"  {name:18s} T2 {t * 1e3:9.3f} ms ({B / t / 1e6:6.2f} M/s)   "
                    f"P {t_p * 1e3:8.3f} ms   copy {t_c * 1e3:8.3f} ms   T2/copy {t / t_c:7.1f}x   T2/P {t / t_p:5.2f}x"
                )


if __name__ == "__main__":
    main()
