"""The main job's orchestration on a toy task: profile resolution, the phases end to end,
results.json's keys, resuming a run, and refusing to mix runs."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest
from pst.data.dataset import Layout
from pst.data.episode import Episode
from pst.eval.records import EPISODE_KEYS
from pst.policies import MLPConfig
from pst.run import job
from pst.run.config import make_run_config
from pst.run.job import run, summary_screen
from pst.tasks import PaperRecipe, QuickProfile, SpaceTemplate, Task, TaskSpec, get_task
from pst.tasks.spec import QUICK
from pst.train import TrainConfig, paper_config
from pst.transforms.observation import Observation

STEP = 10.0
"""Largest move of the toy agent per step."""


class ReachTask(Task):
    """Bring the agent (starting at the origin) onto a marker; marker radius ID [10, 30],
    OOD (30, 60]. The agent moves toward its commanded position by at most STEP per step."""

    name = "toy-reach"
    layout = Layout(
        pose="SE2",
        entities=("marker",),
        targets=("origin",),
        extras=(),
        actions=("x", "y"),
        init=("x", "y", "theta"),
        dt=0.1,
    )
    spec = TaskSpec(
        horizon=12,
        n_demos=8,
        n_eval_id=6,
        n_eval_ood=10,
        default_lam=15.0,
        space=SpaceTemplate(dim=2, frame="translation", action="absolute"),
        paper={"mlp": PaperRecipe(epochs=4, batch_size=16, seeds=2)},
        margin=10.0,
    )

    def sample_initial_states(self, split, n, seed):
        rng = np.random.default_rng(seed)
        r = rng.uniform(10, 30, n) if split == "id" else rng.uniform(30, 60, n)
        a = rng.uniform(-np.pi, np.pi, n)
        return np.stack([r * np.cos(a), r * np.sin(a), np.zeros(n)], axis=1)

    def ood_distance(self, inits):
        return np.clip((np.hypot(inits[:, 0], inits[:, 1]) - 30) / 30, 0, None)

    def object_position(self, inits):
        return inits[:, :2]

    def draw_id_region(self, ax):
        import matplotlib.patches

        for r in (10, 30):
            ax.add_patch(matplotlib.patches.Circle((0, 0), r, fill=False, color="red"))

    def collect_demos(self, n, seed):
        inits = self.sample_initial_states("id", n, seed)
        env = ReachEnv(inits)
        obs, steps = env.reset(), []
        for _ in range(self.spec.horizon):
            action = obs.entities[:, 0, :2].copy()  # the expert commands the marker position
            steps.append((obs, action))
            obs, reward, info = env.step(action)
        return [
            Episode(
                obs=Observation.stack([o[i] for o, _ in steps]),
                actions=np.stack([a[i] for _, a in steps]),
                rewards=np.zeros(self.spec.horizon),
                init=inits[i],
                success=bool(info["is_success"][i]),
            )
            for i in range(n)
        ]

    def make_batch_env(self, inits):
        return ReachEnv(inits)


class ReachEnv:
    def __init__(self, inits):
        self.inits = np.asarray(inits, dtype=np.float64)
        self.num_envs = len(self.inits)

    def _obs(self):
        n = self.num_envs
        ee = np.concatenate([self.ee, np.zeros((n, 1))], axis=1)
        return Observation(ee, self.inits[:, None, :].copy(), np.zeros((n, 1, 2)), np.zeros((n, 0)))

    def _distance(self):
        return np.hypot(*(self.inits[:, :2] - self.ee).T)

    def reset(self):
        self.ee = np.zeros((self.num_envs, 2))
        self.start = self._distance()
        return self._obs()

    def step(self, actions):
        move = actions - self.ee
        norm = np.maximum(np.linalg.norm(move, axis=1, keepdims=True), 1e-12)
        self.ee = self.ee + move * np.minimum(1.0, STEP / norm)
        d = self._distance()
        return self._obs(), -d, {"distance": d, "is_success": d <= 2.0, "initial_distance": self.start}

    def close(self):
        pass


def tiny_base() -> TrainConfig:
    return TrainConfig(policy=MLPConfig(hidden_layers=2, hidden_dim=32), epochs=1, batch_size=16)


def tiny_config(tmp_path, **kw):
    args = dict(
        spaces=("P", "T2"),
        seeds=(0, 1),
        epochs=2,
        data_dir=str(tmp_path / "data"),
        device="cpu",
        task=ReachTask(),
        base=tiny_base(),
    )
    args.update(kw)
    return make_run_config("toy-reach", "mlp", "default", **args)


# --- configuration ------------------------------------------------------------------------


def test_profiles_resolve_to_the_paper_or_the_quick_values():
    task = get_task("rust-pusht")
    spec = task.spec
    paper = make_run_config("rust-pusht", "mlp", "paper")
    assert paper.train == paper_config("mlp", task)
    assert paper.train.epochs == 1200 and paper.train.batch_size == 1024
    assert paper.seeds == tuple(range(8)) and paper.demos == spec.n_demos
    assert (paper.eval_id, paper.eval_ood) == (spec.n_eval_id, spec.n_eval_ood)
    assert paper.lams == (spec.default_lam,) and paper.spaces == ("P", "T1", "T2")
    dp = make_run_config("rust-pusht", "diffusion", "paper")
    assert dp.seeds == tuple(range(5)) and dp.train.epochs == 5010
    assert (dp.train.policy.chunk, dp.train.policy.attn_dropout, dp.train.batch_size) == (16, 0.01, 256)
    quick = make_run_config("rust-pusht", "mlp", "default")
    q = spec.quick["mlp"]
    assert (quick.train.epochs, quick.train.batch_size, len(quick.seeds)) == (q.epochs, q.batch_size, q.seeds)
    assert quick.lams == ("auto",)  # T2's λ from the demonstrations; the paper's profile keeps the paper's
    # The quick profile changes only training length and batch: the network is the paper's.
    assert quick.train.policy == paper.train.policy
    dq = make_run_config("rust-pusht", "diffusion", "default")
    dq_paper = dp.train.policy
    q = QUICK["diffusion"]
    assert (dq.train.epochs, dq.train.batch_size, len(dq.seeds), dq.train.precision) == (q.epochs, 128, 3, "fp32")
    assert (dq.demos, dq.eval_id, dq.eval_ood) == (spec.n_demos, spec.n_eval_id, spec.n_eval_ood)
    # The CPU recipe as documented (docs/RESULTS.md): a smaller transformer with a condition
    # encoder, clean-sample prediction at lr 1e-3, DDIM 8 at evaluation; the rest is the paper's.
    p = dq.train.policy
    assert (p.n_layers, p.d_model, p.n_cond_layers, p.attn_dropout) == (4, 64, 2, 0.0)
    assert (p.prediction_type, p.lr, p.weight_decay, p.warmup_steps) == ("sample", 1e-3, 1e-3, 200)
    assert (p.sampler, p.num_inference_steps) == ("ddim", 8)
    differs = {f for f in p.__dataclass_fields__ if getattr(p, f) != getattr(dq_paper, f)}
    assert differs == set(q.policy)
    assert (p.history, p.chunk, p.n_action_steps, p.num_train_timesteps) == (2, 16, 8, 100)


def test_a_tasks_own_recipes_set_its_profiles():
    own = {"mlp": QuickProfile(epochs=5, batch_size=8, seeds=2, demos=3, workers=2)}

    class QuickReach(ReachTask):
        spec = dataclasses.replace(ReachTask.spec, quick=own)

    paper = make_run_config("toy-reach", "mlp", "paper", task=QuickReach())
    assert (paper.train.epochs, paper.train.batch_size, paper.seeds, paper.demos) == (4, 16, (0, 1), 8)
    quick = make_run_config("toy-reach", "mlp", "default", task=QuickReach())
    assert (quick.train.epochs, quick.train.batch_size, quick.seeds, quick.demos, quick.workers) == (5, 8, (0, 1), 3, 2)
    # A task without its own quick profile gets the policy's.
    generic = make_run_config("toy-reach", "mlp", "default", task=ReachTask())
    assert (generic.train.epochs, len(generic.seeds)) == (QUICK["mlp"].epochs, QUICK["mlp"].seeds)


def test_explicit_options_override_the_profile():
    cfg = make_run_config(
        "rust-pusht",
        "mlp",
        "paper",
        epochs=3,
        seeds=(4, 7),
        lams=(5, 20),
        demos=2,
        eval_id=1,
        eval_ood=2,
    )
    assert cfg.train.epochs == 3 and cfg.train.checkpoint_every == 3
    assert cfg.seeds == (4, 7) and cfg.lams == (5.0, 20.0)
    assert (cfg.demos, cfg.eval_id, cfg.eval_ood) == (2, 1, 2)
    # P and T1 once per seed, T2 once per λ and seed.
    assert len(cfg.jobs()) == (2 + 2) * 2
    assert cfg.tag("T2", 5.0) == "T2-lam5" and cfg.tag("P", None) == "P"


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(spaces=("P", "T3")), "spaces"),
        (dict(spaces=("P", "P")), "spaces"),
        (dict(lams=(0.0,)), "lam"),
        (dict(lams=(1.0, 2.0), spaces=("P", "T1")), "lam"),
        (dict(seeds=(1, 1)), "seeds"),
        (dict(eval_ood=0), "eval_ood"),
        (dict(device="tpu"), "device"),
    ],
)
def test_bad_options_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        make_run_config("rust-pusht", "mlp", "default", **kw)


# --- the job end to end ---------------------------------------------------------------------


def test_run_writes_results_report_and_figures(tmp_path):
    cfg = tiny_config(tmp_path)
    out = tmp_path / "run"
    results = run(cfg, out, task=ReachTask(), command="python train.py --env toy", log=lambda *_: None)
    on_disk = json.loads((out / "results.json").read_text())
    assert on_disk == json.loads(json.dumps(results))
    for key in ("command", "config", "seeds", "versions", "eval_sets", "summary", "timings", "episodes", "figures"):
        assert key in on_disk
    assert set(on_disk["versions"]) >= {"pst", "torch", "numpy", "python", "cpu", "git", "native"}
    assert set(on_disk["timings"]) == {"collect", "train_and_evaluate", "report"}
    assert on_disk["eval_sets"]["seed"] == cfg.eval_seed
    episodes = on_disk["episodes"]
    n_starts = cfg.eval_id + cfg.eval_ood
    assert len(episodes) == 2 * 2 * n_starts  # spaces x seeds x starts
    assert all(tuple(e) == EPISODE_KEYS for e in episodes)
    assert {(e["space"], e["seed"]) for e in episodes} == {("P", 0), ("P", 1), ("T2", 0), ("T2", 1)}
    assert sum(e["split"] == "ood" for e in episodes) == 4 * cfg.eval_ood
    # Every space and seed was scored on the very same starts.
    starts = {
        (e["space"], e["seed"]): [
            tuple(x["init"]) for x in episodes if (x["space"], x["seed"]) == (e["space"], e["seed"])
        ]
        for e in episodes
    }  # noqa: E501
    assert len({tuple(v) for v in starts.values()}) == 1
    for name in ("report.md", "binned.png", "heatmaps.png", "eval_sets.npz", "run_config.json"):
        assert (out / name).is_file()
    assert (tmp_path / "data" / f"toy-reach-{cfg.demos}-0.mcap").is_file()
    screen = summary_screen(results, out)
    assert "P " in screen and "T2" in screen and "report.md" in screen


def test_the_versions_recorded_are_those_the_run_started_with(tmp_path, monkeypatch):
    """A commit made while a run trains must not be recorded as its code: results.json holds
    the versions read before the trainings, not after them."""
    import pst.run.job
    import pst.train.loop

    checkout = {"git": "the commit the run started on"}
    trained = pst.run.job.train_all

    def train_all_then_commit(*args, **kwargs):
        out = trained(*args, **kwargs)
        checkout["git"] = "a commit made while it trained"
        return out

    for module in (pst.run.job, pst.train.loop):
        monkeypatch.setattr(module, "versions", lambda: dict(checkout))
    monkeypatch.setattr(pst.run.job, "train_all", train_all_then_commit)
    cfg = tiny_config(tmp_path, spaces=("P",), seeds=(0,))
    results = run(cfg, tmp_path / "run", task=ReachTask(), log=lambda *_: None)
    assert checkout["git"] == "a commit made while it trained"
    assert results["versions"] == {"git": "the commit the run started on"} and "trained_with" not in results


def test_a_run_resumed_by_other_code_says_which_code_made_each_result(tmp_path, monkeypatch):
    """results.json's versions are those of the code that trained and scored its results, not
    of the invocation that last wrote it: a finished run re-read by newer code keeps its own; a
    result scored again, or trained again, by newer code is named with each code."""
    import pst.run.job
    import pst.train.loop

    checkout = {"git": "old"}
    for module in (pst.run.job, pst.train.loop):
        monkeypatch.setattr(module, "versions", lambda: dict(checkout))
    cfg = tiny_config(tmp_path, spaces=("P",), seeds=(0, 1))
    out = tmp_path / "run"
    run(cfg, out, task=ReachTask(), log=lambda *_: None)
    checkout["git"] = "new"
    again = run(cfg, out, task=ReachTask(), log=lambda *_: None)
    assert again["versions"] == {"git": "old"} and "trained_with" not in again
    (out / "eval" / "P-seed1.json").unlink()  # scored again by the new code, its training kept
    rescored = run(cfg, out, task=ReachTask(), log=lambda *_: None)
    assert rescored["versions"] == {"git": "new"}
    assert rescored["trained_with"] == {"P-seed0": {"git": "old"}, "P-seed1": {"git": "old"}}
    assert rescored["scored_with"] == {"P-seed0": {"git": "old"}, "P-seed1": {"git": "new"}}
    for name in ("eval/P-seed1.json", "train/P/seed1"):  # trained and scored again
        shutil.rmtree(out / name) if (out / name).is_dir() else (out / name).unlink()
    retrained = run(cfg, out, task=ReachTask(), log=lambda *_: None)
    assert retrained["trained_with"] == {"P-seed0": {"git": "old"}, "P-seed1": {"git": "new"}}
    report = (out / "report.md").read_text()
    assert "Trained with P-seed0: git old; P-seed1: git new. Scored with P-seed0: git old; P-seed1: git new." in report


def test_an_eval_file_without_versions_keeps_what_the_earlier_results_json_said(tmp_path, monkeypatch):
    """A run scored before eval files recorded versions, re-read by newer code: its results
    keep the commit its results.json gave them instead of being claimed by the newer code or
    lost."""
    import pst.run.job
    import pst.train.loop

    checkout = {"git": "old"}
    for module in (pst.run.job, pst.train.loop):
        monkeypatch.setattr(module, "versions", lambda: dict(checkout))
    cfg = tiny_config(tmp_path, spaces=("P",), seeds=(0,))
    out = tmp_path / "run"
    run(cfg, out, task=ReachTask(), log=lambda *_: None)
    scored = json.loads((out / "eval" / "P-seed0.json").read_text())
    del scored["versions"], scored["trained_with"]  # as written before they were recorded
    (out / "eval" / "P-seed0.json").write_text(json.dumps(scored))
    checkout["git"] = "new"
    again = run(cfg, out, task=ReachTask(), log=lambda *_: None)
    assert again["versions"] == {"git": "old"} and "trained_with" not in again


def test_rerun_resumes_and_skips_finished_work(tmp_path, monkeypatch):
    cfg = tiny_config(tmp_path, spaces=("T1",), seeds=(0,))
    out = tmp_path / "run"
    first = run(cfg, out, task=ReachTask(), log=lambda *_: None)

    # Everything finished: a re-run neither trains nor evaluates, and reports the same episodes.
    def fail(*a, **k):
        raise AssertionError("called on a finished run")

    monkeypatch.setattr("pst.train.train", fail)
    monkeypatch.setattr("pst.run.schedule.evaluate_checkpoint", fail)
    again = run(cfg, out, task=ReachTask(), log=lambda *_: None)
    assert again["episodes"] == first["episodes"]
    monkeypatch.undo()

    # An evaluation lost (interrupted before it was written) is redone from the finished
    # checkpoint, and on the CPU gives the same records.
    (out / "eval" / "T1-seed0.json").unlink()
    redone = run(cfg, out, task=ReachTask(), log=lambda *_: None)
    assert redone["episodes"] == first["episodes"]


def test_a_run_directory_is_never_mixed_with_another_configuration(tmp_path):
    cfg = tiny_config(tmp_path, spaces=("P",), seeds=(0,))
    out = tmp_path / "run"
    run(cfg, out, task=ReachTask(), log=lambda *_: None)
    other = dataclasses.replace(cfg, seeds=(0, 1))
    with pytest.raises(ValueError, match="differs in seeds"):
        run(other, out, task=ReachTask(), log=lambda *_: None)


def test_cached_dataset_must_match(tmp_path):
    cfg = tiny_config(tmp_path, spaces=("P",), seeds=(0,))
    path = job.dataset_path(cfg)
    run(cfg, tmp_path / "a", task=ReachTask(), log=lambda *_: None)
    # Replace the cache with a dataset of another seed under the same name.
    other = dataclasses.replace(cfg, demo_seed=5)
    job.collect_or_load(other, ReachTask(), log=lambda *_: None)
    job.dataset_path(other).replace(path)
    with pytest.raises(ValueError, match="seed"):
        job.collect_or_load(cfg, ReachTask(), log=lambda *_: None)


def test_diffusion_policy_runs_through_the_same_pipeline(tmp_path):
    from pst.policies import DiffusionConfig

    base = TrainConfig(
        policy=DiffusionConfig(
            n_layers=1,
            d_model=32,
            n_heads=2,
            chunk=4,
            n_action_steps=2,
            num_train_timesteps=10,
            num_inference_steps=4,
            warmup_steps=0,
        ),
        epochs=1,
        batch_size=32,
    )
    cfg = make_run_config(
        "toy-reach",
        "diffusion",
        "default",
        spaces=("P", "T1"),
        seeds=(0,),
        epochs=1,
        data_dir=str(tmp_path / "data"),
        device="cpu",
        task=ReachTask(),
        base=base,
        eval_id=3,
        eval_ood=4,
    )
    assert (cfg.train.policy.history, cfg.train.policy.chunk) == (2, 4)
    results = run(cfg, tmp_path / "run", task=ReachTask(), log=lambda *_: None)
    assert len(results["episodes"]) == 2 * 7
    assert {r["label"] for r in results["summary"]} == {"P", "T1"}


def test_parallel_trainings_equal_sequential_ones(tmp_path):
    """Trainings, and the evaluations that follow each in its worker, give what the same jobs
    give one after another in this process."""
    import torch

    base = TrainConfig(policy=MLPConfig(hidden_layers=2, hidden_dim=16), epochs=3, batch_size=16, checkpoint_every=1)
    losses, episodes = {}, {}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # what each worker process uses on a 2-core machine
    try:
        for workers in (1, 2):
            cfg = make_run_config(
                "toy-reach",
                "mlp",
                "paper",
                spaces=("P", "T2"),
                seeds=(0, 1),
                epochs=3,
                data_dir=str(tmp_path / "data"),
                device="cpu",
                task=ReachTask(),
                base=base,
                eval_id=3,
                eval_ood=4,
                workers=workers,
            )
            out = tmp_path / f"run-{workers}"
            results = run(cfg, out, task=ReachTask(), log=lambda *_: None)
            assert len(results["episodes"]) == 4 * 7
            episodes[workers] = results["episodes"]
            losses[workers] = {
                p.parent.parent.name + p.parent.name: json.loads(p.read_text())["losses"]
                for p in sorted(out.glob("train/*/*/run.json"))
            }
    finally:
        torch.set_num_threads(threads)
    assert len(losses[2]) == 4 and losses[1] == losses[2]
    assert episodes[1] == episodes[2]
    # The comparison can fail: the seeds do give different trainings.
    assert losses[2]["Pseed0"] != losses[2]["Pseed1"]


def test_demo_and_eval_seeds_choose_the_data_and_the_starts(tmp_path):
    base = tiny_config(tmp_path, spaces=("T1",), seeds=(0,), epochs=1)
    other = tiny_config(tmp_path, spaces=("T1",), seeds=(0,), epochs=1, demo_seed=3, eval_seed=7)
    assert (other.demo_seed, other.eval_seed) == (3, 7)
    first = run(base, tmp_path / "a", task=ReachTask(), log=lambda *_: None)
    second = run(other, tmp_path / "b", task=ReachTask(), log=lambda *_: None)
    # Each demonstration seed has its own cached dataset, with other episodes in it.
    a, b = (ReachTask().load_demos(base.demos, c.demo_seed, job.dataset_path(c)) for c in (base, other))
    assert job.dataset_path(other).name == f"toy-reach-{other.demos}-3.mcap"
    assert not np.array_equal(a[0].init, b[0].init)
    # The evaluation starts come from the eval seed.
    assert (first["eval_sets"]["seed"], second["eval_sets"]["seed"]) == (1000, 7)
    assert first["episodes"][0]["init"] != second["episodes"][0]["init"]
    # A run directory made with one eval seed refuses another.
    with pytest.raises(ValueError, match="eval_seed"):
        run(dataclasses.replace(base, eval_seed=7), tmp_path / "a", task=ReachTask(), log=lambda *_: None)
    with pytest.raises(ValueError, match="demo_seed"):
        make_run_config("rust-pusht", "mlp", "default", demo_seed=-1)


def test_the_screen_summary_shows_rewards_in_metres_to_three_significant_digits():
    def split(mean, std):
        return {"final_reward": {"mean": mean, "std": std}, "success": {"mean": 0.5, "std": 0.1}}

    rows = [{"label": "P", "seeds": [0, 1, 2], "id": split(-0.0313, 0.003), "ood": split(-0.1404, 0.0061)}]
    results = {"config": {"policy": "diffusion", "env": "aloha-pusht"}, "summary": rows}
    screen = summary_screen(results, "run")
    assert "-0.031 ± 0.003" in screen and "-0.140 ± 0.006" in screen


def test_rescore_scores_the_same_trainings_on_another_draw_of_starts(tmp_path, monkeypatch):
    from pst.eval.experiments import group_experiments, second_draw
    from pst.run import schedule
    from pst.run.rescore import rescore

    quiet = {"log": lambda *_: None}
    first = run(tiny_config(tmp_path), tmp_path / "run", task=ReachTask(), progress=False, report=False, **quiet)
    again = rescore(tmp_path / "run", 3000, tmp_path / "again", device="cpu", task=ReachTask(), **quiet)
    stored = json.loads(json.dumps(first["config"]))
    assert again["config"] == {**stored, "eval_seed": 3000} and again["rescored_from"] == str(tmp_path / "run")
    runs = lambda r: sorted({(e["space"], e["lam"], e["seed"]) for e in r["episodes"]})  # noqa: E731
    assert runs(again) == runs(first) and len(again["episodes"]) == len(first["episodes"])
    starts = lambda r: {tuple(e["init"]) for e in r["episodes"]}  # noqa: E731
    assert not starts(again) & starts(first)  # another draw: no start in common
    # Each training is the run's own: its versions are the training's, not re-made.
    assert set(again["trained_with"]) == {"P-seed0", "P-seed1", "T2-seed0", "T2-seed1"}
    # Resumable: a second call scores nothing again.
    monkeypatch.setattr(schedule, "evaluate_checkpoint", lambda *a, **k: pytest.fail("scored twice"))
    resumed = rescore(tmp_path / "run", 3000, tmp_path / "again", device="cpu", task=ReachTask(), **quiet)
    assert resumed["episodes"] == again["episodes"]
    # The report sees one experiment on the default starts and its second draw.
    experiments = group_experiments([("a", first), ("b", again)], {"toy-reach": ReachTask()})
    shown, other = sorted(experiments, key=lambda e: e.eval_seed)
    assert (shown.in_figure, other.in_figure) == (True, False)
    assert second_draw(shown, experiments) is other
    # Refused: the run's own starts, the validation starts, the run itself as the output.
    for seed, out, match in [(1000, "x", "the seed"), (2000, "x", "VALIDATION_SEED"), (3000, "run", "the run itself")]:
        with pytest.raises(ValueError, match=match):
            rescore(tmp_path / "run", seed, tmp_path / out, device="cpu", task=ReachTask(), **quiet)
