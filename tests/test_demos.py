"""Cached demonstrations are reused only while they match the task that asks for them."""

from __future__ import annotations

import pytest
from pst.data.demos import collect_demos, load_demos
from pst.tasks import get_task


def test_cache_round_trip_and_refusals(tmp_path, monkeypatch):
    task = get_task("rust-pusht")
    path = tmp_path / "demos.mcap"
    episodes = collect_demos(task, 2, 7, path)
    again = load_demos(task, 2, 7, path)
    assert [len(e) for e in again] == [len(e) for e in episodes]

    with pytest.raises(ValueError, match="holds \\(task, demos, seed\\)"):
        load_demos(task, 3, 7, path)
    with pytest.raises(ValueError, match="holds \\(task, demos, seed\\)"):
        load_demos(task, 2, 8, path)
    # A dataset recorded before the task changed (say, another horizon) must not be reused silently.
    original = task.params()
    monkeypatch.setattr(type(task), "params", lambda self: {**original, "horizon": -1})
    with pytest.raises(ValueError, match="other task parameters"):
        load_demos(task, 2, 7, path)


def test_collect_needs_at_least_one(tmp_path):
    with pytest.raises(ValueError, match="n: expected at least 1"):
        collect_demos(get_task("rust-pusht"), 0, 0, tmp_path / "x.mcap")
