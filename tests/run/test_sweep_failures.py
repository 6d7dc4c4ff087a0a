"""A sweep's failures stay where they happen. One `kill -9` of a worker logged a failed attempt
on every run of the pool, a second made them all "FAILED twice: BrokenProcessPool", and
`--status` then disagreed with sweep.json; `kill -9` of the sweep orphaned its workers, and a
re-run took the lock while they lived. A lock holding `[]`, a garbled running.json, a garbled
or empty results.json, `--seeds 0-100000000` and a seed of 2**64 were unexpected errors, a run
shown running forever, a damaged run counted finished, minutes of work or a MemoryError."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from pst.cli import main
from pst.cli.sweep import parse_spec
from pst.fileio import process_alive, write_json_atomic
from pst.run.index import lock, sweep_status
from pst.run.sweep import run_sweep

from tests.run.test_job import ReachTask, tiny_base

HOST = socket.gethostname()


class KillerTask(ReachTask):
    """Its evaluation kills its own worker (SIGKILL, as the OOM killer does), every time."""

    name = "toy-killer"

    def make_batch_env(self, inits):
        os.kill(os.getpid(), signal.SIGKILL)


class KillOnceTask(ReachTask):
    """Its evaluation kills its worker the first time in the sweep (a marker file remembers)."""

    name = "toy-kill-once"

    def __init__(self, markers: str):
        self.markers = markers

    def make_batch_env(self, inits):
        marker = Path(self.markers) / "killed-once"
        if not marker.exists():
            marker.touch()
            os.kill(os.getpid(), signal.SIGKILL)
        return super().make_batch_env(inits)


ENVS = ("toy-kill-once", "toy-killer", "toy-reach")
SPEC = {"env": ",".join(ENVS), "spaces": "P", "seeds": "1", "epochs": "2", "eval-id": "3", "eval-ood": "4"}
"""Three runs on two workers, toy-reach's last: it waits in the pool's queue when the first
worker dies, so the old pool failed it too."""
ONE = {"env": "toy-reach", "spaces": "P", "seeds": "1", "epochs": "1", "eval-id": "2", "eval-ood": "2"}


def _sweep(out: Path, spec: dict = ONE, tasks: dict | None = None, **kw):
    kw.setdefault("log", lambda *_: None)
    return run_sweep(
        parse_spec(spec, env_names=ENVS),
        out,
        tasks=tasks or {"toy-reach": ReachTask()},
        bases={"mlp": tiny_base()},
        device="cpu",
        progress=False,
        report=False,
        **kw,
    )


@pytest.fixture(scope="module")
def killed_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("killed") / "sweep"
    tasks = {"toy-reach": ReachTask(), "toy-kill-once": KillOnceTask(str(out.parent)), "toy-killer": KillerTask()}
    outcome = _sweep(out, SPEC, tasks, workers=2)
    return out, outcome, json.loads((out / "sweep.json").read_text())["runs"]


def test_a_dead_worker_is_charged_to_its_own_run_only(killed_sweep):
    out, outcome, index = killed_sweep
    once, killer, reach = (index[f"{env}-mlp-P-seed0-demo0-eval1000"] for env in ENVS)
    assert reach["state"] == "done" and reach["attempts"] == 1 and "failed_attempts" not in reach, reach
    assert once["state"] == "done" and once["attempts"] == 2
    (why,) = once["failed_attempts"]
    assert why.startswith("WorkerDied: its worker (pid ") and "killed by SIGKILL" in why
    assert outcome.failed == ("toy-killer-mlp-P-seed0-demo0-eval1000",)
    assert killer["state"] == "failed" and killer["attempts"] == 2
    assert killer["error"].startswith("WorkerDied: ") and "killed by SIGKILL" in killer["error"]


def test_status_agrees_with_the_index_after_dead_workers(killed_sweep, capsys):
    out, _, index = killed_sweep
    states = sweep_status(out)
    assert sorted(states["failed"]) == sorted(n for n, e in index.items() if e["state"] == "failed")
    assert sorted(states["done"]) == sorted(n for n, e in index.items() if e["state"] == "done")
    assert not states["running"] and not states["interrupted"] and not states["pending"]


def test_workers_die_with_their_killed_parent(tmp_path):
    # The parent runs a pool whose two tasks write their worker's pid and then sleep.
    script = textwrap.dedent(
        f"""
        import sys, time
        sys.path.insert(0, {str(Path(__file__).resolve().parents[2])!r})
        from pst.run.pool import ProcessPool
        from tests.run.test_sweep_failures import say_pid_and_sleep
        pool = ProcessPool(2, 1)
        futures = [pool.submit(say_pid_and_sleep, {str(tmp_path)!r}, i) for i in range(2)]
        time.sleep(600)
        """
    )
    parent = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 120
        while len(list(tmp_path.glob("pid-*"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        pids = [int(p.read_text()) for p in tmp_path.glob("pid-*")]
        assert len(pids) == 2 and all(process_alive(p) for p in pids)
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.wait()
    deadline = time.monotonic() + 30
    while any(process_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(process_alive(p) for p in pids)


def test_an_interrupt_stops_the_running_task_and_starts_no_other(tmp_path):
    """Ctrl-C in the parent: the task running is stopped, not waited for, and the next one held
    never starts (a worker survives its task's KeyboardInterrupt and would run it to the end)."""
    from pst.run.pool import ProcessPool

    with pytest.raises(KeyboardInterrupt):
        with ProcessPool(1, 1) as pool:
            for i in range(2):
                pool.submit(say_pid_and_sleep, str(tmp_path), i)
            deadline = time.monotonic() + 120
            while not (tmp_path / "pid-0").exists() and time.monotonic() < deadline:
                time.sleep(0.1)
            interrupted = time.monotonic()
            raise KeyboardInterrupt
    assert time.monotonic() - interrupted < 15
    assert not process_alive(int((tmp_path / "pid-0").read_text()))
    time.sleep(2)
    assert not (tmp_path / "pid-1").exists()


def say_pid_and_sleep(folder: str, i: int) -> None:
    Path(folder, f"pid-{i}").write_text(str(os.getpid()))
    time.sleep(600)


def _sweep_dir(tmp_path: Path) -> Path:
    out = tmp_path / "sweep"
    write_json_atomic(out / "sweep.json", {"format": 1, "invocations": [], "runs": {"a": {}, "b": {}}})
    return out


def _holder(out: Path) -> int:
    return json.loads((out / "sweep.lock").read_text())["pid"]


def test_a_stale_lock_is_taken_only_when_its_workers_are_gone(tmp_path):
    out = _sweep_dir(tmp_path)
    dead = 2**22 + 12345
    write_json_atomic(out / "sweep.lock", {"pid": dead, "host": HOST})
    # A worker of the dead sweep still trains run a.
    worker = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    try:
        write_json_atomic(out / "runs/a/running.json", {"pid": worker.pid, "host": HOST})
        with pytest.raises(ValueError, match=r"are still running in live workers \(a: the pids"):
            with lock(out):
                pass
        assert _holder(out) == dead
    finally:
        worker.kill()
        worker.wait()
    with lock(out):
        assert _holder(out) == os.getpid()
    assert not (out / "sweep.lock").exists()


@pytest.mark.parametrize("content", ["[]", "{garbled", "", '{"pid": "12", "host": 3}'])
def test_a_damaged_lock_is_taken_over(tmp_path, content):
    out = _sweep_dir(tmp_path)
    (out / "sweep.lock").write_text(content)
    with lock(out):
        assert _holder(out) == os.getpid()


@pytest.mark.parametrize("content", ["[]", "{garbled", '{"pid": "x", "host": null}'])
def test_a_damaged_running_json_is_an_interrupted_run(tmp_path, capsys, content):
    out = _sweep_dir(tmp_path)
    (out / "runs/a").mkdir(parents=True)
    (out / "runs/a/running.json").write_text(content)
    assert sweep_status(out)["interrupted"] == ["a"]
    assert main(["sweep", "--status", str(out)]) == 0
    assert "1 interrupted" in capsys.readouterr().out


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("finished") / "sweep"
    (name,) = _sweep(out).done
    return out, name


@pytest.mark.parametrize("content", ["{garbled", "{}", "[]"])
def test_a_damaged_results_json_is_named_and_the_run_runs_again(tmp_path, finished_sweep, content):
    out = tmp_path / "sweep"
    shutil.copytree(finished_sweep[0], out)
    name = finished_sweep[1]
    results = out / "runs" / name / "results.json"
    want = json.loads(results.read_text())["episodes"]
    results.write_text(content)
    assert sweep_status(out)["interrupted"] == [name]
    lines: list[str] = []
    outcome = _sweep(out, log=lines.append)
    assert outcome.done == (name,) and not outcome.skipped
    assert any(f"sweep: {results}: damaged" in line for line in lines), lines
    assert json.loads(results.read_text())["episodes"] == want
    assert (results.parent / "results.json.damaged").read_text() == content


@pytest.mark.parametrize(
    "flag, value, message",
    [
        ("--seeds", "0-100000000", "at most 10000 values"),
        ("--seeds", str(2**64), "a seed count in"),
        # NumPy's global generator, which a training seed seeds, takes no more than 2**32 - 1.
        ("--seeds", f"0,{2**32}", r"integers in \[0, 2\*\*32\)"),
        ("--demo-seed", str(2**32), r"integers in \[0, 2\*\*32\)"),
        ("--eval-seed", str(2**63), r"integers in \[0, 2\*\*32\)"),
        ("--eval-seed", "0-100000000", "at most 10000 values"),
    ],
)
def test_seed_bounds_are_checked_before_anything_runs(tmp_path, capsys, flag, value, message):
    assert main(["sweep", "--env", "rust-pusht", flag, value, "--list", "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    key = flag.lstrip("-").replace("-", "_")
    assert err.startswith(f"pst: error: {key}: ") and re.search(message, err), err
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize(
    "kwargs, message",
    [({"seeds": (0, 2**32)}, "seeds"), ({"demo_seed": 2**32}, "demo_seed"), ({"eval_seed": -1}, "eval_seed")],
)
def test_make_run_config_refuses_seeds_numpy_cannot_take(kwargs, message):
    from pst.run.config import make_run_config

    with pytest.raises(ValueError, match=rf"^{message}: expected .*integers? in \[0, 2\*\*32\)"):
        make_run_config("rust-pusht", **kwargs)
