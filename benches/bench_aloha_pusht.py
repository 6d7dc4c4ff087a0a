"""Env-steps/s of `pst/AlohaPushT-v0` against Meta-World's stock `pick-place-v3`, in one
process and run.

Both step seeded random valid actions and reset when their episode ends (stock: 500 steps;
pst: the task's horizon). pst's env is timed twice: with its default realism (tracker and
actuation noise) and ideal; each step runs one differential-IK QP (Rust, Clarabel) and 5
MuJoCo substeps of 20 ms. Also timed: the QP's share of a step.

    python benches/bench_aloha_pusht.py [--steps 3000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
from bench_metaworld import steps_per_s, stock_env
from pst.envs.aloha_pusht import AlohaPushTEnv, Realism


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    warnings.filterwarnings("ignore")
    stock = stock_env("pick-place-v3")
    stock_actions = np.random.default_rng(0).uniform(-1.0, 1.0, (args.steps, 4))
    rate_stock = steps_per_s(stock, stock_actions, 500, True, args.repeats)

    env = AlohaPushTEnv()
    env.action_space.seed(0)
    actions = np.array([env.action_space.sample() for _ in range(args.steps)])
    rate = steps_per_s(env, actions, env.horizon, False, args.repeats)
    ideal = AlohaPushTEnv(realism=Realism.ideal())
    rate_ideal = steps_per_s(ideal, actions, env.horizon, False, args.repeats)

    env.reset(seed=0)
    target = np.concatenate((env.ee_pose()[:3] + 0.01, env.ee_pose()[3:]))
    t0 = time.perf_counter()
    for _ in range(args.steps):
        env.ik_step(target)
    qp = (time.perf_counter() - t0) / args.steps

    print(f"Meta-World pick-place-v3 (stock):      {rate_stock:8.0f} env-steps/s")
    print(f"pst/AlohaPushT-v0 (default realism):   {rate:8.0f} env-steps/s  ({rate / rate_stock:.2f}x stock)")
    print(
        f"pst/AlohaPushT-v0 (ideal):             {rate_ideal:8.0f} env-steps/s  ({rate_ideal / rate_stock:.2f}x stock)"
    )
    print(f"one IK step (Jacobian + QP) inside it: {qp * 1e6:8.1f} us, {qp * rate:.0%} of a default step")


if __name__ == "__main__":
    main()
