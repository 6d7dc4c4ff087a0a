"""`python train.py --env metaworld-pickplace|metaworld-assembly` end to end at a tiny budget:
collection with the expert, training in P/T1/T2, evaluation in worker processes, report.
Measured 14 s (PickPlace) and 19 s (Assembly) on the shared 2 cores, so in the default suite."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from pst.eval.records import EPISODE_KEYS
from pst.run.config import make_run_config
from pst.tasks import get_task
from pst.tasks.spec import QUICK

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("env", ["metaworld-pickplace", "metaworld-assembly"])
def test_train_py_runs_end_to_end(tmp_path, train_py, env):
    out, _ = train_py(env, timeout=900)
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["env"] == env
    episodes = results["episodes"]
    assert len(episodes) == 3 * 8 and all(tuple(e) == EPISODE_KEYS for e in episodes)
    assert all(e["ood_distance"] == 0 for e in episodes if e["split"] == "id")
    assert all(0 < e["ood_distance"] <= 1 for e in episodes if e["split"] == "ood")
    for name in results["figures"].values():
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert (out / "report.md").exists()
    assert list((tmp_path / "data").glob(f"{env}-3-*.mcap"))


# The paper's appendix tables for the two Meta-World tasks: MLP (batch, epochs), Diffusion
# Policy (T_A,p, T_A,e, epochs, attention dropout), and the task table (demos, λ).
PAPER = {
    "metaworld-pickplace": {"mlp": (512, 600), "diffusion": (10, 8, 5010, 0.3), "demos": 100, "lam": 0.1},
    "metaworld-assembly": {"mlp": (512, 600), "diffusion": (10, 8, 1800, 0.3), "demos": 200, "lam": 0.2},
}


@pytest.mark.parametrize("env", sorted(PAPER))
def test_paper_profile_resolves_to_the_papers_numbers(env):
    want = PAPER[env]
    mlp = make_run_config(env, "mlp", "paper")
    assert (mlp.train.batch_size, mlp.train.epochs) == want["mlp"]
    assert (mlp.train.policy.hidden_layers, mlp.train.policy.hidden_dim, mlp.train.policy.dropout) == (5, 512, 0.05)
    assert (mlp.train.policy.lr, mlp.train.policy.weight_decay) == (1e-3, 1e-5)
    assert len(mlp.seeds) == 8
    dp = make_run_config(env, "diffusion", "paper")
    p = dp.train.policy
    assert (p.chunk, p.n_action_steps, dp.train.epochs, p.attn_dropout) == want["diffusion"]
    assert (p.history, p.n_layers, p.lr, dp.train.batch_size) == (2, 8, 1e-4, 256)
    assert (p.sampler, p.num_inference_steps) == ("ddpm", 100)
    assert len(dp.seeds) == 5
    for cfg in (mlp, dp):
        assert (cfg.demos, cfg.eval_id, cfg.eval_ood, cfg.lams) == (want["demos"], 100, 450, (want["lam"],))


def test_quick_profile_of_assembly_trains_half_the_epochs():
    quick = get_task("metaworld-assembly").spec.quick["mlp"]
    asm = make_run_config("metaworld-assembly", "mlp", "default")
    assert (asm.train.epochs, asm.train.batch_size, len(asm.seeds)) == (quick.epochs, quick.batch_size, quick.seeds)
    assert asm.train.epochs == QUICK["mlp"].epochs // 2
    # Only the training length differs: the network, demos and evaluation sets are the paper's.
    paper = make_run_config("metaworld-assembly", "mlp", "paper")
    assert asm.train.policy == paper.train.policy
    assert (asm.demos, asm.eval_id, asm.eval_ood) == (200, 100, 450)
    pick = make_run_config("metaworld-pickplace", "mlp", "default")
    assert pick.train.epochs == QUICK["mlp"].epochs
