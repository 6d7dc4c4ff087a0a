#!/usr/bin/env python
"""The summary table (as report.md shows it) of per-training evaluation files `eval/<tag>-seed<k>.json`
of a run directory, finished or not: what an interrupted run has measured so far.

    python scripts/summarize_evals.py docs/runs/pusht-mlp-points/eval/*.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main() -> int:
    from pst.eval.records import summary
    from pst.eval.report import summary_markdown

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("files", nargs="+", type=Path, help="eval/<tag>-seed<k>.json files of one run")
    args = p.parse_args()
    records = [r for f in args.files for r in json.loads(f.read_text())["episodes"]]
    print(summary_markdown(summary(records)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
