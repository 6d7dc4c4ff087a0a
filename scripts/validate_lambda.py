#!/usr/bin/env python
"""Issue 10's validation table: does `--lam auto` pick a good λ, and does `pst coverage` rank
the problem spaces as their trained policies' OOD rewards do?

Reads finished run directories of `train.py` (their results.json, eval_sets.npz and the
dataset they trained on), groups them by task, and for each task prints:

- the λ that `auto` chose (results.json's `lam_choice`, else `choose_lam` of the run's dataset),
  its T2 OOD final reward (mean ± std across seeds), the best T2 of the ablation and T1's;
  the checks: auto within one std (the best's) of the best λ or better, and not below T1;
- the uncovered OOD share of every (space, λ) the runs trained (`pst.eval.coverage`, on the
  runs' own evaluation starts), and Spearman's ρ between the coverage ranking (fewer uncovered
  states first) and the OOD reward ranking: over every space and λ, and over the spaces that
  keep the demonstrations' geometry (P, T1, and T2 at a λ that clips at most a share
  1 - q of the demonstrated steps of every name, the other half of the λ rule).

Runs of one task must share the dataset and the starts (they are merged; a variant present in
several runs is taken from the first), and those starts must be validation starts (`train.py
--eval-seed 2000`, `pst.eval.sets.VALIDATION_SEED`): this checks a λ rule, and a rule is not
checked on the starts whose numbers are published. Nothing is trained here.

    python scripts/validate_lambda.py runs/val-pusht runs/val-pickplace runs/val-assembly
    python scripts/validate_lambda.py runs/val-* --states initial --json validation.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def _load(run: Path) -> dict[str, Any]:
    from pst.fileio import read_json

    results = read_json(run / "results.json", "results file", expect=dict, hint=f"is {run} a finished run directory?")
    results["_run"] = run
    return results


def _variants(results: list[dict[str, Any]]) -> dict[tuple[str, float | None], dict[str, Any]]:
    rows: dict[tuple[str, float | None], dict[str, Any]] = {}
    for r in results:
        for row in r["summary"]:
            rows.setdefault((row["space"], row["lam"]), row)
    return rows


def _label(space: str, lam: float | None) -> str:
    return space if lam is None else f"{space}-lam{lam:g}"


def validate_task(results: list[dict[str, Any]], states: str) -> dict[str, Any]:
    """The validation record of one task's runs."""
    import numpy as np
    from pst.data.dataset import read_dataset
    from pst.eval.coverage import coverage
    from pst.eval.sets import EvalSets, check_not_eval_seed
    from pst.tasks import get_task
    from pst.transforms.locality import DEFAULT_QUANTILE, choose_lam, episode_distances
    from scipy.stats import spearmanr

    env = results[0]["config"]["env"]
    for key in ("dataset", "eval_sets"):
        found = {json.dumps(r[key], sort_keys=True) for r in results}
        if len(found) > 1:
            raise ValueError(
                f"runs: the {env} runs differ in {key} ({', '.join(sorted(found))}); merge only runs "
                "of one dataset and one set of evaluation starts"
            )
    sets_path = results[0]["_run"] / "eval_sets.npz"
    sets = EvalSets.load(sets_path)
    check_not_eval_seed(sets.seed, f"runs: {sets_path}")
    task = get_task(env)
    config = results[0]["config"]
    dataset = Path(results[0]["dataset"])
    if config.get("data") is None:
        # The run's demonstrations, collected again where they are not cached (a fresh clone of
        # docs/runs/): seeded, so the same episodes (load_demos checks count, seed and parameters).
        if dataset.exists():
            episodes = task.load_demos(config["demos"], config["demo_seed"], dataset)
        else:
            print(f"collect: {dataset} is not here; collecting the run's demonstrations again", file=sys.stderr)
            episodes = task.record_demos(config["demos"], config["demo_seed"], dataset)
    else:
        episodes = read_dataset(dataset).episodes
    dist = episode_distances(episodes, task.layout.entities, task.layout.targets)
    choices = [r["lam_choice"] for r in results if "lam_choice" in r]
    auto = choices[0]["lam"] if choices else choose_lam(dist).lam

    rows = _variants(results)
    ood = {v: (row["ood"]["final_reward"]["mean"], row["ood"]["final_reward"]["std"]) for v, row in rows.items()}
    t2 = {lam: ood[("T2", lam)] for (space, lam) in rows if space == "T2"}
    best = max(t2, key=lambda lam: t2[lam][0]) if t2 else None
    record: dict[str, Any] = {
        "env": env,
        "runs": [str(r["_run"]) for r in results],
        "auto_lam": auto,
        "task_lam": task.spec.default_lam,
        "best_lam": best,
    }
    record["ood_reward"] = {_label(*v): {"mean": m, "std": s} for v, (m, s) in ood.items()}
    if auto in t2 and best is not None:
        best_mean, best_std = t2[best]
        record["auto_within_one_std_of_best"] = bool(t2[auto][0] >= best_mean - (best_std or 0.0))
    if auto in t2 and ("T1", None) in ood:
        record["auto_not_below_t1"] = bool(t2[auto][0] >= ood[("T1", None)][0])

    variants = sorted(rows, key=lambda v: ({"P": 0, "T1": 1}.get(v[0], 2), v[1] or 0.0))
    report = coverage(task, episodes, variants, sets, states=states, n_ood_bins=config["n_ood_bins"])
    uncovered = {(c.space, c.lam): report.share(c, "ood") for c in report.spaces}
    record["uncovered"] = {_label(*v): uncovered[v] for v in variants}
    record["states"] = states

    def rho(keys):
        if len(keys) < 3:
            return None
        value = spearmanr([-uncovered[v] for v in keys], [ood[v][0] for v in keys]).statistic
        return None if np.isnan(value) else float(value)

    admissible = [v for v in variants if v[0] != "T2" or (dist.beyond(v[1]) <= 1 - DEFAULT_QUANTILE + 1e-12).all()]
    record["rho_all"] = rho(variants)
    record["rho_admissible"] = rho(admissible)
    record["admissible"] = [_label(*v) for v in admissible]
    return record


def markdown(records: list[dict[str, Any]]) -> str:
    """The validation tables in Markdown."""

    def fmt(stat):
        if stat["mean"] is None:
            return "n/a"
        return f"{stat['mean']:.2f}" + ("" if stat["std"] is None else f" ± {stat['std']:.2f}")

    lines = [
        "| task | auto λ | paper λ | best ablation λ | T2 auto OOD | T2 best OOD | T1 OOD | within 1 std of best | "
        "≥ T1 | ρ (all) | ρ (admissible) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in records:
        rew = r["ood_reward"]
        auto, best = _label("T2", r["auto_lam"]), None if r["best_lam"] is None else _label("T2", r["best_lam"])
        cells = [
            r["env"],
            f"{r['auto_lam']:g}",
            f"{r['task_lam']:g}",
            "-" if best is None else f"{r['best_lam']:g}",
            fmt(rew[auto]) if auto in rew else "not trained",
            fmt(rew[best]) if best else "-",
            fmt(rew["T1"]) if "T1" in rew else "-",
            str(r.get("auto_within_one_std_of_best", "-")),
            str(r.get("auto_not_below_t1", "-")),
            "-" if r["rho_all"] is None else f"{r['rho_all']:.2f}",
            "-" if r["rho_admissible"] is None else f"{r['rho_admissible']:.2f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    for r in records:
        lines += [
            "",
            f"{r['env']} ({r['states']} states): uncovered OOD share and OOD final reward per space",
            "",
            "| space | uncovered OOD | OOD final reward | admissible |",
            "|---|---|---|---|",
        ]
        for label, share in r["uncovered"].items():
            lines.append(
                f"| {label} | {100 * share:.1f}% | {fmt(r['ood_reward'][label])} | "
                f"{'yes' if label in r['admissible'] else 'no'} |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path, help="run directories of train.py (finished)")
    p.add_argument(
        "--states",
        choices=("expert", "initial"),
        default="expert",
        help="coverage of the expert's states from each start, or of the initial states (default: expert)",
    )
    p.add_argument("--json", type=Path, default=None, help="also write the records as JSON")
    args = p.parse_args(argv)
    from pst.cli.errors import report_errors
    from pst.fileio import write_json_atomic

    def work() -> int:
        by_env: dict[str, list[dict[str, Any]]] = {}
        for run in args.runs:
            results = _load(run)
            by_env.setdefault(results["config"]["env"], []).append(results)
        records = [validate_task(group, args.states) for group in by_env.values()]
        print(markdown(records))
        if args.json is not None:
            write_json_atomic(args.json, records)
        return 0

    return report_errors("validate_lambda.py", work, paths={"--json": args.json})


if __name__ == "__main__":
    sys.exit(main())
