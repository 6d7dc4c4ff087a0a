"""Rewrite the generated tables of README.md and docs/*.md from the committed run files.

    python scripts/docs_tables.py            # rewrite every marked block (pst.eval.docs)
    python scripts/docs_tables.py --check    # list the blocks that differ; exit 1 if any

Run from the repository root (the blocks name their run files relative to it), after the runs
under docs/runs change.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main() -> int:
    from pst.eval.docs import Sources, stale_blocks, update_text
    from pst.fileio import write_text_atomic

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="*", type=Path, help="Markdown files (default: README.md and docs/*.md)")
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if a block is stale")
    args = parser.parse_args()
    root = Path.cwd()
    files = args.files or [root / "README.md", *sorted((root / "docs").glob("*.md"))]
    sources = Sources(root)
    stale = 0
    for path in files:
        text = path.read_text()
        if args.check:
            for spec in stale_blocks(text, sources):
                print(f"{path}: stale block `{spec}`")
                stale += 1
        elif (new := update_text(text, sources)) != text:
            write_text_atomic(path, new)
            print(f"rewrote {path}")
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
