"""`python train.py` end to end on rust-pusht at a tiny budget, once per policy: the run
directory holds results.json with the documented keys, report.md and its figures."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from pst.eval.records import EPISODE_KEYS

ROOT = Path(__file__).resolve().parents[2]


def _check_run(out: Path, stdout: str, policy: str, spaces: tuple[str, ...]) -> dict:
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["policy"] == policy and results["config"]["env"] == "rust-pusht"
    assert results["command"].startswith("python train.py --env rust-pusht")
    assert set(results["versions"]) >= {"pst", "torch", "numpy", "python"}
    assert results["eval_sets"]["n_id"] == 3 and results["eval_sets"]["n_ood"] == 5
    episodes = results["episodes"]
    assert len(episodes) == len(spaces) * 8
    assert all(tuple(e) == EPISODE_KEYS for e in episodes)
    assert {e["space"] for e in episodes} == set(spaces)
    assert all(e["ood_distance"] == 0 for e in episodes if e["split"] == "id")
    assert all(e["ood_distance"] > 0 for e in episodes if e["split"] == "ood")
    assert [r["label"] for r in results["summary"]] == list(spaces)
    for name in results["figures"].values():
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    report = (out / "report.md").read_text()
    assert "![binned](binned.png)" in report and "![heatmaps](heatmaps.png)" in report
    assert "not a best case" in report and results["command"] in report
    # The one-screen summary names every space and the report.
    assert all(s in stdout for s in spaces) and "report.md" in stdout
    return results


def test_train_py_mlp_smoke(train_py):
    out, stdout = train_py("rust-pusht", "--policy", "mlp")
    _check_run(out, stdout, "mlp", ("P", "T1", "T2"))


@pytest.mark.slow
def test_train_py_diffusion_smoke(train_py):
    out, stdout = train_py("rust-pusht", "--policy", "diffusion", "--spaces", "P,T2")
    results = _check_run(out, stdout, "diffusion", ("P", "T2"))
    assert results["config"]["train"]["policy"]["type"] == "diffusion"


def _train_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("train_main", ROOT / "train.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_train_py_defaults_and_help_are_the_configs():
    from pst.run.config import make_run_config

    parser = _train_module().build_parser()
    a = parser.parse_args([])
    # No option given resolves to make_run_config's own defaults, field for field.
    given = make_run_config(
        a.env, a.policy, a.profile, spaces=a.spaces, device=a.device, data_dir=a.data_dir, lams=a.lam, seeds=a.seeds
    )
    assert given == make_run_config()
    # --help states what the profiles resolve to on the default task, read from the configs.
    text = " ".join(parser.format_help().split())
    for profile in ("default", "paper"):
        mlp, dp = (make_run_config(a.env, policy, profile) for policy in ("mlp", "diffusion"))
        assert f"{profile}: mlp {mlp.train.epochs}, diffusion {dp.train.epochs}" in text
        assert f"{profile}: mlp {mlp.workers}, diffusion {dp.workers}" in text
    assert f"({a.env}: {make_run_config().eval_ood})" in text


def test_train_py_demo_and_eval_seed_flags():
    parser = _train_module().build_parser()
    a = parser.parse_args(["--demo-seed", "3", "--eval-seed", "7"])
    assert (a.demo_seed, a.eval_seed) == (3, 7)
    with pytest.raises(SystemExit):
        parser.parse_args(["--eval-seed", "-1"])
