"""`pst report`'s reading of run files: one run counted once, conflicting copies refused, and
damaged results.json files named."""

from __future__ import annotations

import json
import re

import pytest
from pst.eval.experiments import group_experiments, load_experiments

from tests.eval.test_claims import _results, _seeds
from tests.run.test_job import ReachTask

TASKS = {"toy-reach": ReachTask()}


def test_a_run_given_twice_with_the_same_results_counts_once():
    p = _results("mlp", "P", None, _seeds([-60, -62], [-90, -92]))
    (e,) = group_experiments([("grid", p), ("ablation", json.loads(json.dumps(p)))], TASKS)
    assert e.n_runs == 2 and len(e.records) == len(p["episodes"])
    assert e.duplicates == ("ablation: P seed 0, P seed 1 (as in grid)",)


def test_two_results_for_the_same_space_and_seed_are_refused_naming_both_files():
    first = _results("mlp", "P", None, _seeds([-135.1, -60], [-90, -92]))
    second = _results("mlp", "P", None, _seeds([-110.1, -60], [-90, -92]))
    with pytest.raises(
        ValueError, match=r"b\.json and a\.json hold different results for P seed 0.*-110.1 against -135.1"
    ):
        group_experiments([("a.json", first), ("b.json", second)], TASKS)


def test_a_garbled_results_file_is_named(tmp_path):
    run = tmp_path / "runs" / "P-seed0"
    run.mkdir(parents=True)
    (run / "results.json").write_text('{"config": {"env": "toy-re')
    with pytest.raises(ValueError, match=re.escape(f"{run / 'results.json'}: damaged run results, not valid JSON")):
        load_experiments([tmp_path / "runs"], TASKS)


@pytest.mark.parametrize(
    "payload, says",
    [
        ({}, "neither `episodes` nor the reason it was not evaluated"),
        ({"episodes": [], "config": {}}, "`config` lacks env, policy"),
        ("episodes without a config", "lacks"),
        ("a record without its reward", "episode record 0 lacks final_reward"),
    ],
)
def test_a_results_file_without_its_runs_is_refused_not_dropped(tmp_path, payload, says):
    good = _results("mlp", "P", None, _seeds([-60, -62], [-90, -92]))
    if payload == "episodes without a config":
        payload = {"episodes": good["episodes"]}
    elif payload == "a record without its reward":
        payload = json.loads(json.dumps(good))
        del payload["episodes"][0]["final_reward"]
    (tmp_path / "good.json").write_text(json.dumps(good))
    (tmp_path / "bad.json").write_text(json.dumps(payload))
    with pytest.raises(
        ValueError,
        match=re.escape(f"{tmp_path / 'bad.json'}: damaged or not a pst results.json") + ".*" + re.escape(says),
    ):
        load_experiments([tmp_path / "good.json", tmp_path / "bad.json"], TASKS)


def test_a_run_that_was_not_evaluated_is_left_out():
    unevaluated = {"config": {}, "evaluation": "pst has no simulator of this dataset's task"}
    p = _results("mlp", "P", None, _seeds([-60, -62], [-90, -92]))
    (e,) = group_experiments([("robot", unevaluated), ("sim", p)], TASKS)
    assert e.sources == ("sim",)
