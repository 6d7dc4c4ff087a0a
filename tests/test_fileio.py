"""`pst.fileio`: atomic files and folders. A write killed midway (`kill -9`) leaves a temporary
that the next write to the same target removes; a live writer's temporary is kept; everything
is synced before the rename; an error names the user's path, never the hidden temporary."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from pst.data.dataset import Layout, write_dataset
from pst.data.episode import Episode
from pst.fileio import atomic_folder, remove_stale_temps, write_atomic
from pst.transforms.observation import Observation


def _killed_mid_write(tmp_path: Path, code: str) -> None:
    """Run `code` in a child that prints `ready` once its temporary exists, then `kill -9` it."""
    child = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(code)],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.stdout.readline().strip() == "ready"
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait()
        child.stdout.close()


def _temps(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_a_killed_writes_temporary_file_is_removed_by_the_next_write(tmp_path):
    _killed_mid_write(
        tmp_path,
        """
        import time
        from pst.fileio import write_atomic
        def write(f):
            f.write(b"x" * 1000)
            f.flush()
            print("ready", flush=True)
            time.sleep(60)
        write_atomic("last.pt", write)
        """,
    )
    assert len(_temps(tmp_path)) == 1
    write_atomic(tmp_path / "last.pt", lambda f: f.write(b"new"))
    assert _temps(tmp_path) == [] and (tmp_path / "last.pt").read_bytes() == b"new"


def test_a_killed_exports_temporary_folder_is_removed_by_the_next_export(tmp_path):
    _killed_mid_write(
        tmp_path,
        """
        import time
        from pst.fileio import atomic_folder
        with atomic_folder("lerobot") as tmp:
            (tmp / "meta").mkdir()
            (tmp / "meta/info.json").write_text("{}")
            print("ready", flush=True)
            time.sleep(60)
        """,
    )
    assert len(_temps(tmp_path)) == 1 and not (tmp_path / "lerobot").exists()
    with atomic_folder(tmp_path / "lerobot") as tmp:
        (tmp / "a").write_text("a")
    assert _temps(tmp_path) == [] and (tmp_path / "lerobot/a").read_text() == "a"


def test_a_live_writers_temporary_and_other_targets_temporaries_are_kept(tmp_path):
    live = tmp_path / f".last.pt.{os.getppid()}.0123abcd.tmp"
    other = tmp_path / ".prev.pt.999999999.0123abcd.tmp"
    for path in (live, other):
        path.write_bytes(b"x")
    assert remove_stale_temps(tmp_path / "last.pt") == []
    assert live.exists() and other.exists()


def test_an_older_exports_leftover_folder_is_removed_too(tmp_path):
    # Before the random suffix, an export's temporary folder was `.NAME.PID.tmp`.
    old = tmp_path / ".lr.999999999.tmp"
    (old / "meta").mkdir(parents=True)
    assert remove_stale_temps(tmp_path / "lr") == [old] and not old.exists()


def _synced_and_renamed(monkeypatch) -> list[tuple[str, str]]:
    """Record each fsync (by the path of its descriptor) and each rename, in order."""
    events: list[tuple[str, str]] = []
    fsync, replace = os.fsync, os.replace

    def recording_fsync(fd):
        events.append(("fsync", os.readlink(f"/proc/self/fd/{fd}")))
        fsync(fd)

    def recording_replace(src, dst):
        events.append(("replace", str(src)))
        replace(src, dst)

    monkeypatch.setattr(os, "fsync", recording_fsync)
    monkeypatch.setattr(os, "replace", recording_replace)
    return events


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc to name a descriptor")
def test_an_export_syncs_every_file_and_folder_before_the_rename(tmp_path, monkeypatch):
    from pst.data.lerobot import export_lerobot

    layout = Layout(pose="SE2", entities=(), targets=(), extras=(), actions=("x", "y", "theta"), init=(), dt=0.1)
    episode = Episode(
        Observation(np.zeros((3, 3)), np.zeros((3, 0, 3)), np.zeros((3, 0, 2)), np.zeros((3, 0))),
        np.zeros((3, 3)),
        np.zeros(3),
        np.zeros(0),
        False,
        {},
    )
    write_dataset(tmp_path / "d.mcap", [episode], layout=layout, task="t", params={}, seed=None, source="test")
    events = _synced_and_renamed(monkeypatch)
    export_lerobot(tmp_path / "d.mcap", tmp_path / "lr")
    (renamed,) = [i for i, (kind, path) in enumerate(events) if kind == "replace" and "/.lr." in path]
    synced = {path for kind, path in events[:renamed] if kind == "fsync"}
    tmp = Path(events[renamed][1])
    written = {str(p) for p in tmp.parent.joinpath("lr").rglob("*")}
    assert {str(tmp.parent / "lr" / Path(p).relative_to(tmp)) for p in synced if p.startswith(str(tmp))} >= written
    assert ("fsync", str(tmp_path)) in events[renamed:]


def test_a_failure_inside_an_export_names_the_users_folder_not_the_temporary(tmp_path):
    with pytest.raises(OSError) as err, atomic_folder(tmp_path / "lr") as tmp:
        (tmp / "missing" / "info.json").write_text("{}")
    assert err.value.filename == str(tmp_path / "lr/missing/info.json")
    assert _temps(tmp_path) == [] and not (tmp_path / "lr").exists()


def test_a_full_disk_during_a_write_names_the_target(tmp_path):
    def write(f):
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError) as err:
        write_atomic(tmp_path / "d.mcap", write)
    assert err.value.filename == str(tmp_path / "d.mcap") and err.value.errno == 28
    assert _temps(tmp_path) == []
