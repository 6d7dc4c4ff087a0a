#!/usr/bin/env python
"""Recompute a run's numbers from its committed files: the summary table (mean ± std across
seeds) from `results.json`'s per-episode records and, where `eval_sets.npz` sits next to it,
the figures. Every results table under docs/ can be checked this way, with no checkpoint.

    python scripts/report_from_results.py docs/runs/pusht-dp-default              # print the table
    python scripts/report_from_results.py docs/runs/pusht-dp-default --figures /tmp/figs
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="a directory holding results.json (and eval_sets.npz for --figures)")
    ap.add_argument("--figures", type=Path, default=None, help="redraw binned.png and heatmaps.png into this directory")
    args = ap.parse_args()

    from pst.eval.report import summary, summary_markdown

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
        from pst.eval.report import plot_binned, plot_heatmaps_for
        from pst.eval.sets import EvalSets
        from pst.tasks import get_task

        args.figures.mkdir(parents=True, exist_ok=True)
        task = get_task(results["config"]["env"])
        sets = EvalSets.load(args.run / "eval_sets.npz")
        title = f"{results['config']['policy']} · {results['config']['env']}"
        episodes = results["episodes"]
        print(plot_binned(episodes, args.figures / "binned.png", results["config"]["n_ood_bins"], title))
        print(plot_heatmaps_for(episodes, task, sets, args.figures / "heatmaps.png", title))


if __name__ == "__main__":
    main()
