"""The task interface: each registered task's spec, the problem spaces the base class builds from
it, the paper's configurations from its recipes, the spec's own checks, and demonstrations
recorded and reloaded only while they match the task."""

from __future__ import annotations

import subprocess
import sys
from typing import get_args

import pytest
from pst.policies.config import PolicyType
from pst.tasks import TASK_NAMES, PaperRecipe, QuickProfile, SpaceTemplate, TaskSpec, get_task
from pst.train import paper_config
from pst.transforms.problem_space import Kind

from tests.run.test_job import ReachTask

TEMPLATE = SpaceTemplate(dim=2, frame="translation", action="absolute")


def spec(**kw) -> TaskSpec:
    fields = dict(horizon=10, n_demos=4, n_eval_id=2, n_eval_ood=3, default_lam=1.5, space=TEMPLATE, paper={})
    return TaskSpec(**{**fields, **kw})


@pytest.mark.parametrize("name", TASK_NAMES)
def test_every_task_declares_a_spec_whose_spaces_and_paper_configs_build(name):
    task = get_task(name)
    assert isinstance(task.spec, TaskSpec) and task.name == name
    for kind in get_args(Kind):
        space = task.problem_space(kind, None, history=2, chunk=10)
        assert (space.kind, space.dim, space.frame, space.action) == (
            kind,
            task.spec.space.dim,
            task.spec.space.frame,
            task.spec.space.action,
        )
        assert (space.entity_names, space.target_names, space.extra_names) == (
            task.layout.entities,
            task.layout.targets,
            task.layout.extras,
        )
        assert space.lam == (task.spec.default_lam if kind == "T2" else None)
    # Every policy class has the paper's recipe on every task, and it builds a training config.
    assert set(task.spec.paper) == set(get_args(PolicyType))
    for policy in get_args(PolicyType):
        cfg = paper_config(policy, task)
        recipe = task.spec.paper[policy]
        assert (cfg.policy.type, cfg.epochs, cfg.batch_size) == (policy, recipe.epochs, recipe.batch_size)
        assert all(getattr(cfg.policy, k) == v for k, v in recipe.policy.items())
    assert task.params()["action"] == task.spec.space.action


def test_the_base_class_applies_lambda_and_the_problem_space_checks_it():
    task = ReachTask()
    assert task.problem_space("T2", None, 1, 1).lam == 15.0
    assert task.problem_space("T2", 4.0, 1, 1).lam == 4.0
    # P and T1 take no λ: one given for them is not theirs to use.
    assert task.problem_space("T1", 4.0, 1, 1).lam is None
    for bad in (0.0, -1.0, float("nan"), True):
        with pytest.raises(ValueError, match="lam"):
            task.problem_space("T2", bad, 1, 1)
    with pytest.raises(ValueError, match="kind"):
        task.problem_space("T3", None, 1, 1)  # type: ignore[arg-type]


def test_paper_config_needs_a_policy_class_and_the_tasks_recipe_for_it():
    task = ReachTask()  # a recipe for the MLP only
    assert paper_config("mlp", task).epochs == 4
    with pytest.raises(ValueError, match="policy: the paper gives no diffusion hyperparameters for toy-reach"):
        paper_config("diffusion", task)
    with pytest.raises(ValueError, match="policy: expected one of mlp, diffusion"):
        paper_config("vae", task)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(horizon=0), "horizon"),
        (dict(n_eval_ood=2.5), "n_eval_ood"),
        (dict(n_demos=True), "n_demos"),
        (dict(default_lam=0.0), "default_lam"),
        (dict(default_lam=150), "default_lam"),  # an int: the task's length unit is a float
        (dict(default_lam=float("inf")), "default_lam"),
        (dict(space=("translation",)), "space"),
        (dict(paper={"mlp": (1024, 1200)}), "paper"),
        (dict(quick={"mlp": PaperRecipe(epochs=1, batch_size=1, seeds=1)}), "quick"),
    ],
)
def test_a_bad_spec_is_refused_naming_the_field(kw, match):
    with pytest.raises(ValueError, match=match):
        spec(**kw)


def test_recipes_refuse_counts_below_one():
    with pytest.raises(ValueError, match="seeds"):
        PaperRecipe(epochs=10, batch_size=8, seeds=0)
    with pytest.raises(ValueError, match="checkpoint_every"):
        QuickProfile(epochs=10, batch_size=8, seeds=1, checkpoint_every=0)
    assert QuickProfile(epochs=10, batch_size=8, seeds=1).demos is None


def test_recorded_demos_reload_only_while_they_match(tmp_path, monkeypatch):
    task = get_task("rust-pusht")
    path = tmp_path / "demos.mcap"
    episodes = task.record_demos(2, 7, path)
    again = task.load_demos(2, 7, path)
    assert [len(e) for e in again] == [len(e) for e in episodes]
    assert [e.init.tolist() for e in again] == [e.init.tolist() for e in episodes]

    with pytest.raises(ValueError, match="holds \\(task, demos, seed\\)"):
        task.load_demos(3, 7, path)
    with pytest.raises(ValueError, match="holds \\(task, demos, seed\\)"):
        task.load_demos(2, 8, path)
    # A dataset recorded before the task changed (say, another horizon) must not be reused silently.
    original = task.params()
    monkeypatch.setattr(type(task), "params", lambda self: {**original, "horizon": -1})
    with pytest.raises(ValueError, match="other task parameters"):
        task.load_demos(2, 7, path)
    with pytest.raises(ValueError, match="n: expected at least 1"):
        task.record_demos(0, 0, tmp_path / "x.mcap")


def test_tasks_load_without_torch():
    # The CLIs read tasks for every command; the spec is plain data, so torch stays unloaded.
    code = "import sys; from pst.tasks import get_task; get_task('rust-pusht').spec; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
