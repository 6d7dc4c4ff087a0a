"""Writing and reading a PushT-sized dataset (200 episodes × 300 steps) as pst's MCAP against
`numpy.savez` of the same arrays (the fastest format with no schema, no CRC and no reader
outside numpy), in one process and one run. Prints seconds, steps/s, file size and the ratio.

    python benches/bench_dataset.py [--episodes 200] [--steps 300] [--repeats 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from pst.data.dataset import Layout, read_dataset, write_dataset
from pst.data.episode import Episode
from pst.transforms.observation import Observation

LAYOUT = Layout("SE2", ("block",), ("goal",), (), ("x", "y"), ("x", "y", "theta"), 0.1)


def _episodes(n: int, T: int) -> list[Episode]:
    rng = np.random.default_rng(0)
    # Random walks in px: full-precision float64 like real trajectories, not round numbers.
    return [
        Episode(
            obs=Observation(
                ee=np.concatenate([750 + rng.normal(size=(T, 2)).cumsum(0) * 5, np.zeros((T, 1))], 1),
                entities=(np.array([900.0, 700.0, 1.0]) + rng.normal(size=(T, 3)).cumsum(0) * [2, 2, 0.01])[:, None],
                targets=np.full((T, 1, 2), 750.0),
                extras=np.zeros((T, 0)),
            ),
            actions=750 + rng.normal(size=(T, 2)).cumsum(0) * 5,
            rewards=-np.abs(rng.normal(size=T).cumsum()) * 3,
            init=np.array([900.0, 700.0, 1.0]),
            success=True,
        )
        for _ in range(n)
    ]


def _savez(path: Path, episodes: list[Episode]) -> None:
    arrays = {}
    for i, e in enumerate(episodes):
        arrays |= {
            f"{i}_ee": e.obs.ee,
            f"{i}_ent": e.obs.entities,
            f"{i}_tgt": e.obs.targets,
            f"{i}_ext": e.obs.extras,
            f"{i}_act": e.actions,
            f"{i}_rew": e.rewards,
            f"{i}_init": e.init,
        }
    np.savez(path, **arrays)


def _loadz(path: Path, n: int) -> list[Episode]:
    with np.load(path) as z:
        return [
            Episode(
                Observation(z[f"{i}_ee"], z[f"{i}_ent"], z[f"{i}_tgt"], z[f"{i}_ext"]),
                z[f"{i}_act"],
                z[f"{i}_rew"],
                z[f"{i}_init"],
                True,
            )
            for i in range(n)
        ]


def _best(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200, help="episodes in the dataset")
    parser.add_argument("--steps", type=int, default=300, help="steps per episode")
    parser.add_argument("--repeats", type=int, default=3, help="runs per measurement; the best is reported")
    args = parser.parse_args()
    episodes = _episodes(args.episodes, args.steps)
    steps = args.episodes * args.steps
    with tempfile.TemporaryDirectory() as tmp:
        mcap, npz = Path(tmp) / "d.mcap", Path(tmp) / "d.npz"
        rows = {
            "pst mcap write": _best(
                lambda: write_dataset(mcap, episodes, layout=LAYOUT, task="bench", params={}, seed=0, source="bench"),
                args.repeats,
            ),
            "pst mcap read": _best(lambda: read_dataset(mcap), args.repeats),
            "np.savez write": _best(lambda: _savez(npz, episodes), args.repeats),
            "np.load read": _best(lambda: _loadz(npz, args.episodes), args.repeats),
        }
        sizes = {"pst mcap": mcap.stat().st_size, "np.savez": npz.stat().st_size}
        back = read_dataset(mcap).episodes
        assert all(
            np.array_equal(a.actions, b.actions) and np.array_equal(a.obs.entities, b.obs.entities)
            for a, b in zip(episodes, back)
        )
    print(f"{args.episodes} episodes x {args.steps} steps = {steps} steps (best of {args.repeats})")
    for name, seconds in rows.items():
        print(f"  {name:<16} {seconds:7.3f} s  {steps / seconds:10.0f} steps/s")
    print(f"  file size: pst mcap {sizes['pst mcap'] / 1e6:.1f} MB, np.savez {sizes['np.savez'] / 1e6:.1f} MB")
    print(
        f"  ratio mcap/npz: write {rows['pst mcap write'] / rows['np.savez write']:.1f}x, "
        f"read {rows['pst mcap read'] / rows['np.load read']:.1f}x slower"
    )


if __name__ == "__main__":
    main()
