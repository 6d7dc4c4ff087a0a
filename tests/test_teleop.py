"""Teleoperation driven headlessly: SDL's dummy video driver and scripted pygame events."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np
import pygame
import pytest
from pst.cli import main
from pst.data.dataset import read_dataset
from pst.tasks.pusht import window_to_world
from pst.teleop import TeleopConfig, teleop

WINDOW = 300  # screen px: 5 world px per screen px
FAST = TeleopConfig(window=WINDOW, fps=0, seed=3)


@pytest.fixture(autouse=True)
def headless(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")


def move(x: float, y: float) -> pygame.event.Event:
    return pygame.event.Event(pygame.MOUSEMOTION, pos=(x, y), rel=(0, 0), buttons=(0, 0, 0))


def key(k: int) -> pygame.event.Event:
    return pygame.event.Event(pygame.KEYDOWN, key=k, mod=0, unicode="", scancode=0)


def script(*frames: list[pygame.event.Event]):
    """An event source replaying `frames` (one list per frame), then closing the window."""
    it: Iterator[list[pygame.event.Event]] = iter(frames)
    return lambda: next(it, [pygame.event.Event(pygame.QUIT)])


def test_window_to_world_scales_the_whole_world():
    np.testing.assert_array_equal(window_to_world((150, 60), 300), [750.0, 300.0])


def test_scripted_session_keeps_discards_and_writes(tmp_path):
    out = tmp_path / "human.mcap"
    result = teleop(
        out,
        FAST,
        events=script(
            [],  # nothing happens until the mouse moves
            [move(150, 150)],  # episode 1 starts: the agent's own position, the target
            [move(152, 150)],
            [],
            [],
            [key(pygame.K_SPACE)],  # ends episode 1 after 4 steps
            [move(10, 10)],  # ignored while deciding
            [key(pygame.K_k)],  # keep
            [move(150, 150)],  # episode 2
            [],
            [key(pygame.K_SPACE)],
            [key(pygame.K_d)],  # discard
            [move(150, 150)],  # episode 3, unfinished when Q comes
            [],
            [key(pygame.K_q)],
        ),
    )
    assert (result.path, result.kept, result.finished) == (out, 1, 2)
    data = read_dataset(out)
    assert (data.metadata.task, data.metadata.source, data.metadata.seed) == ("rust-pusht", "teleop", 3)
    (episode,) = data.episodes
    np.testing.assert_array_equal(episode.actions, [[750.0, 750.0], [760.0, 750.0], [760.0, 750.0], [760.0, 750.0]])
    np.testing.assert_allclose(episode.obs.ee[0], [750.0, 750.0, 0.0])
    # The agent follows the mouse: after the command moved right, it moves right.
    assert episode.obs.ee[1, 0] == pytest.approx(750.0) and 750.0 < episode.obs.ee[2, 0] < episode.obs.ee[3, 0] < 760.0
    np.testing.assert_allclose(episode.obs.entities[0, 0], episode.init, atol=1e-9)
    assert 32.0 <= np.hypot(*(episode.init[:2] - 750.0)) <= 180.0
    assert not episode.success and np.all(episode.rewards < -20.0)


def test_horizon_ends_an_episode_and_starts_are_seeded(tmp_path, monkeypatch):
    from pst.tasks.pusht import RustPushTTask

    # A short horizon keeps the test fast; the env and the recorder both take it from the task.
    horizon = 12
    monkeypatch.setattr(RustPushTTask, "spec", dataclasses.replace(RustPushTTask.spec, horizon=horizon))
    frames = (
        [[move(150, 150)]]
        + [[]] * (horizon + 20)
        + [[key(pygame.K_k)], [move(150, 150)], [key(pygame.K_SPACE)], [key(pygame.K_k)]]
    )
    teleop(tmp_path / "a.mcap", FAST, events=script(*frames))
    a = read_dataset(tmp_path / "a.mcap").episodes
    assert [len(e) for e in a] == [horizon, 1]
    assert not np.array_equal(a[0].init, a[1].init)
    # The same seed gives the same starts in another session.
    teleop(tmp_path / "b.mcap", FAST, events=script([move(150, 150)], [key(pygame.K_SPACE)], [key(pygame.K_k)]))
    (b,) = read_dataset(tmp_path / "b.mcap").episodes
    np.testing.assert_array_equal(b.init, a[0].init)


def test_closing_the_window_at_once_writes_an_empty_dataset(tmp_path):
    result = teleop(tmp_path / "empty.mcap", FAST, events=script())
    assert (result.kept, result.finished) == (0, 0)
    assert read_dataset(tmp_path / "empty.mcap").episodes == []


def test_cli_teleop_runs_the_session(tmp_path, monkeypatch, capsys):
    frames = script([move(150, 150)], [], [key(pygame.K_SPACE)], [key(pygame.K_k)])
    monkeypatch.setattr(pygame.event, "get", frames)
    # A live session refuses SDL's headless drivers; here the scripted events stand in for a display.
    monkeypatch.setattr(pygame.display, "get_driver", lambda: "x11")
    out = tmp_path / "cli.mcap"
    assert main(["teleop", "--out", str(out), "--window", str(WINDOW), "--fps", "0"]) == 0
    assert "kept 1 of 1" in capsys.readouterr().out
    assert [len(e) for e in read_dataset(out).episodes] == [2]


def test_bad_config():
    with pytest.raises(ValueError, match="env"):
        TeleopConfig(env="metaworld-pickplace")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="window"):
        TeleopConfig(window=10)
    with pytest.raises(ValueError, match="fps"):
        TeleopConfig(fps=-1.0)
