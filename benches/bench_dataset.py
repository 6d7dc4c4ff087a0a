"""Reading a 1,000,000-step dataset with pst's reader (Rust: crates/pst-dataset through
`pst.data.dataset.read_dataset`) against the pure-Python reader pst had before it
(`python_read_dataset` below, kept only as this baseline), in one process and one run; writing
it too, and `numpy.savez`/`numpy.load` of the same arrays (no schema, no CRC, no reader outside
numpy) as the floor. Prints seconds, steps/s, the ratios and the file sizes.

    python benches/bench_dataset.py [--episodes 4000] [--steps 250] [--repeats 3]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import tempfile
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Channel, Footer, Header, Message, Metadata
from mcap.stream_reader import StreamReader
from mcap.writer import MCAP0_MAGIC
from pst.data.dataset import (
    Dataset,
    DatasetError,
    DatasetMetadata,
    Layout,
    _checked,
    read_dataset,
    write_dataset,
)
from pst.data.episode import Episode
from pst.transforms.observation import Observation

LAYOUT = Layout("SE2", ("block",), ("goal",), (), ("x", "y"), ("x", "y", "theta"), 0.1)
TARGET_SECONDS = 5.0  # issue 14: 1M steps read in under 5 s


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
            meta={"index": i},
        )
        for i in range(n)
    ]


# The Python reader of pst.data.dataset before crates/pst-dataset (commit ab86b1a), unchanged
# but for its names (its array check is the package's `_checked`, which it still uses): the
# baseline of this benchmark, used nowhere else.


def _parse_metadata(record: dict[str, str]) -> DatasetMetadata:
    keys = (("entities", "entity"), ("targets", "target"), ("extras", "extra"), ("actions", "action"), ("init", "init"))
    names = {field: tuple(json.loads(record[f"{key}_names"])) for field, key in keys}
    layout = Layout(pose=record["pose"], dt=float(record["dt"]), **names)  # type: ignore[arg-type]
    return DatasetMetadata(
        task=record["task"],
        params=json.loads(record["params"]),
        seed=json.loads(record["seed"]),
        source=record["source"],
        layout=layout,
        pst_version=record["pst_version"],
        format_version=int(record["format_version"]),
    )


def python_read_dataset(path: Path) -> Dataset:
    data = path.read_bytes()
    topics: dict[int, str] = {}
    raw: dict[str, list[bytes]] = {"/pst/step": [], "/pst/episode": []}
    record: dict[str, str] | None = None
    for rec in StreamReader(io.BytesIO(data), validate_crcs=True).records:
        if isinstance(rec, Message):
            topic = topics.get(rec.channel_id)
            if topic in raw:
                raw[topic].append(rec.data)
        elif isinstance(rec, Channel):
            topics[rec.id] = rec.topic
        elif isinstance(rec, Metadata) and rec.name == "pst.dataset":
            record = dict(rec.metadata)
        elif isinstance(rec, Header) and rec.profile != "pst":
            raise DatasetError(f"{path}: not a pst dataset")
        elif isinstance(rec, Footer):
            crc_end = len(data) - len(MCAP0_MAGIC) - 4
            if (
                rec.summary_start
                and rec.summary_crc
                and zlib.crc32(data[rec.summary_start : crc_end]) != rec.summary_crc
            ):
                raise DatasetError(f"{path}: summary section CRC mismatch (corrupt file)")
    if record is None:
        raise DatasetError(f"{path}: not a pst dataset")
    metadata = _parse_metadata(record)
    layout = metadata.layout
    summaries = sorted((json.loads(d) for d in raw["/pst/episode"]), key=lambda m: m["episode"])
    n_episodes = int(record["n_episodes"])
    if [m["episode"] for m in summaries] != list(range(n_episodes)):
        raise DatasetError(f"{path}: expected episode records 0..{n_episodes - 1}, found {len(summaries)}")
    steps: list[list[dict[str, Any]]] = [[] for _ in range(n_episodes)]
    for message_data in raw["/pst/step"]:
        message = json.loads(message_data)
        steps[message["episode"]].append(message)
    episodes = []
    for summary, messages in zip(summaries, steps):
        where = f"{path}: episode {summary['episode']}"
        messages.sort(key=lambda m: m["step"])
        if [m["step"] for m in messages] != list(range(summary["length"])):
            raise DatasetError(f"{where}: expected steps 0..{summary['length'] - 1}, found {len(messages)}")
        T, P, Q = len(messages), layout.pose_dim, layout.point_dim
        K, F, E, D, Di = (len(n) for n in (layout.entities, layout.targets, layout.extras, layout.actions, layout.init))
        obs = Observation(
            ee=_checked([m["ee"] for m in messages], (T, P), f"{where} ee", "(T, P)"),
            entities=_checked(
                [[m["entities"][n] for n in layout.entities] for m in messages],
                (T, K, P),
                f"{where} entities",
                "(T, K, P)",
            ),
            targets=_checked(
                [[m["targets"][n] for n in layout.targets] for m in messages],
                (T, F, Q),
                f"{where} targets",
                "(T, F, Q)",
            ),
            extras=_checked(
                [[m["extras"][n] for n in layout.extras] for m in messages], (T, E), f"{where} extras", "(T, E)"
            ),
        )
        if not isinstance(summary["success"], bool) or not isinstance(summary["meta"], dict):
            raise DatasetError(f"{where}: success must be a bool and meta an object")
        episodes.append(
            Episode(
                obs=obs,
                actions=_checked([m["action"] for m in messages], (T, D), f"{where} action", "(T, D_a)"),
                rewards=_checked([m["reward"] for m in messages], (T,), f"{where} reward", "(T,)"),
                init=_checked(summary["init"], (Di,), f"{where} init", "(D_init,)"),
                success=summary["success"],
                meta=summary["meta"],
            )
        )
    return Dataset(episodes=episodes, metadata=metadata)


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


def _best(fn, repeats: int) -> tuple[float, float]:
    """The best wall-clock seconds of `repeats` runs, and the CPU seconds (all threads) of that run."""
    runs = []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        runs.append((time.perf_counter() - t0, time.process_time() - c0))
    return min(runs)


def _same(a: list[Episode], b: list[Episode]) -> bool:
    fields = ("ee", "entities", "targets", "extras")
    return len(a) == len(b) and all(
        all(np.array_equal(getattr(x.obs, f).view(np.uint64), getattr(y.obs, f).view(np.uint64)) for f in fields)
        and np.array_equal(x.actions.view(np.uint64), y.actions.view(np.uint64))
        and np.array_equal(x.rewards.view(np.uint64), y.rewards.view(np.uint64))
        and x.meta == y.meta
        for x, y in zip(a, b)
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=4000, help="episodes in the dataset")
    parser.add_argument("--steps", type=int, default=250, help="steps per episode")
    parser.add_argument("--repeats", type=int, default=3, help="runs per measurement; the best is reported")
    parser.add_argument(
        "--baseline-repeats", type=int, default=1, help="runs of the Python reader (~25 s per 1M steps)"
    )
    args = parser.parse_args()
    episodes = _episodes(args.episodes, args.steps)
    steps = args.episodes * args.steps
    with tempfile.TemporaryDirectory() as tmp:
        mcap, npz = Path(tmp) / "d.mcap", Path(tmp) / "d.npz"
        rows = {
            "pst write (Rust)": _best(
                lambda: write_dataset(mcap, episodes, layout=LAYOUT, task="bench", params={}, seed=0, source="bench"),
                args.repeats,
            ),
            "pst read (Rust)": _best(lambda: read_dataset(mcap), args.repeats),
            "Python read (old)": _best(lambda: python_read_dataset(mcap), args.baseline_repeats),
            "np.savez write": _best(lambda: _savez(npz, episodes), args.repeats),
            "np.load read": _best(lambda: _loadz(npz, args.episodes), args.repeats),
        }
        sizes = {"pst mcap": mcap.stat().st_size, "np.savez": npz.stat().st_size}
        assert _same(episodes, read_dataset(mcap).episodes), "the Rust reader does not give back what was written"
        assert _same(episodes, python_read_dataset(mcap).episodes), "the Python reader does not read what Rust wrote"
    (rust, rust_cpu), (python, _) = rows["pst read (Rust)"], rows["Python read (old)"]
    print(
        f"{args.episodes} episodes x {args.steps} steps = {steps} steps "
        f"(best of {args.repeats}; Python reader best of {args.baseline_repeats})"
    )
    for name, (seconds, cpu) in rows.items():
        print(f"  {name:<18} {seconds:7.3f} s  {steps / seconds:10.0f} steps/s   cpu {cpu:7.3f} s")
    print(f"  file size: pst mcap {sizes['pst mcap'] / 1e6:.1f} MB, np.savez {sizes['np.savez'] / 1e6:.1f} MB")
    print(
        f"  read: Rust {python / rust:.1f}x faster than the Python reader, {rust / rows['np.load read'][0]:.1f}x np.load's time"
    )
    scaled, scaled_cpu = rust * 1e6 / steps, rust_cpu * 1e6 / steps
    verdict = "met" if scaled < TARGET_SECONDS else "NOT met"
    print(
        f"  target: 1M steps in under {TARGET_SECONDS:.0f} s: {scaled:.2f} s per 1M steps with Rust ({verdict}), "
        f"{scaled_cpu:.2f} CPU s (load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)"
    )


if __name__ == "__main__":
    main()
