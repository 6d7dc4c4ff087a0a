"""`pst sweep` on a toy task: the grid's expansion, a sweep on the process pool and on a local
Ray writing the same records, skipping finished runs, a failed run tried once more then
reported while the others go on, `--status`, and `pst report` over the sweep."""

from __future__ import annotations

import json
import os
import shutil
import socket
import sys
from pathlib import Path

import pytest
from pst.cli import main
from pst.cli.sweep import parse_spec, read_spec_file
from pst.eval.experiments import load_experiments
from pst.fileio import write_json_atomic
from pst.run import sweep
from pst.run.index import sweep_status
from pst.run.sweep import run_sweep

from tests.run.test_job import ReachTask, tiny_base

TOY = ("toy-reach", "toy-flaky", "toy-broken")


class FlakyTask(ReachTask):
    """Its evaluation fails the first time in each run directory (a marker file remembers), as a
    worker lost mid-run would; the second attempt resumes from the finished training."""

    name = "toy-flaky"

    def __init__(self, markers: str):
        self.markers = markers

    def make_batch_env(self, inits):
        marker = Path(self.markers) / "failed-once"
        if not marker.exists():
            marker.touch()
            raise RuntimeError("flaky evaluation (first attempt)")
        return super().make_batch_env(inits)


class BrokenTask(ReachTask):
    """Its evaluation always fails."""

    name = "toy-broken"

    def make_batch_env(self, inits):
        raise RuntimeError("broken evaluation")


SPEC = {"env": "toy-reach", "spaces": "P,T2", "seeds": "0-1", "epochs": "2", "eval-id": "3", "eval-ood": "4"}
GRID = {**SPEC, "env": "toy-reach,toy-flaky,toy-broken"}
"""Twelve runs: four of each task; the first toy-flaky run to evaluate fails once, every toy-broken run twice."""


def _tasks(markers: Path) -> dict:
    return {"toy-reach": ReachTask(), "toy-flaky": FlakyTask(str(markers)), "toy-broken": BrokenTask()}


def _sweep(out: Path, tasks: dict, spec: dict = GRID, **kw) -> sweep.SweepOutcome:
    return run_sweep(
        parse_spec(spec, env_names=TOY),
        out,
        tasks=tasks,
        bases={"mlp": tiny_base()},
        device="cpu",
        log=lambda *_: None,
        progress=False,
        **kw,
    )


def _records(out: Path) -> dict[str, list]:
    return {p.parent.name: json.loads(p.read_text())["episodes"] for p in sorted(out.glob("runs/*/results.json"))}


def _names(env: str) -> list[str]:
    return sorted(f"{env}-mlp-{tag}-seed{k}-demo0-eval1000" for tag in ("P", "T2-lamauto") for k in (0, 1))


@pytest.fixture(scope="module")
def pool_sweep(tmp_path_factory) -> tuple[Path, sweep.SweepOutcome]:
    out = tmp_path_factory.mktemp("pool") / "sweep"
    return out, _sweep(out, _tasks(out.parent), workers=2)


# --- the grid -------------------------------------------------------------------------------


def test_spec_values_parse_from_flags_and_spec_files(tmp_path):
    spec = parse_spec({"env": "rust-pusht,metaworld-pickplace", "seeds": "0-7", "lam": "50,auto", "demo-seed": "0-2"})
    assert spec.env == ("rust-pusht", "metaworld-pickplace") and spec.seeds == tuple(range(8))
    assert spec.lam == (50.0, "auto") and spec.demo_seed == (0, 1, 2) and spec.eval_seed == (1000,)
    assert parse_spec({"env": "rust-pusht", "seeds": "3"}).seeds == (0, 1, 2)  # a count, as in train.py
    assert parse_spec({"env": "rust-pusht", "seeds": "2,5-6"}).seeds == (2, 5, 6)
    path = tmp_path / "grid.toml"
    path.write_text('env = ["rust-pusht"]\npolicy = ["mlp", "diffusion"]\nseeds = [0, 4]\nepochs = 5\neval-ood = 7\n')
    spec = parse_spec(read_spec_file(path))
    assert (spec.policy, spec.seeds, spec.epochs, spec.eval_ood) == (("mlp", "diffusion"), (0, 4), 5, 7)
    for bad, match in (
        ({"env": "rust-pusht", "seed": "1"}, "seed: not a sweep key"),
        ({"env": "pusht"}, "env: expected distinct names"),
        ({"env": "rust-pusht", "seeds": "0-x"}, "seeds"),
        ({"env": "rust-pusht", "seeds": "1,1"}, "seeds: expected distinct"),
        ({"env": "rust-pusht", "epochs": "0"}, "epochs"),
        ({"env": "rust-pusht", "lam": "auto,auto"}, "lam"),
        ({"seeds": "1"}, "env: a sweep needs"),
    ):
        with pytest.raises(ValueError, match=match):
            parse_spec(bad)


def test_the_grid_expands_into_one_run_per_space_lam_and_seed(tmp_path):
    spec = parse_spec({**SPEC, "spaces": "P,T2", "lam": "auto,5", "eval-seed": "1000,7"}, env_names=TOY)
    runs = sweep.expand(spec, tmp_path / "data", tasks={"toy-reach": ReachTask()}, bases={"mlp": tiny_base()})
    names = [r.name for r in runs]
    assert len(names) == len(set(names)) == (1 + 2) * 2 * 2  # (P, T2 at two λ) x seeds x eval seeds
    assert (
        "toy-reach-mlp-T2-lamauto-seed1-demo0-eval7" in names and "toy-reach-mlp-T2-lam5-seed0-demo0-eval1000" in names
    )
    for r in runs:
        assert len(r.config.spaces) == len(r.config.seeds) == len(r.config.lams) == 1
        assert r.config.train.epochs == 2 and r.config.eval_id == 3 and r.config.workers == 1
    # λ auto is resolved with the demonstrations, collected once; a given λ equal to it runs once.
    runs = sweep.prepare(runs, tasks={"toy-reach": ReachTask()}, log=lambda *_: None)
    auto = {cfg.auto_lam for r, cfg in runs if r.lam == "auto"}
    assert len(auto) == 1 and None not in auto
    assert len(list((tmp_path / "data").glob("*.mcap"))) == 1
    same = parse_spec({**SPEC, "spaces": "T2", "lam": f"auto,{auto.pop():g}"}, env_names=TOY)
    again = sweep.prepare(
        sweep.expand(same, tmp_path / "data", tasks={"toy-reach": ReachTask()}, bases={"mlp": tiny_base()}),
        tasks={"toy-reach": ReachTask()},
        log=lambda *_: None,
    )
    assert [r.name for r, _ in again] == [f"toy-reach-mlp-T2-lamauto-seed{k}-demo0-eval1000" for k in (0, 1)]


def test_pst_sweep_list_prints_the_grid(tmp_path, capsys):
    argv = ["sweep", "--env", "rust-pusht", "--seeds", "0-7", "--lam", "auto,50", "--out", str(tmp_path / "s")]
    assert main([*argv, "--list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[-1] == f"{8 * 4} runs"  # P, T1, T2 at two λ; 8 seeds
    assert "rust-pusht-mlp-T2-lam50-seed7-demo0-eval1000" in out
    assert not (tmp_path / "s").exists()
    assert main(["sweep", "--env", "rust-pusht", "--seeds", "0-x", "--out", str(tmp_path / "s")]) == 2


# --- running it -----------------------------------------------------------------------------


def test_a_sweep_writes_one_run_directory_per_run_and_an_index(pool_sweep):
    out, outcome = pool_sweep
    assert sorted(outcome.done) == sorted(_names("toy-reach") + _names("toy-flaky")) and not outcome.skipped
    records = _records(out)
    assert sorted(records) == sorted(outcome.done)
    for name, episodes in records.items():
        assert len(episodes) == 3 + 4 and {e["seed"] for e in episodes} == {int(name.split("seed")[1][0])}
    index = json.loads((out / "sweep.json").read_text())
    assert index["spec"]["env"] == list(TOY) and len(index["invocations"]) == 1
    assert index["invocations"][0]["backend"].startswith("process pool: 2 run(s) at once")
    for name in outcome.done:
        entry = index["runs"][name]
        assert entry["state"] == "done" and entry["git"] and entry["versions"]["torch"]
        assert entry["config"]["seeds"] == [entry["seed"]] and entry["config"]["spaces"] == [entry["space"]]
    # One dataset per task, shared by its runs; the report of the whole sweep with the claims.
    assert sorted(p.name for p in (out / "data").iterdir()) == [f"{env}-8-0.mcap" for env in sorted(TOY)]
    report = (out / "report.md").read_text()
    assert "## The paper's claims" in report and "![statistics](statistics.png)" in report


def test_a_failed_run_is_tried_once_more_then_reported_while_the_others_go_on(pool_sweep, capsys):
    out, outcome = pool_sweep
    index = json.loads((out / "sweep.json").read_text())["runs"]
    # The flaky run failed once and was tried again; the broken ones failed twice; the others went on.
    assert sorted(e["attempts"] for n, e in index.items() if n.startswith("toy-flaky")) == [1, 1, 1, 2]
    retried = [e for n, e in index.items() if n.startswith("toy-flaky") and e["attempts"] == 2]
    assert retried[0]["failed_attempts"] == ["RuntimeError: flaky evaluation (first attempt)"]
    assert retried[0]["state"] == "done"
    assert sorted(outcome.failed) == _names("toy-broken")
    for name in outcome.failed:
        assert index[name]["attempts"] == 2 and index[name]["state"] == "failed"
        error = json.loads((out / "runs" / name / "error.json").read_text())
        assert error["error"] == "RuntimeError: broken evaluation" and "make_batch_env" in error["traceback"]
    # --status lists them with their error.
    assert main(["sweep", "--status", str(out)]) == 0
    text = capsys.readouterr().out
    assert "12 runs: 8 done, 0 running, 0 interrupted, 4 failed, 0 pending" in text
    assert f"failed      {outcome.failed[0]}: RuntimeError: broken evaluation" in text


def test_status_tells_running_interrupted_and_pending_runs(tmp_path):
    out = tmp_path / "sweep"
    names = ["a", "b", "c", "d", "e", "f"]
    write_json_atomic(out / "sweep.json", {"format": 1, "invocations": [], "runs": {n: {} for n in names}})
    write_json_atomic(out / "runs" / "a" / "results.json", {"config": {}, "evaluation": "not simulated"})
    write_json_atomic(out / "runs" / "f" / "results.json", {})  # damaged: run again
    write_json_atomic(out / "runs" / "b" / "running.json", {"pid": os.getpid(), "host": os.uname().nodename})
    write_json_atomic(out / "runs" / "c" / "running.json", {"pid": 2**22 + 12345, "host": os.uname().nodename})
    write_json_atomic(out / "runs" / "d" / "error.json", {"error": "RuntimeError: x"})
    states = sweep_status(out)
    assert states == {"done": ["a"], "running": ["b"], "interrupted": ["c", "f"], "failed": ["d"], "pending": ["e"]}
    with pytest.raises(ValueError, match="holds no sweep"):
        sweep_status(tmp_path)


def test_pst_report_over_a_sweep(pool_sweep, tmp_path, capsys):
    runs = pool_sweep[0] / "runs"
    out = tmp_path / "report"
    assert main(["report", str(runs), "--out", str(out)]) == 0
    assert "report.md" in capsys.readouterr().out
    by_set = json.loads((out / "claims.json").read_text())
    assert list(by_set) == ["paper", "pst"]
    claims = {c["key"]: c for c in by_set["pst"]["claims"]}
    # P and T2 ran (two seeds each) on two tasks; T1 and the DP did not: measured where there
    # are runs, never guessed.
    assert claims["t2-vs-t1"]["verdict"] == "not measured" and claims["dp-vs-mlp"]["verdict"] == "not measured"
    comparisons = claims["t2-vs-p"]["comparisons"]
    assert sorted(c["where"] for c in comparisons) == ["toy-flaky · MLP", "toy-reach · MLP"]
    for c in comparisons:
        # The toy tasks are no tasks of pst's, so no δ: the interval's own verdict only.
        assert len(c["a"]) == len(c["b"]) == 2 and c["strict_verdict"] != "not measured"
        assert c["margin"] is None and c["verdict"] == "not measured"
        assert c["ci"][0] <= c["diff"] <= c["ci"][1]
    for name in ("statistics.png", "toy-reach-mlp-default-2ep-demo0-eval1000-binned.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    # The toy tasks are no tasks of pst's: no heat maps (the sweep's own report, given them, has them).
    assert not list(out.glob("*heatmaps.png")) and list(pool_sweep[0].glob("toy-reach-*heatmaps.png"))
    # Several directories need --out.
    assert main(["report", str(runs), str(tmp_path)]) == 2
    # The same run given twice (a grid and an ablation both holding P, say) counts once, and says so.
    name = _names("toy-reach")[0]
    copy = tmp_path / "copy" / "results.json"
    copy.parent.mkdir()
    shutil.copy(runs / name / "results.json", copy)
    (reach,) = [e for e in load_experiments([runs, copy]) if e.env == "toy-reach"]
    assert reach.n_runs == 4 and len(reach.records) == 4 * 7
    assert reach.duplicates == (f"{copy}: P seed 0 (as in {runs / name / 'results.json'})",)


def test_a_rerun_skips_finished_runs(pool_sweep, monkeypatch):
    out = pool_sweep[0]

    def fail(*a, **k):
        raise AssertionError("a finished run was started again")

    monkeypatch.setattr(sweep, "_run_one", fail)
    outcome = _sweep(out, {"toy-reach": ReachTask()}, spec=SPEC, workers=2, report=False)
    assert not outcome.done and not outcome.failed and sorted(outcome.skipped) == _names("toy-reach")
    assert len(json.loads((out / "sweep.json").read_text())["invocations"]) == 2
    # A sweep still running in the directory (its lock held by a live process) is not joined;
    # a lock left by a dead one is taken over.
    lock = {"pid": os.getpid(), "host": socket.gethostname()}
    write_json_atomic(out / "sweep.lock", lock)
    with pytest.raises(ValueError, match="is running in"):
        _sweep(out, {"toy-reach": ReachTask()}, spec=SPEC, report=False)
    write_json_atomic(out / "sweep.lock", {**lock, "pid": 2**22 + 12345})
    assert len(_sweep(out, {"toy-reach": ReachTask()}, spec=SPEC, report=False).skipped) == 4
    assert not (out / "sweep.lock").exists()
    # A changed flag is refused before any work, for the whole sweep.
    with pytest.raises(ValueError, match="differs in"):
        _sweep(out, {"toy-reach": ReachTask()}, spec={**SPEC, "epochs": "3"}, workers=2)


def test_a_published_sweep_holds_only_run_files_and_resumes_elsewhere(pool_sweep, monkeypatch, tmp_path):
    """scripts/publish_sweep.py: docs/runs gets sweep.json and each finished run's results.json
    and run_config.json, with the same records; copied back to a new --out, the same sweep skips
    every run."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
    try:
        from publish_sweep import RUN_FILES, publish
    finally:
        sys.path.pop(0)
    out = pool_sweep[0]
    committed = tmp_path / "docs-runs" / "block"
    finished = sorted(p.parent.name for p in out.glob("runs/*/results.json"))
    assert set(_names("toy-reach")) < set(finished) < {p.name for p in out.glob("runs/*")}  # one run failed
    assert publish(out, committed) == finished
    files = {p.relative_to(committed).as_posix() for p in committed.rglob("*") if p.is_file()}
    assert files == {"sweep.json"} | {f"runs/{n}/{f}" for n in finished for f in RUN_FILES}
    assert _records(committed) == _records(out)
    elsewhere = tmp_path / "elsewhere"
    publish(committed, elsewhere)

    def fail(*a, **k):
        raise AssertionError("a finished run was started again")

    monkeypatch.setattr(sweep, "_run_one", fail)
    assert sorted(_sweep(elsewhere, {"toy-reach": ReachTask()}, spec=SPEC, report=False).skipped) == _names("toy-reach")
    with pytest.raises(SystemExit, match="src: .* holds no sweep.json"):
        publish(tmp_path / "nothing", tmp_path / "dest")


# --- Ray ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    # The toy tasks live in test modules, which Ray's workers cannot import: send them by value.
    for module in ("tests.run.test_job", __name__):
        ray.cloudpickle.register_pickle_by_value(sys.modules[module])
    # Ray's workers run at nice 15 by default; beside other work they would hardly run.
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, _system_config={"worker_niceness": 0})
    yield ray
    ray.shutdown()


def test_ray_writes_the_same_records_as_the_process_pool(local_ray, pool_sweep, tmp_path):
    out = tmp_path / "sweep"
    outcome = _sweep(out, _tasks(tmp_path), ray="auto", report=False)
    assert sorted(outcome.done) == sorted(pool_sweep[1].done)
    assert sorted(outcome.failed) == sorted(pool_sweep[1].failed)
    mine, pool = _records(out), _records(pool_sweep[0])
    assert mine.keys() == pool.keys()
    for name in mine:
        assert mine[name] == pool[name], name
    index = json.loads((out / "sweep.json").read_text())
    assert index["invocations"][0]["backend"] == "Ray (auto): each run asks for 1 CPU(s)"
    assert all(index["runs"][name]["attempts"] == 2 for name in outcome.failed)


def test_a_damaged_results_file_is_named_kept_aside_and_its_run_run_again(tmp_path):
    out = tmp_path / "sweep"
    one = {**SPEC, "spaces": "P", "seeds": "0,"}
    (name,) = _sweep(out, {"toy-reach": ReachTask()}, spec=one, report=False).done
    results = out / "runs" / name / "results.json"
    good = json.loads(results.read_text())
    results.write_text('{"config": {"env": "toy-re')
    assert sweep_status(out)["interrupted"] == [name]
    lines: list[str] = []
    outcome = run_sweep(
        parse_spec(one, env_names=TOY), out, tasks={"toy-reach": ReachTask()}, bases={"mlp": tiny_base()},
        device="cpu", log=lines.append, progress=False, report=False,
    )  # fmt: skip
    assert outcome.done == (name,) and not outcome.skipped
    assert any(f"{results}: damaged run results" in line for line in lines)
    assert (results.parent / "results.json.damaged").read_text() == '{"config": {"env": "toy-re'
    assert json.loads(results.read_text())["episodes"] == good["episodes"]
    assert sweep_status(out)["done"] == [name]
