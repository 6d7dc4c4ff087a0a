#!/usr/bin/env python
"""Recompute a run's numbers from its committed files: the summary table (mean ± std across
seeds) from `results.json`'s per-episode records and, with --figures, the report and its figures
(`pst report`). Every results table under docs/ can be checked this way, with no checkpoint.

    python scripts/report_from_results.py docs/runs/pusht-dp-default              # print the table
    python scripts/report_from_results.py docs/runs/pusht-dp-default --figures /tmp/figs
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="a directory holding results.json")
    ap.add_argument(
        "--figures", type=Path, default=None, help="write pst report's report and figures into this directory"
    )
    args = ap.parse_args()

    from pst.eval.records import summary
    from pst.eval.report import summary_markdown

    results = json.loads((args.run / "results.json").read_text())
    rows = summary(results["episodes"])
    print(
        f"{results['config']['policy']} on {results['config']['env']}, seeds {results['seeds']}: {results['command']}"
    )
    print(summary_markdown(rows))
    if rows != results["summary"]:
        raise SystemExit("the recomputed summary differs from the one stored in results.json")
    print("(equal to the summary stored in results.json)")
    if args.figures is not None:
        from pst.eval.report import report_runs

        written = report_runs([args.run], args.figures)
        print(f"wrote {written['report']} and its figures")


if __name__ == "__main__":
    main()
