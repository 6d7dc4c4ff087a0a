"""A sweep directory's bookkeeping: the index sweep.json, the lock of a running invocation, and
each run's state read from its directory (`pst sweep --status`). The layout is in
`pst.run.sweep`'s docstring."""

from __future__ import annotations

import contextlib
import json
import os
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pst.fileio import read_json, write_json_atomic

INDEX = "sweep.json"
RUNNING = "running.json"
ERROR = "error.json"
LOCK = "sweep.lock"
RESULTS = "results.json"


def read_index(out: Path) -> dict[str, Any]:
    """The sweep index of `out` (sweep.json), an empty one where there is none yet."""
    path = out / INDEX
    if not path.exists():
        return {"format": 1, "invocations": [], "runs": {}}
    return read_json(path, "sweep index", expect=dict, hint=f"delete it, or use another --out than {out}")


@contextlib.contextmanager
def lock(out: Path) -> Iterator[None]:
    """Hold `out/sweep.lock` while a sweep runs there: two sweeps in one directory would run the
    same runs at once. A lock left by a process no longer alive on this host is taken over."""
    path = out / LOCK
    if path.exists():
        try:
            holder = json.loads(path.read_text())
        except (OSError, ValueError):
            holder = {}
        if holder.get("host") != socket.gethostname() or _alive(int(holder.get("pid", -1))):
            raise ValueError(
                f"out: a sweep (pid {holder.get('pid')} on {holder.get('host')}) is running in {out}; wait for it "
                f"(pst sweep --status {out}), or delete {path} if it is gone"
            )
    write_json_atomic(path, {"pid": os.getpid(), "host": socket.gethostname()})
    try:
        yield
    finally:
        path.unlink(missing_ok=True)


def damaged_results(run_dir: Path) -> str | None:
    """Why `run_dir`'s results.json cannot be reported (not JSON, no config or episodes: a run
    killed while writing it before writes were atomic, or a file edited by hand), naming the
    file; None where it is sound or absent."""
    from pst.eval.experiments import check_results

    path = run_dir / RESULTS
    if not path.exists():
        return None
    try:
        check_results(str(path), read_json(path, "run results", expect=dict, hint="the sweep runs it again"))
    except ValueError as err:
        return str(err)
    return None


def mark_done(entry: dict[str, Any], run_dir: Path) -> None:
    """Record in the index `entry` that its run finished, with the versions its results.json holds."""
    results = json.loads((run_dir / RESULTS).read_text())
    entry.update(state="done", versions=results.get("versions"), git=results.get("versions", {}).get("git"))
    entry.pop("error", None)


def sweep_status(out: str | os.PathLike) -> dict[str, list[str]]:
    """Each run of the sweep in `out` by state, read from its directory: `done` (a sound
    results.json; a damaged one counts as `interrupted`, which a re-run runs again),
    `running` (running.json of a live worker, or of another host), `interrupted` (running.json of
    a worker no longer alive on this host), `failed` (error.json), `pending` (none of these)."""
    out = Path(out)
    if not (out / INDEX).exists():
        raise ValueError(f"out: {out} holds no sweep ({INDEX} not found)")
    index = read_index(out)
    states: dict[str, list[str]] = {s: [] for s in ("done", "running", "interrupted", "failed", "pending")}
    host = socket.gethostname()
    for name in index["runs"]:
        run_dir = out / "runs" / name
        if (run_dir / RESULTS).exists() and damaged_results(run_dir) is None:
            states["done"].append(name)
        elif (run_dir / RESULTS).exists():
            states["interrupted"].append(name)
        elif (run_dir / RUNNING).exists():
            try:
                marker = json.loads((run_dir / RUNNING).read_text())
            except (OSError, ValueError):
                marker = {}
            alive = marker.get("host") != host or _alive(int(marker.get("pid", -1)))
            states["running" if alive else "interrupted"].append(name)
        elif (run_dir / ERROR).exists():
            states["failed"].append(name)
        else:
            states["pending"].append(name)
    return states


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def status_text(out: str | os.PathLike) -> str:
    """`pst sweep --status`: the counts per state, then each run that is not done or pending,
    a failed one with its error."""
    out = Path(out)
    states = sweep_status(out)
    total = sum(len(v) for v in states.values())
    lines = [f"{out}: {total} runs: " + ", ".join(f"{len(v)} {k}" for k, v in states.items())]
    for state in ("running", "interrupted", "failed"):
        for name in states[state]:
            detail = ""
            if state == "failed":
                detail = ": " + json.loads((out / "runs" / name / ERROR).read_text()).get("error", "")
            lines.append(f"  {state:<11} {name}{detail}")
    if states["interrupted"] or states["failed"] or states["pending"]:
        lines.append("re-run the sweep's command to run what is not done (it resumes from the checkpoints)")
    return "\n".join(lines)
