"""The validation split: starts for choosing recipes, disjoint from the evaluation starts, and the
tuning scripts' refusal of the evaluation seed."""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pst.eval.sets import EVAL_SEED, VALIDATION_SEED, make_eval_sets, make_validation_sets
from pst.tasks import TASK_NAMES, get_task

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = ROOT / "scripts"
# The scripts that choose a recipe, a sampler, an epoch budget or a λ rule.
TUNING_SCRIPTS = ("dp_learning_curve.py", "dp_samplers.py", "validate_lambda.py")


@pytest.mark.parametrize("env", TASK_NAMES)
def test_validation_starts_share_no_start_with_the_evaluation_starts(env):
    task = get_task(env)
    n_id, n_ood = task.spec.n_eval_id, task.spec.n_eval_ood
    val = make_validation_sets(task, n_id, n_ood)
    test = make_eval_sets(task, n_id, n_ood, EVAL_SEED)
    assert val.seed == VALIDATION_SEED and val.id.shape == test.id.shape and val.ood.shape == test.ood.shape
    # Object positions, rounded to a micro-unit: no validation start sits on an evaluation start.
    pos = lambda a: {tuple(p) for p in np.round(task.object_position(a), 6)}  # noqa: E731
    assert not pos(val.inits) & pos(test.inits)
    # The same samplers: both sets lie in the same splits (ID at distance 0, OOD beyond it).
    for sets in (val, test):
        assert np.all(task.ood_distance(sets.id) == 0) and np.all(task.ood_distance(sets.ood) > 0)


def test_validation_sets_refuse_the_evaluation_seed():
    with pytest.raises(ValueError, match=r"seed: 1000 is the evaluation seed"):
        make_validation_sets(get_task("rust-pusht"), 4, 4, seed=EVAL_SEED)


@pytest.mark.parametrize("script", TUNING_SCRIPTS)
def test_no_tuning_script_builds_evaluation_starts(script):
    """Statically: the scripts that choose recipes call make_validation_sets, never make_eval_sets
    or load_or_make_eval_sets, and never name EVAL_SEED."""
    tree = ast.parse((SCRIPTS / script).read_text())
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)} | {
        a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names
    }
    assert not names & {"make_eval_sets", "load_or_make_eval_sets", "EVAL_SEED"}, script


@pytest.mark.parametrize(
    ("script", "args"),
    [
        ("dp_learning_curve.py", ["--tag", "x", "--starts-seed", str(EVAL_SEED)]),
        ("dp_samplers.py", ["missing.pt", "--starts-seed", str(EVAL_SEED)]),
        ("recipe_validation.py", ["--epochs", "3", "--out", "unused", "--starts-seed", str(EVAL_SEED)]),
    ],
)
def test_tuning_scripts_refuse_the_evaluation_seed(script, args):
    proc = subprocess.run([sys.executable, SCRIPTS / script, *args], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "--starts-seed: 1000 is the evaluation seed" in proc.stderr


def _script(name):
    """The module of scripts/<name>.py."""
    sys.path.insert(0, str(SCRIPTS))
    try:
        return __import__(name)
    finally:
        sys.path.remove(str(SCRIPTS))


def test_lambda_validation_refuses_runs_scored_on_the_evaluation_starts(tmp_path):
    """validate_lambda.py checks a λ rule: a run directory whose starts are the evaluation
    starts is refused, naming its starts file."""
    validate_lambda = _script("validate_lambda")
    task = get_task("rust-pusht")
    make_eval_sets(task, 2, 2, EVAL_SEED).save(tmp_path / "eval_sets.npz")
    results = {
        "_run": tmp_path,
        "config": {"env": "rust-pusht", "data": "given", "demos": 1, "demo_seed": 0},
        "dataset": str(tmp_path / "missing.mcap"),
        "eval_sets": {"seed": EVAL_SEED},
        "summary": [],
    }
    with pytest.raises(ValueError, match=r"runs: .*eval_sets.npz: 1000 is the evaluation seed"):
        validate_lambda.validate_task([results], "initial")


def test_recipe_validation_refuses_a_base_scored_on_other_starts(tmp_path):
    """`--base` compares today's code with a finished run: a run scored on the evaluation
    starts (or another task's, observations' or profile's) is refused, naming the argument."""
    from pst.run.config import make_run_config

    config = json.loads(json.dumps(make_run_config("rust-pusht", "mlp", eval_seed=VALIDATION_SEED).to_dict()))
    recipe_validation = _script("recipe_validation")
    for changed, shown in (
        ({"eval_seed": EVAL_SEED}, "eval_seed 1000"),
        ({"seeds": [0, 1]}, "seeds [0, 1]"),
        ({"obs": "points"}, "obs 'points'"),  # a cloud run against a state candidate
        ({"profile": "paper"}, "profile 'paper'"),
    ):
        (tmp_path / "results.json").write_text(json.dumps({"config": {**config, **changed}}))
        with pytest.raises(SystemExit, match=rf"--base: .* another comparison's run: {re.escape(shown)}"):
            recipe_validation.main(["--base", str(tmp_path), "--out", str(tmp_path / "out")])
    with pytest.raises(SystemExit, match=r"--base: .*results.json does not exist"):
        recipe_validation.main(["--base", str(tmp_path / "none"), "--out", str(tmp_path / "out")])


def test_recipe_validation_holds_within_one_std_of_the_base():
    """The rule: the candidate's mean final reward is at least the base's mean minus the base's
    std across seeds, per space and split; just below that it does not hold."""
    recipe_validation = _script("recipe_validation")

    def results(mean_id, mean_ood, std):
        split = lambda m: {"final_reward": {"mean": m, "std": std}, "success": {"mean": 0.5}}  # noqa: E731
        return {"summary": [{"space": "T2", "lam": 150.0, "label": "T2", "id": split(mean_id), "ood": split(mean_ood)}]}

    rows = recipe_validation.compare(results(-40.0, -60.0, 2.0), results(-42.0, -62.01, 9.0))
    assert [(r["split"], r["holds"]) for r in rows] == [("id", True), ("ood", False)]


def test_choose_cloud_points_compares_runs_that_differ_only_in_points(tmp_path):
    """The committed validation runs give the committed choice; a run that differs in more than
    --points (here its epochs) is refused, naming what differs."""
    script = [sys.executable, SCRIPTS / "choose_cloud_points.py"]
    committed = [ROOT / "docs" / "validation" / "points-N" / n for n in ("N32", "N64", "N128")]
    proc = subprocess.run([*script, *map(str, committed)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[-1] == (ROOT / "docs/validation/points-N/choice.txt").read_text().splitlines()[-1]
    other = json.loads((committed[1] / "results.json").read_text())
    other["config"]["epochs"] += 1
    (tmp_path / "results.json").write_text(json.dumps(other))
    proc = subprocess.run([*script, str(committed[0]), str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "differs from" in proc.stderr and "more than --points: epochs" in proc.stderr


def test_dp_samplers_refuses_a_bad_variant_before_any_rollout():
    proc = subprocess.run(
        [sys.executable, SCRIPTS / "dp_samplers.py", "missing.pt", "--variants", "ddim:2,ddim"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "--variants: expected sampler:steps" in proc.stderr and "'ddim'" in proc.stderr
