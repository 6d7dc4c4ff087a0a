"""`pst teleop` never writes over a dataset it should keep, and never waits for a display it lacks.

Before (issue 11, defect 3), `pst teleop` without a display hung (pygame fell back to its offscreen
driver, where no input ever comes), and on SIGTERM wrote "kept 0 of 0" over the existing
dataset. A live session now refuses to start without a display; an existing `--out` is
kept unless `--force`; a session that kept nothing never writes over anything.

SDL's dummy driver appears here only to check the refusal, and as the stand-in window of
scripted sessions (whose events come from the test, not from a display).
"""

from __future__ import annotations

import os
import subprocess
import sys

import pygame
import pytest
from pst.cli import main
from pst.data.dataset import read_dataset
from pst.teleop import NoDisplayError, TeleopConfig, teleop

FAST = TeleopConfig(window=300, fps=0, seed=3)


@pytest.fixture(autouse=True)
def headless(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")


def _frames(*frames):
    it = iter(frames)
    return lambda: next(it, [pygame.event.Event(pygame.QUIT)])


def _one_kept_episode():
    move = pygame.event.Event(pygame.MOUSEMOTION, pos=(150, 150), rel=(0, 0), buttons=(0, 0, 0))
    space = pygame.event.Event(pygame.KEYDOWN, key=pygame.K_SPACE, mod=0, unicode="", scancode=0)
    keep = pygame.event.Event(pygame.KEYDOWN, key=pygame.K_k, mod=0, unicode="", scancode=0)
    return _frames([move], [], [space], [keep])


@pytest.fixture
def existing(tmp_path):
    path = tmp_path / "mine.mcap"
    teleop(path, FAST, events=_one_kept_episode())
    return path, path.read_bytes()


def test_a_live_session_without_a_display_is_refused_at_once(existing):
    path, before = existing
    with pytest.raises(NoDisplayError, match="needs a display.*'dummy'"):
        teleop(path.with_name("new.mcap"), FAST, force=True)
    assert not path.with_name("new.mcap").exists() and path.read_bytes() == before


def test_the_command_without_a_display_fails_in_one_line_instead_of_hanging(tmp_path):
    """No DISPLAY and no SDL_VIDEODRIVER, as on a server: pygame would fall back to offscreen."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER")}
    out = tmp_path / "new.mcap"
    child = subprocess.run(
        [sys.executable, "-m", "pst", "teleop", "--out", str(out)], env=env, capture_output=True, text=True, timeout=300
    )
    assert child.returncode == 1, child.stderr
    lines = child.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pst: error: teleop needs a display"), child.stderr
    assert not out.exists()


def test_an_existing_out_is_kept_unless_force(existing, monkeypatch, capsys):
    path, before = existing
    with pytest.raises(FileExistsError, match="force"):
        teleop(path, FAST, events=_one_kept_episode())
    assert main(["teleop", "--out", str(path), "--window", "300", "--fps", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err and str(path) in err and "--force" in err
    assert path.read_bytes() == before
    # With --force, a session that kept an episode replaces it.
    monkeypatch.setattr(pygame.event, "get", _one_kept_episode())
    monkeypatch.setattr(pygame.display, "get_driver", lambda: "x11")
    assert main(["teleop", "--out", str(path), "--window", "300", "--fps", "0", "--force"]) == 0
    assert path.read_bytes() != before and len(read_dataset(path).episodes) == 1


def test_a_session_that_kept_nothing_never_writes_over_a_dataset(existing, monkeypatch, capsys):
    path, before = existing
    # Closed at once (what SIGTERM does: SDL turns it into a QUIT event), even with --force.
    result = teleop(path, FAST, events=_frames(), force=True)
    assert (result.path, result.kept, result.finished) == (None, 0, 0)
    assert path.read_bytes() == before
    monkeypatch.setattr(pygame.event, "get", _frames())
    monkeypatch.setattr(pygame.display, "get_driver", lambda: "x11")
    assert main(["teleop", "--out", str(path), "--window", "300", "--fps", "0", "--force"]) == 0
    assert "left as it was" in capsys.readouterr().out
    assert path.read_bytes() == before and len(read_dataset(path).episodes) == 1
