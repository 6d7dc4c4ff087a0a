#!/usr/bin/env python
"""Does a faster training recipe keep today's quality? Decided on validation starts only.

Runs the main job twice on the task's **validation** starts (`VALIDATION_SEED`; the
evaluation seed is refused): `base`, the task's default profile as it is, and `candidate`, the
same with fewer epochs and/or another learning-rate schedule. Then, per space and split (ID,
OOD), it compares the final reward across seeds: the candidate holds when its mean is at most
one standard deviation (the base's, across seeds) below the base's mean. Both runs resume from
their directories (`OUT/base`, `OUT/candidate`); `OUT/comparison.json` gets the table.

`--base DIR` takes a finished base run instead (its results.json, e.g. one made by an earlier
version of pst): the candidate is then today's code, with or without changes of recipe, and
the comparison says whether a change of implementation (a fused optimiser, a new kernel) keeps
the quality the base had.

    python scripts/recipe_validation.py --env rust-pusht --epochs 60 --lr-schedule cosine \\
        --out runs/recipe-val
    python scripts/recipe_validation.py --base docs/validation/recipe-mlp-pusht/base --out runs/fused
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pst.run.config import RunConfig


def _run(out: Path, cfg: RunConfig) -> dict[str, Any]:
    from pst.run.job import run

    return run(cfg, out, command=" ".join(sys.argv), report=False)


def compare(base: dict[str, Any], cand: dict[str, Any]) -> list[dict[str, Any]]:
    """Per (space, split): both recipes' final reward (mean, std over seeds) and whether the
    candidate's mean is within one of the base's std below the base's mean."""
    rows = []
    cand_rows = {(r["space"], r["lam"] is None): r for r in cand["summary"]}
    for b in base["summary"]:
        c = cand_rows[(b["space"], b["lam"] is None)]
        for split in ("id", "ood"):
            bm, bs = b[split]["final_reward"]["mean"], b[split]["final_reward"]["std"]
            cm, cs = c[split]["final_reward"]["mean"], c[split]["final_reward"]["std"]
            rows.append(
                {
                    "space": b["label"],
                    "split": split,
                    "base": {"mean": bm, "std": bs, "success": b[split]["success"]["mean"]},
                    "candidate": {"mean": cm, "std": cs, "success": c[split]["success"]["mean"]},
                    "holds": bool(cm >= bm - bs),
                }
            )
    return rows


_SAME = ("env", "policy", "profile", "eval_seed", "eval_id", "eval_ood", "seeds", "demos", "demo_seed")
_SAME += ("obs", "cloud", "ball")
"""What a finished base run must share with the candidate to be compared with it (a state run's
configuration has no `obs`, `cloud` or `ball`, as a base from before point clouds has none)."""


def _finished_base(path: Path, candidate: dict[str, Any]) -> dict[str, Any]:
    """The results of a finished base run at `path`, refused unless its task, policy class,
    starts, seeds and demonstrations are the `candidate` configuration's (`RunConfig.to_dict`)."""
    results = path / "results.json"
    if not results.is_file():
        raise SystemExit(f"--base: {results} does not exist (a finished run directory holds one)")
    base = json.loads(results.read_text())
    differ = {k: (base["config"].get(k), candidate.get(k)) for k in _SAME if base["config"].get(k) != candidate.get(k)}
    if differ:
        shown = ", ".join(f"{k} {b!r} (candidate: {c!r})" for k, (b, c) in differ.items())
        raise SystemExit(f"--base: {path} is another comparison's run: {shown}")
    return base


def main(argv: list[str] | None = None) -> int:
    from pst.eval.sets import VALIDATION_SEED, check_not_eval_seed
    from pst.fileio import write_json_atomic
    from pst.policies.config import POLICIES
    from pst.run.config import make_run_config
    from pst.tasks import get_task
    from pst.train.config import paper_config

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="rust-pusht")
    p.add_argument("--policy", default="mlp", choices=sorted(POLICIES))
    p.add_argument("--epochs", type=int, help="the candidate's epochs (default: the profile's)")
    p.add_argument("--base", type=Path, help="a finished base run directory to compare with, instead of running one")
    p.add_argument(
        "--lr-schedule", choices=("constant", "cosine"), help="the candidate's schedule (default: the profile's)"
    )
    p.add_argument("--starts-seed", type=int, default=VALIDATION_SEED, help="validation starts' seed (not 1000)")
    p.add_argument("--workers", type=int, help="trainings at once (default: the profile's)")
    p.add_argument("--data-dir", default="data")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    try:
        check_not_eval_seed(args.starts_seed, "--starts-seed")
        task = get_task(args.env)
    except ValueError as err:
        p.error(str(err))
    if args.base is None and args.epochs is None and args.lr_schedule is None:
        p.error(
            "nothing to compare: give the candidate's --epochs or --lr-schedule, or --base (today's code against a finished run)"
        )

    common = {
        "env": args.env,
        "policy": args.policy,
        "eval_seed": args.starts_seed,
        "data_dir": args.data_dir,
        "workers": args.workers,
    }
    train_cfg = paper_config(args.policy, task)
    if args.lr_schedule is not None:
        train_cfg = dataclasses.replace(
            train_cfg, policy=dataclasses.replace(train_cfg.policy, lr_schedule=args.lr_schedule)
        )
    cand_cfg = make_run_config(epochs=args.epochs, base=train_cfg, **common)
    if args.base is not None:
        base = _finished_base(args.base, json.loads(json.dumps(cand_cfg.to_dict())))
    else:
        base = _run(args.out / "base", make_run_config(**common))
    cand = _run(args.out / "candidate", cand_cfg)

    from pst.eval.report import reward_digits, trained_commits

    rows = compare(base, cand)
    digits = reward_digits(base["summary"])
    base_epochs, base_sched = base["config"]["train"]["epochs"], base["config"]["train"]["policy"]["lr_schedule"]
    cand_epochs, cand_sched = cand["config"]["train"]["epochs"], cand["config"]["train"]["policy"]["lr_schedule"]
    print(f"{args.env} {args.policy}, validation starts (seed {args.starts_seed}), final reward, mean ± std over seeds")
    print(
        f"base: {base_epochs} epochs, {base_sched} (git {trained_commits(base)}); candidate: {cand_epochs} epochs, {cand_sched} (git {trained_commits(cand)})"
    )
    width = digits + 10
    print(f"{'space':8s}{'split':6s}{'base':^{2 * width}s}{'candidate':^{2 * width}s}  holds")
    for r in rows:
        b, c = r["base"], r["candidate"]
        shown = [f"{x['mean']:>{width}.{digits}f} ± {x['std']:<{width - 3}.{digits}f}" for x in (b, c)]
        print(f"{r['space']:8s}{r['split']:6s}{shown[0]}{shown[1]}  {'yes' if r['holds'] else 'NO'}")
    train_s = {name: res["timings"].get("train_and_evaluate") for name, res in (("base", base), ("candidate", cand))}
    payload = {
        "env": args.env,
        "policy": args.policy,
        "starts_seed": args.starts_seed,
        "base": {"epochs": base_epochs, "lr_schedule": base_sched, "git": trained_commits(base)},
        "candidate": {"epochs": cand_epochs, "lr_schedule": cand_sched, "git": trained_commits(cand)},
        "rule": "the candidate's mean final reward >= the base's mean - the base's std across seeds",
        "rows": rows,
        "holds": all(r["holds"] for r in rows),
        "train_and_evaluate_s": train_s,
        "cpu": {"base": base["versions"].get("cpu"), "candidate": cand["versions"].get("cpu")},
    }
    write_json_atomic(args.out / "comparison.json", json.loads(json.dumps(payload)))
    print("holds" if payload["holds"] else "does NOT hold", f"(train+evaluate wall s: {train_s})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
