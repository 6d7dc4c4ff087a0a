"""The `aloha-pusht` task: its spec (the paper's PushT-real column), the default Diffusion Policy
profile, `train.py --env aloha-pusht` at a tiny budget, the real-world table of the report, and
a teleoperated episode recorded on the arm (the env itself is tests/envs/test_aloha_pusht.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pst.envs import aloha_pusht as E
from pst.eval.records import EPISODE_KEYS
from pst.run.config import make_run_config
from pst.tasks import get_task
from pst.tasks.spec import QUICK


def test_task_spec_is_the_papers_pusht_real_column():
    task = get_task("aloha-pusht")
    spec = task.spec
    assert spec.default_lam == 0.225 and spec.n_demos == 200
    assert (spec.n_eval_id, spec.n_eval_ood) == (15, 15)
    assert (spec.quick["mlp"].eval_id, spec.quick["mlp"].eval_ood) == (100, 450)
    dp = spec.paper["diffusion"]
    assert dp.epochs == 1750 and dp.policy["n_action_steps"] == 6 and dp.policy["attn_dropout"] == 0.1
    assert dp.policy["sampler"] == "ddim" and dp.policy["num_inference_steps"] == 16
    inits = task.sample_initial_states("ood", 200, seed=1)
    assert np.all(task.ood_distance(inits) > 0) and np.all(task.ood_distance(inits) <= 1)
    id_inits = task.sample_initial_states("id", 200, seed=1)
    assert np.all(task.ood_distance(id_inits) == 0)
    assert np.all(np.linalg.norm(id_inits[:, :2] - E.TARGET, axis=1) >= 0.05)


def test_default_dp_profile_is_the_cpu_recipe_with_pusht_reals_execution():
    """The paper's 9 M-parameter DP does not learn in a CPU's step budget (docs/RESULTS.md): the
    default profile must be the recipe that does (`QUICK`), not the paper's network."""
    cfg = make_run_config("aloha-pusht", "diffusion")
    cpu = QUICK["diffusion"]
    policy = cfg.train.policy
    for name, value in cpu.policy.items():
        if name != "num_inference_steps":
            assert getattr(policy, name) == value, name
    assert (policy.n_action_steps, policy.num_inference_steps, policy.sampler) == (6, 16, "ddim")
    assert (cfg.train.batch_size, cfg.workers, len(cfg.seeds)) == (cpu.batch_size, cpu.workers, cpu.seeds)
    assert (cfg.eval_id, cfg.eval_ood) == (100, 450)


def test_train_py_runs_end_to_end(train_py):
    out, _ = train_py("aloha-pusht", "--spaces", "P,T2", timeout=900)
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["env"] == "aloha-pusht"
    episodes = results["episodes"]
    assert all(tuple(e) == EPISODE_KEYS for e in episodes)
    for e in episodes:
        assert e["distance_moved"] == pytest.approx(e["initial_distance"] - e["final_distance"])
    assert "mean dist. moved towards goal" in (out / "report.md").read_text()


def test_real_world_table_weights_id_and_ood_equally_and_gives_each_split():
    from pst.eval.report import real_world_markdown

    def rec(space, split, initial, final):
        return {"space": space, "lam": None, "split": split, "initial_distance": initial, "final_distance": final}

    # P has three OOD episodes to one ID: pooled, they would weigh 3:1; the paper's 15 + 15 weigh 1:1.
    records = [
        rec("P", "id", 0.2, 0.1),
        *[rec("P", "ood", 0.4, 0.5)] * 3,
        rec("T2", "id", 0.3, 0.0),
        rec("T2", "ood", 0.0, 0.1),
    ]
    table = real_world_markdown(records)
    rows = {line.split(" | ")[0].strip("| "): line.split(" | ")[1:] for line in table.splitlines()[2:]}
    both = " (ID + OOD, equally weighted)"
    assert [c.strip(" |") for c in rows["mean dist. at termination" + both]] == ["0.3000", "0.0500"]
    # P: moved 0.1 and -0.1; T2: 0.3 and -0.1.
    assert [c.strip(" |") for c in rows["mean dist. moved towards goal" + both]] == ["0.0000", "0.1000"]
    # P: 50% and -25%; T2: 100% and 0 (a start at the goal counts as 0).
    assert [c.strip(" |") for c in rows["mean rel. dist. moved towards goal" + both]] == ["12.50%", "50.00%"]
    assert [c.strip(" |") for c in rows["mean dist. moved towards goal (OOD)"]] == ["-0.1000", "-0.1000"]
    assert [c.strip(" |") for c in rows["mean dist. at termination (ID)"]] == ["0.1000", "0.0000"]


def test_teleop_session_records_an_aloha_episode(tmp_path, monkeypatch):
    import pygame
    from pst.data.dataset import read_dataset
    from pst.teleop import TeleopConfig, teleop

    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("MUJOCO_GL", "egl")

    def move(x, y):
        return pygame.event.Event(pygame.MOUSEMOTION, pos=(x, y), rel=(0, 0), buttons=(0, 0, 0))

    def key(k):
        return pygame.event.Event(pygame.KEYDOWN, key=k, mod=0, unicode="", scancode=0)

    frames = iter([[move(150, 250)], [], [], [key(pygame.K_SPACE)], [key(pygame.K_k)]])
    result = teleop(
        tmp_path / "aloha.mcap",
        TeleopConfig(env="aloha-pusht", window=300, fps=0, seed=1),
        events=lambda: next(frames, [pygame.event.Event(pygame.QUIT)]),
    )
    assert (result.kept, result.finished) == (1, 1)
    (episode,) = read_dataset(tmp_path / "aloha.mcap").episodes
    assert episode.actions.shape == (3, 8)
    np.testing.assert_allclose(episode.actions[0, :3], [*E.table_point(0.5, 250 / 300, E.Z_PUSH), E.Z_PUSH])
    np.testing.assert_allclose(episode.obs.ee[0], E.EE_HOME, atol=2e-3)
