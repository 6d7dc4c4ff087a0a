"""PushT speed: gym-pusht 0.1.8 (pymunk) against pst's Rust PushT, in one process and run.

    python benches/bench_pusht.py [--seconds 3]

Prints env-steps/s of: gym-pusht through `gymnasium.make("gym_pusht/PushT-v0",
obs_type="state")` with random actions; pst's single env through
`gymnasium.make("pst/RustPushT-v0")` with random actions; `RustPushTVec(64)` with random
actions on 1 and on 2 threads; and `RustPushTVec(64)` driven by the scripted expert (contact
almost every substep, the costly case), all with resets at each episode's end.
"""

from __future__ import annotations

import argparse
import time
import warnings

import gymnasium as gym
import numpy as np
from pst.envs import PushTExpert, RustPushTVec


def rate_single(env: gym.Env, seconds: float) -> float:
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(1000)]
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        steps += len(actions)
    return steps / (time.perf_counter() - start)


def rate_vec(vec: RustPushTVec, seconds: float, expert: bool) -> float:
    obs, _ = vec.reset(seed=0)
    policy = PushTExpert(vec.num_envs, seed=0)
    rng = np.random.default_rng(0)
    random_actions = rng.uniform(0, 1500, (100, vec.num_envs, 2))
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a in random_actions:
            obs, *_ = vec.step(policy.act(obs) if expert else a)
        steps += len(random_actions) * vec.num_envs
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="time per measurement, s")
    args = parser.parse_args()

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import gym_pusht  # noqa: F401  registers gym_pusht/PushT-v0

        peer = rate_single(gym.make("gym_pusht/PushT-v0", obs_type="state"), args.seconds)
    rows = [("gym-pusht 0.1.8, gymnasium.make, random actions", peer)]
    rows.append(
        ("pst/RustPushT-v0, gymnasium.make, random actions", rate_single(gym.make("pst/RustPushT-v0"), args.seconds))
    )
    for threads in (1, 2):
        rows.append(
            (
                f"RustPushTVec(64), {threads} thread(s), random actions",
                rate_vec(RustPushTVec(64, num_threads=threads), args.seconds, False),
            )
        )
    for threads in (1, 2):
        rows.append(
            (
                f"RustPushTVec(64), {threads} thread(s), scripted expert",
                rate_vec(RustPushTVec(64, num_threads=threads), args.seconds, True),
            )
        )
    width = max(len(name) for name, _ in rows)
    for name, rate in rows:
        print(f"{name:<{width}}  {rate:>12,.0f} env-steps/s  {rate / peer:>7.1f}x gym-pusht")


if __name__ == "__main__":
    main()
