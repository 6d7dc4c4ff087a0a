"""Env-steps/s of pst's Meta-World envs against the raw Meta-World envs, in one process and run.

Baselines: stock `pick-place-v3` and `assembly-v3` made through Meta-World's own API
(`metaworld.MT1`, one task set), and for PickPlace also the stock env class compiled with pst's
cube (the same physics as pst's env, so the ratio there is the cost of pst's stepping alone).
All envs step the same seeded random actions (Assembly's α uniform in [-π/2, π/2]) and reset
when their episode ends (stock: 500 steps; pst: the task horizon). Also timed: resets alone,
and a 2-worker `ProcessBatchEnv` of 50 envs against the same 50 envs stepped in one process.
Also measured: memory per env (an evaluation holds one env per start), as the growth of the
resident set over `--memory-envs` envs made and reset, each kind in a fresh process; pst's envs
with and without a render mode (without one they leave the textures out).

    python benches/bench_metaworld.py [--steps 3000] [--repeats 3] [--memory-envs 30]
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import time
import warnings
from concurrent.futures import ProcessPoolExecutor

import metaworld
import numpy as np
from pst.envs.metaworld import MetaWorldAssemblyEnv, MetaWorldPickPlaceEnv
from pst.envs.metaworld.pickplace import GOAL, _CubePickPlaceSim
from pst.envs.process_pool import ProcessBatchEnv
from pst.tasks import get_task


def stock_env(name: str):
    """Meta-World's own env `name` at its first training task."""
    mt1 = metaworld.MT1(name, seed=0)
    env = mt1.train_classes[name]()
    env.set_task(mt1.train_tasks[0])
    return env


def _stock_cube():
    env = _CubePickPlaceSim()
    env._set_task_called = True
    env._freeze_rand_vec = True
    env._last_rand_vec = np.array([0.0, 0.6, 0.02, *GOAL])
    return env


def _actions(n: int, dim: int) -> np.ndarray:
    a = np.random.default_rng(0).uniform(-1.0, 1.0, (n, dim))
    if dim == 5:
        a[:, 3] *= math.pi / 2
    return a


def steps_per_s(env, actions: np.ndarray, episode: int, stock: bool, repeats: int) -> float:
    """Env-steps/s of `actions` through `env`, reset every `episode` steps: the best of `repeats`
    (`stock`: Meta-World's API, float32 actions and an unseeded reset)."""
    best = math.inf
    for _ in range(repeats):
        env.reset(seed=0) if not stock else env.reset()
        t0 = time.perf_counter()
        for t, a in enumerate(actions):
            if t and t % episode == 0:
                env.reset()
            env.step(a.astype(np.float32) if stock else a)
        best = min(best, time.perf_counter() - t0)
    return len(actions) / best


def _resets_per_s(env, n: int, repeats: int) -> float:
    best = math.inf
    env.reset()
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            env.reset()
        best = min(best, time.perf_counter() - t0)
    return n / best


def _batch(n_envs: int, steps: int) -> tuple[float, float]:
    task = get_task("metaworld-assembly")
    inits = task.sample_initial_states("id", n_envs, 0)
    options = [{"object_pose": tuple(p)} for p in inits]
    actions = _actions(steps * n_envs, 5).reshape(steps, n_envs, 5)
    envs = [MetaWorldAssemblyEnv() for _ in options]
    for env, opt in zip(envs, options):
        env.reset(options=opt)
    t0 = time.perf_counter()
    for a in actions:
        for env, ai in zip(envs, a):
            env.step(ai)
    serial = steps * n_envs / (time.perf_counter() - t0)
    with ProcessBatchEnv(MetaWorldAssemblyEnv, options, n_workers=2) as batch:
        batch.reset()
        t0 = time.perf_counter()
        for a in actions:
            batch.step(a)
        parallel = steps * n_envs / (time.perf_counter() - t0)
    return serial, parallel


_MEMORY_ROWS = {
    "stock pick-place-v3 (cylinder)": lambda: stock_env("pick-place-v3"),
    "pst/MetaWorldPickPlace-v0": MetaWorldPickPlaceEnv,
    "pst/MetaWorldPickPlace-v0, rgb_array": lambda: MetaWorldPickPlaceEnv(render_mode="rgb_array"),
    "stock assembly-v3": lambda: stock_env("assembly-v3"),
    "pst/MetaWorldAssembly-v0": MetaWorldAssemblyEnv,
    "pst/MetaWorldAssembly-v0, rgb_array": lambda: MetaWorldAssemblyEnv(render_mode="rgb_array"),
}


def _resident_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 1e6


def _mb_per_env(label: str, n: int) -> float:
    """Resident-set growth per env over `n` envs of kind `label` (after a first one, which
    pays for the process's one-off allocations), each reset once."""
    warnings.simplefilter("ignore")
    make = _MEMORY_ROWS[label]
    envs = [make()]
    envs[0].reset(seed=0)
    before = _resident_mb()
    for _ in range(n):
        envs.append(make())
        envs[-1].reset(seed=0)
    return (_resident_mb() - before) / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--memory-envs", type=int, default=30)
    args = parser.parse_args()
    warnings.simplefilter("ignore")  # Meta-World's MT1 warns about its own spaces

    print(f"env-steps/s, {args.steps} random-action steps, best of {args.repeats}")
    rows = [
        ("pick-place", "stock pick-place-v3 (cylinder)", stock_env("pick-place-v3"), 4, 500, True),
        ("pick-place", "stock pick-place-v3, pst's cube", _stock_cube(), 4, 500, True),
        ("pick-place", "pst/MetaWorldPickPlace-v0", MetaWorldPickPlaceEnv(), 4, MetaWorldPickPlaceEnv.horizon, False),
        ("assembly", "stock assembly-v3", stock_env("assembly-v3"), 4, 500, True),
        ("assembly", "pst/MetaWorldAssembly-v0", MetaWorldAssemblyEnv(), 5, MetaWorldAssemblyEnv.horizon, False),
    ]
    speed, resets = {}, {}
    for _task, label, env, dim, episode, stock in rows:
        speed[label] = steps_per_s(env, _actions(args.steps, dim), episode, stock, args.repeats)
        resets[label] = _resets_per_s(env, 100, args.repeats)
        print(f"  {label:34s} {speed[label]:8.0f} steps/s   reset {1e3 / resets[label]:6.2f} ms")
    print("ratios pst / stock (steps/s; > 1 is faster):")
    for pst_label, stock_label in (
        ("pst/MetaWorldPickPlace-v0", "stock pick-place-v3 (cylinder)"),
        ("pst/MetaWorldPickPlace-v0", "stock pick-place-v3, pst's cube"),
        ("pst/MetaWorldAssembly-v0", "stock assembly-v3"),
    ):
        print(
            f"  {pst_label} vs {stock_label}: {speed[pst_label] / speed[stock_label]:.2f}x steps, "
            f"{resets[pst_label] / resets[stock_label]:.1f}x resets"
        )
    serial, parallel = _batch(50, max(args.steps // 50, 20))
    print(
        f"50 Assembly envs: one process {serial:.0f} steps/s, ProcessBatchEnv(2 workers) {parallel:.0f} steps/s "
        f"({parallel / serial:.2f}x)"
    )
    print(f"memory per env, resident-set growth over {args.memory_envs} envs, each kind in a fresh process")
    mb = {}
    for label in _MEMORY_ROWS:
        with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
            mb[label] = pool.submit(_mb_per_env, label, args.memory_envs).result()
        print(f"  {label:38s} {mb[label]:6.1f} MB")
    for pst_label, stock_label in (
        ("pst/MetaWorldPickPlace-v0", "stock pick-place-v3 (cylinder)"),
        ("pst/MetaWorldAssembly-v0", "stock assembly-v3"),
    ):
        print(
            f"  {pst_label} vs {stock_label}: {mb[pst_label] / mb[stock_label]:.2f}x memory, "
            f"vs its rgb_array env {mb[pst_label] / mb[pst_label + ', rgb_array']:.2f}x"
        )


if __name__ == "__main__":
    main()
