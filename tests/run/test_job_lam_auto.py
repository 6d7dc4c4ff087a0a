"""`train.py --lam auto`: `--lam` parses `auto`, the run configuration keeps it until it is
resolved, and the main job resolves λ from the run's own demonstrations (`choose_lam`, tests/
transforms/test_locality_choose_lam.py) before any training or evaluation set, and records it."""

from __future__ import annotations

import json

import pytest
from pst.cli.args import lam_values
from pst.run import job
from pst.run.config import make_run_config
from pst.transforms.locality import choose_lam, episode_distances

from tests.run.test_job import ReachTask, tiny_base, tiny_config

# --- --lam auto ------------------------------------------------------------------------------


def test_lam_values_parse_auto_and_refuse_the_rest():
    import argparse

    assert lam_values("auto") == ("auto",)
    assert lam_values("auto,150, 300") == ("auto", 150.0, 300.0)
    for bad in ("auto,auto", "0", "-1,auto", "x", ""):
        with pytest.raises(argparse.ArgumentTypeError):
            lam_values(bad)


def test_run_config_keeps_auto_until_resolved(tmp_path):
    cfg = tiny_config(tmp_path, lams=("auto", 5.0))
    assert cfg.lams == ("auto", 5.0) and cfg.auto_lam is None
    with pytest.raises(ValueError, match="not resolved"):
        cfg.jobs()
    for bad in (("auto", "auto"), (0.0, "auto")):
        with pytest.raises(ValueError, match="lam"):
            tiny_config(tmp_path, lams=bad)
    # Without --lam, the default profile chooses λ from the data; the paper's profile, and a run
    # without T2 (where λ is unused), keep the task's own.
    assert tiny_config(tmp_path).lams == ("auto",)
    assert tiny_config(tmp_path, spaces=("P", "T1")).lams == (ReachTask.spec.default_lam,)
    paper = make_run_config("toy-reach", "mlp", "paper", task=ReachTask(), base=tiny_base(), device="cpu")
    assert paper.lams == (ReachTask.spec.default_lam,)


def test_lam_auto_resolves_from_the_demonstrations_before_training_and_is_recorded(tmp_path, monkeypatch):
    order, trained = [], []
    real_resolve, real_sets, real_train = job.resolve_lam, job.load_or_make_eval_sets, job.train_all

    def resolve(cfg, episodes, task):
        order.append("resolve")
        return real_resolve(cfg, episodes, task)

    def sets(*a, **k):
        order.append("eval sets")
        return real_sets(*a, **k)

    def train_all(train_cfg, episodes, jobs, **k):
        order.append("train")
        trained.append({j.tag for j in jobs})
        return real_train(train_cfg, episodes, jobs, **k)

    task = ReachTask()
    episodes = task.collect_demos(tiny_config(tmp_path).demos, 0)
    auto = choose_lam(episode_distances(episodes, task.layout.entities, task.layout.targets)).lam
    monkeypatch.setattr(job, "resolve_lam", resolve)
    monkeypatch.setattr(job, "load_or_make_eval_sets", sets)
    monkeypatch.setattr(job, "train_all", train_all)

    cfg = tiny_config(tmp_path, spaces=("T2",), seeds=(0,), lams=("auto", 5.0))
    out = tmp_path / "run"
    results = job.run(cfg, out, task=task, log=lambda *_: None)
    assert order == ["resolve", "eval sets", "train"] and trained == [{f"T2-lam{auto:g}", "T2-lam5"}]
    assert results["lam_choice"]["lam"] == auto and results["lam_choice"]["task_lam"] == task.spec.default_lam
    assert list(results["config"]["lams"]) == [auto, 5.0] and results["config"]["auto_lam"] == auto
    stored = json.loads((out / "run_config.json").read_text())
    assert stored["lams"] == [auto, 5.0] and stored["auto_lam"] == auto
    report = (out / "report.md").read_text()
    assert f"T2's λ = {auto:g} was chosen from the demonstrations alone (`--lam auto`)" in report
    assert f"The task's own λ (the paper's) is {task.spec.default_lam:g}" in report
    assert f"T2's λ = {auto:g} from the demonstrations" in job.summary_screen(results, out)
    # Resuming with the same command resolves to the same λ and is accepted; the resolved
    # numbers without `auto` are another configuration.
    again = job.run(cfg, out, task=task, log=lambda *_: None)
    assert again["episodes"] == results["episodes"]
    with pytest.raises(ValueError, match="differs in auto_lam"):
        job.run(
            tiny_config(tmp_path, spaces=("T2",), seeds=(0,), lams=(auto, 5.0)), out, task=task, log=lambda *_: None
        )


def test_a_run_without_auto_records_no_choice(tmp_path):
    cfg = tiny_config(tmp_path, spaces=("T2",), seeds=(0,), lams=(ReachTask.spec.default_lam,))
    results = job.run(cfg, tmp_path / "run", task=ReachTask(), log=lambda *_: None)
    assert "lam_choice" not in results and results["config"]["auto_lam"] is None
    assert "--lam auto" not in (tmp_path / "run" / "report.md").read_text()
