#!/usr/bin/env python
"""Does a diagnostic computed before any training rank the problem spaces as their trained
policies' OOD reward does? Spearman's ρ of `pst.eval.coverage.action_gap` (and, for comparison,
the uncovered share of `pst coverage`) against the measured OOD final reward, over every space
and λ of every committed experiment.

Per task: the expert demonstrations (the runs' dataset, `data/`), the task's scripted expert from
the OOD **validation** starts (`--starts-seed`, never the evaluation starts), and per (space, λ)
the mean over those starts of the action gap and of the uncovered share (`pst coverage --states
expert`, the same computation). Per experiment (task · policy class · profile:
state runs on the default evaluation starts) with three variants or more: ρ between minus the
gap and the mean over seeds of the OOD final reward. Pooled: ρ over every experiment's points,
each value replaced by its fractional rank within its experiment (so that rewards in px, m and
Meta-World scores pool). One line per experiment and the pooled ρ are printed; `--out` writes
diagnostic.json and diagnostic.png (per experiment: OOD reward against the gap).

    python scripts/diagnostic_rank.py docs/runs --out docs/validation/diagnostic
    python scripts/diagnostic_rank.py docs/runs --tasks rust-pusht --k 1,4,8,16,32   # choose k
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def fractional_ranks(v: np.ndarray) -> np.ndarray:
    from scipy.stats import rankdata

    return (rankdata(v) - 1) / max(len(v) - 1, 1)


def main() -> None:
    from pst.eval.coverage import coverage
    from pst.eval.experiments import load_experiments
    from pst.eval.sets import EVAL_SEED, VALIDATION_SEED, check_not_eval_seed, make_validation_sets
    from pst.fileio import write_json_atomic
    from scipy.stats import spearmanr

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run directories or results.json files (docs/runs)")
    ap.add_argument("--tasks", default=None, help="only these tasks (comma list)")
    ap.add_argument("--k", default="8", help="neighbours of the gap's predictor; a comma list compares several")
    ap.add_argument("--n-ood", type=int, default=200, help="OOD validation starts the expert runs from")
    ap.add_argument("--starts-seed", type=int, default=VALIDATION_SEED)
    ap.add_argument("--data-dir", default="data")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    check_not_eval_seed(args.starts_seed, "--starts-seed")
    ks = [int(k) for k in args.k.split(",")]
    experiments = [
        e for e in load_experiments(args.runs) if e.observation == "state" and e.eval_seed == EVAL_SEED and e.task
    ]
    if args.tasks:
        experiments = [e for e in experiments if e.env in args.tasks.split(",")]
    points: list[dict] = []
    for env in dict.fromkeys(e.env for e in experiments):
        task = next(e.task for e in experiments if e.env == env)
        assert task is not None
        n = task.spec.n_demos
        path = Path(args.data_dir) / f"{env}-{n}-0.mcap"
        episodes = task.load_demos(n, 0, path) if path.exists() else task.record_demos(n, 0, path)
        sets = make_validation_sets(task, 1, args.n_ood, args.starts_seed)
        variants = sorted({(r["space"], r["lam"]) for e in experiments if e.env == env for r in e.records},
                          key=lambda v: (v[0], v[1] or 0.0))  # fmt: skip
        gaps, covered = {}, {}
        for k in ks:
            report = coverage(task, episodes, variants, sets, states="expert", seed=args.starts_seed, k=k)
            for v, c in zip(variants, report.spaces):
                gaps[(v, k)] = report.gap(c, "ood")
                covered[v] = report.share(c, "ood")
        for e in (x for x in experiments if x.env == env):
            for space, lam in sorted({(r["space"], r["lam"]) for r in e.records}, key=lambda v: (v[0], v[1] or 0.0)):
                ood = e.per_seed(space, lam, "ood")
                points.append(
                    {
                        "experiment": f"{e.label} ({e.profile}, {e.epochs} epochs)",
                        "env": env,
                        "policy": e.policy,
                        "space": space,
                        "lam": lam,
                        "seeds": int(ood.size),
                        "ood_reward": float(ood.mean()),
                        "gap": {str(k): gaps[((space, lam), k)] for k in ks},
                        "uncovered": covered[(space, lam)],
                    }
                )
    groups = {p["experiment"]: [] for p in points}
    for p in points:
        groups[p["experiment"]].append(p)
    result: dict = {"starts_seed": args.starts_seed, "n_ood": args.n_ood, "k": ks, "experiments": {}, "pooled": {}}
    measures = {f"gap k={k}": (lambda p, k=k: -p["gap"][str(k)]) for k in ks} | {"uncovered": lambda p: -p["uncovered"]}
    pooled: dict[str, tuple[list, list]] = {m: ([], []) for m in measures}
    for name, ps in groups.items():
        if len(ps) < 3:
            continue
        reward = np.array([p["ood_reward"] for p in ps])
        row = {}
        for m, score in measures.items():
            s = np.array([score(p) for p in ps])
            row[m] = float(spearmanr(s, reward).statistic)
            pooled[m][0].extend(fractional_ranks(s))
            pooled[m][1].extend(fractional_ranks(reward))
        result["experiments"][name] = {"n": len(ps), "rho": row}
        print(f"{name:60s} n={len(ps):2d}  " + "  ".join(f"{m} ρ={v:+.2f}" for m, v in row.items()))
    for m, (s, r) in pooled.items():
        result["pooled"][m] = float(spearmanr(s, r).statistic) if s else None
    print("pooled: " + "  ".join(f"{m} ρ={v:+.2f}" for m, v in result["pooled"].items() if v is not None))
    result["points"] = points
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(args.out / "diagnostic.json", result)
        plot(groups, ks[0], args.out / "diagnostic.png")
        print(f"wrote {args.out / 'diagnostic.json'} and diagnostic.png")


def plot(groups: dict[str, list[dict]], k: int, path: Path) -> None:
    from pst.eval.figures import pyplot
    from pst.fileio import save_figure

    plt = pyplot()
    shown = [(n, ps) for n, ps in groups.items() if len(ps) >= 3]
    cols = min(4, len(shown))
    rows = -(-len(shown) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 2.9 * rows), layout="constrained", squeeze=False)
    for ax, (name, ps) in zip(axes.flat, shown):
        for p in ps:
            colour = {"P": "tab:blue", "T1": "tab:orange", "T2": "tab:green"}[p["space"]]
            ax.scatter(p["gap"][str(k)], p["ood_reward"], color=colour, s=18)
            if p["lam"] is not None:
                ax.annotate(f"{p['lam']:g}", (p["gap"][str(k)], p["ood_reward"]), fontsize=6)
        ax.set_title(name.replace(" (", "\n("), fontsize=7)
        ax.set_xlabel(f"action gap (k={k})", fontsize=7)
        ax.set_ylabel("OOD final reward", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(shown) :]:
        ax.axis("off")
    save_figure(fig, path)


if __name__ == "__main__":
    main()
