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

from pst.fileio import process_alive, read_json, write_json_atomic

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
    index: dict[str, Any] = read_json(
        path, "sweep index", expect=dict, hint=f"delete it, or use another --out than {out}"
    )
    return index


def _process_of(path: Path) -> tuple[str, int] | None:
    """`(host, pid)` of the process a lock or running.json names; None where the file is
    damaged (a JSON that is not `{"pid": int, "host": str, ...}`) or gone."""
    try:
        marker = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(marker, dict):
        return None
    pid, host = marker.get("pid"), marker.get("host")
    if isinstance(pid, bool) or not isinstance(pid, int) or not isinstance(host, str):
        return None
    return host, pid


def _running_here(marker: Path) -> bool | None:
    """Whether the process `marker` names is alive: None where it ran on another host (this
    one cannot tell), False where the marker is damaged (no live process can be read from it)."""
    holder = _process_of(marker)
    if holder is None:
        return False
    if holder[0] != socket.gethostname():
        return None
    return process_alive(holder[1])


def live_workers(out: Path) -> list[str]:
    """The runs of the sweep in `out` whose running.json names a live process on this host: a
    worker still training, perhaps orphaned by a sweep killed with `kill -9`."""
    return sorted(m.parent.name for m in (out / "runs").glob(f"*/{RUNNING}") if _running_here(m))


@contextlib.contextmanager
def lock(out: Path) -> Iterator[None]:
    """Hold `out/sweep.lock` while a sweep runs there: two sweeps in one directory would run the
    same runs at once. A lock is taken over only when its holders are gone: the process that
    wrote it is dead on this host (or the lock is damaged), and no run of the sweep is still in a
    live worker of this host."""
    path = out / LOCK
    # Written whole beside it, then hard-linked into place: the link fails if a lock exists, so
    # of two sweeps starting at once one gets it, and no reader sees a half-written lock.
    mine = write_json_atomic(out / f".{LOCK}.{os.getpid()}", {"pid": os.getpid(), "host": socket.gethostname()})
    try:
        for _ in range(2):
            try:
                os.link(mine, path)
                break
            except FileExistsError:
                _refuse_unless_stale(out, path)
                path.unlink(missing_ok=True)
        else:
            raise ValueError(
                f"out: another sweep took {path} at the same moment; wait for it (pst sweep --status {out})"
            )
    finally:
        mine.unlink()
    try:
        yield
    finally:
        path.unlink(missing_ok=True)


def _refuse_unless_stale(out: Path, path: Path) -> None:
    holder = _process_of(path)
    if holder is not None and (holder[0] != socket.gethostname() or process_alive(holder[1])):
        raise ValueError(
            f"out: a sweep (pid {holder[1]} on {holder[0]}) is running in {out}; wait for it "
            f"(pst sweep --status {out}), or delete {path} if it is gone"
        )
    workers = live_workers(out)
    if workers:
        raise ValueError(
            f"out: the sweep that held {path} is gone, but {len(workers)} of its runs are still running in "
            f"live workers ({', '.join(workers)}: the pids in their {RUNNING}); wait for them to end, or stop them"
        )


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
    """Record in the index `entry` that its run finished, with the versions its results.json holds
    and the commit(s) its trainings were made with."""
    from pst.eval.report import trained_commits

    results = json.loads((run_dir / RESULTS).read_text())
    entry.update(state="done", versions=results.get("versions"), git=trained_commits(results))
    entry.pop("error", None)


def sweep_status(out: str | os.PathLike) -> dict[str, list[str]]:
    """Each run of the sweep in `out` by state, read from its directory: `done` (a sound
    results.json; a damaged one counts as `interrupted`, which a re-run runs again),
    `running` (running.json of a live worker, or of another host), `interrupted` (running.json of
    a worker no longer alive on this host, or a damaged one), `failed` (error.json), `pending`
    (none of these)."""
    out = Path(out)
    if not (out / INDEX).exists():
        raise ValueError(f"out: {out} holds no sweep ({INDEX} not found)")
    index = read_index(out)
    states: dict[str, list[str]] = {s: [] for s in ("done", "running", "interrupted", "failed", "pending")}
    for name in index["runs"]:
        run_dir = out / "runs" / name
        if (run_dir / RESULTS).exists() and damaged_results(run_dir) is None:
            states["done"].append(name)
        elif (run_dir / RESULTS).exists():
            states["interrupted"].append(name)
        elif (run_dir / RUNNING).exists():
            # Another host's worker is taken to run: this host cannot tell.
            alive = _running_here(run_dir / RUNNING) is not False
            states["running" if alive else "interrupted"].append(name)
        elif (run_dir / ERROR).exists():
            states["failed"].append(name)
        else:
            states["pending"].append(name)
    return states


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
                try:
                    error = json.loads((out / "runs" / name / ERROR).read_text())["error"]
                except (OSError, ValueError, TypeError, KeyError):
                    error = f"(its {ERROR} is damaged)"
                detail = f": {error}"
            lines.append(f"  {state:<11} {name}{detail}")
    if states["interrupted"] or states["failed"] or states["pending"]:
        lines.append("re-run the sweep's command to run what is not done (it resumes from the checkpoints)")
    return "\n".join(lines)
