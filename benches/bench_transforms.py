"""Benchmark of pst.transforms: the Rust path against a vectorised numpy implementation of the
same maths (tests/reference_numpy.py) and against a plain copy of the entity bytes (np.copy,
the physical floor of any function that reads them and writes as many).

All three run in this one process on the same arrays, interleaved (copy, Rust, numpy, then
again), so that load from other processes on a shared machine hits them alike; each timing
is the median of `--repeats` rounds. A second table times single calls on a small batch (one control step of
a policy), where per-call overhead dominates.

    python benches/bench_transforms.py            # N = 1,000,000 frames, K = 4 entities
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pst.transforms as T

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import reference_numpy as R  # noqa: E402  (the tests' numpy implementation, not a package)


def median_seconds(works: list[Callable[[], object]], repeats: int) -> list[float]:
    """The median wall time of each of `works`, run in turn `repeats` times."""
    times: list[list[float]] = [[] for _ in works]
    for _ in range(repeats):
        for work, spent in zip(works, times):
            start = time.perf_counter()
            work()
            spent.append(time.perf_counter() - start)
    return [statistics.median(spent) for spent in times]


def se3_poses(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    q = rng.normal(size=shape + (4,))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.concatenate([rng.normal(size=shape + (3,)), q], axis=-1)


def se2_poses(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    return np.concatenate([rng.normal(size=shape + (2,)), rng.uniform(-np.pi, np.pi, shape + (1,))], axis=-1)


def cases(n: int, k: int, lam: float) -> list[tuple[str, Callable, Callable, np.ndarray]]:
    """(name, rust call, numpy call, entities) for each benchmarked function."""
    rng = np.random.default_rng(0)
    f3, p3 = se3_poses(rng, (n,)), se3_poses(rng, (n, k))
    f2, p2 = se2_poses(rng, (n,)), se2_poses(rng, (n, k))
    x3 = rng.normal(size=(n, k, 3))
    return [
        ("se3_to_frame", lambda: T.se3_to_frame(f3, p3), lambda: R.se3_to_frame(f3, p3), p3),
        ("se3_points_to_frame", lambda: T.se3_points_to_frame(f3, x3), lambda: R.se3_points_to_frame(f3, x3), x3),
        ("se2_to_frame", lambda: T.se2_to_frame(f2, p2), lambda: R.se2_to_frame(f2, p2), p2),
        ("project_to_ball", lambda: T.project_to_ball(x3, lam), lambda: R.project_to_ball(x3, lam), x3),
    ]


def check(name: str, rust: np.ndarray, reference: np.ndarray) -> None:
    """The two paths must compute the same thing, or the timings compare nothing."""
    if name == "se2_to_frame":
        rust, reference = rust.copy(), reference.copy()
        rust[..., 2] = R.wrap(rust[..., 2] - reference[..., 2])
        reference[..., 2] = 0.0
    if not np.allclose(rust, reference, rtol=0, atol=1e-9):
        raise SystemExit(f"{name}: the Rust and numpy results differ; timings are meaningless")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1_000_000, help="frames per batch")
    parser.add_argument("--k", type=int, default=4, help="entities per frame")
    parser.add_argument("--repeats", type=int, default=5, help="runs per timing (median reported)")
    parser.add_argument("--small-n", type=int, default=1, help="frames per call in the small-batch table")
    args = parser.parse_args()
    lam = 1.0

    print(
        f"python {platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} CPUs "
        f"(RAYON_NUM_THREADS={os.environ.get('RAYON_NUM_THREADS', 'unset')}), "
        f"load average {os.getloadavg()[0]:.1f} (other jobs share the CPUs: compare ratios)"
    )
    print(f"large batch: N = {args.n:,} frames, K = {args.k} entities, median of {args.repeats}")
    print(f"{'function':<22}{'rust ms':>10}{'numpy ms':>10}{'copy ms':>10}{'numpy/rust':>12}{'rust/copy':>11}")
    for name, rust, numpy_, entities in cases(args.n, args.k, lam):
        check(name, rust(), numpy_())
        t_copy, t_rust, t_numpy = median_seconds([lambda: np.copy(entities), rust, numpy_], args.repeats)
        print(
            f"{name:<22}{t_rust * 1e3:>10.1f}{t_numpy * 1e3:>10.1f}{t_copy * 1e3:>10.1f}"
            f"{t_numpy / t_rust:>12.1f}{t_rust / t_copy:>11.2f}"
        )

    calls = 2000
    print(f"small batch: N = {args.small_n}, K = {args.k}, median of {args.repeats} x {calls} calls")
    print(f"{'function':<22}{'rust us':>10}{'numpy us':>10}{'numpy/rust':>12}")
    for name, rust, numpy_, _ in cases(args.small_n, args.k, lam):
        t_rust, t_numpy = (
            t / calls
            for t in median_seconds(
                [lambda: [rust() for _ in range(calls)], lambda: [numpy_() for _ in range(calls)]], args.repeats
            )
        )
        print(f"{name:<22}{t_rust * 1e6:>10.2f}{t_numpy * 1e6:>10.2f}{t_numpy / t_rust:>12.1f}")


if __name__ == "__main__":
    main()
