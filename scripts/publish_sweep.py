#!/usr/bin/env python
"""Copy a sweep's finished runs into the repository's run files, and back for resuming.

    python scripts/publish_sweep.py runs/grid-dp-pickplace docs/runs/grid-dp-pickplace

copies `sweep.json` and, of every run whose `results.json` exists, `results.json` and
`run_config.json` (what `pst report` and a resumed sweep read; no checkpoint, no evaluation
cache): what docs/runs commits of a sweep. Re-running it after more runs finish adds them. On
another machine, `python scripts/publish_sweep.py docs/runs/grid-dp-pickplace
runs/grid-dp-pickplace` puts the finished runs back, and the block's `pst sweep` command then
skips them and runs the rest. Every file is written atomically.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pst.fileio import write_atomic

RUN_FILES = ("results.json", "run_config.json")


def publish(src: Path, dest: Path) -> list[str]:
    """Copy `src`'s sweep.json and finished runs into `dest`; the names of the runs copied."""
    if not (src / "sweep.json").is_file():
        raise SystemExit(f"src: {src} holds no sweep.json: not a sweep's directory")
    copied = []
    for run in sorted(p for p in (src / "runs").glob("*") if (p / "results.json").is_file()):
        for name in RUN_FILES:
            if (run / name).is_file():
                _copy(run / name, dest / "runs" / run.name / name)
        copied.append(run.name)
    _copy(src / "sweep.json", dest / "sweep.json")
    return copied


def _copy(src: Path, dest: Path) -> None:
    data = src.read_bytes()
    write_atomic(dest, lambda f: f.write(data))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src", type=Path, help="a sweep's --out directory (or the committed copy of one)")
    ap.add_argument("dest", type=Path, help="where its run files go (created)")
    args = ap.parse_args()
    copied = publish(args.src, args.dest)
    print(f"{len(copied)} finished run(s) of {args.src} in {args.dest}: " + ", ".join(copied))


if __name__ == "__main__":
    main()
