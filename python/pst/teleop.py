"""Human teleoperation with the mouse, as the paper and Chi et al. collected PushT.

A pygame window shows the env's rendering; the mouse position becomes the action through the
task's `TeleopBinding` (pst.tasks): on rust-pusht, mapped to world px, the commanded agent
position; on aloha-pusht, the point of the table under the pointer, the commanded pusher
position (pushing height, the expert's orientation, gripper closed). An episode starts at the first mouse
movement after its reset (so no idle steps are recorded while the user finds the agent) and
ends at success, at the horizon, or with SPACE; the window then asks to keep it (K) or discard
it (D). Q or closing the window ends the session: an episode that is running or awaiting its
decision is discarded, and the kept ones are written to one dataset.

Every input comes from an event source (a callable returning the pygame events of one frame),
so that a test can drive a session headlessly with `SDL_VIDEODRIVER=dummy` and scripted events.

A live session (no event source given) refuses to start without a usable display: without
one, pygame falls back to its offscreen driver, where no input ever arrives and the session
would wait forever. An existing dataset is never replaced unless asked (`force=True`), and a
session that kept no episode never writes over anything.
"""

from __future__ import annotations

import errno
import os
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402

from pst.data.dataset import write_dataset  # noqa: E402
from pst.data.episode import Episode  # noqa: E402
from pst.tasks import TeleopEnv  # noqa: E402
from pst.transforms.observation import Observation  # noqa: E402

EventSource = Callable[[], Iterable[pygame.event.Event]]
"""Returns the events of one frame (mouse motion, keys, window close); `pygame.event.get` live."""


@dataclass(frozen=True)
class TeleopConfig:
    """A teleoperation session.

    Attributes:
        env: the task (`TeleopEnv`): one whose pusher the mouse can drive in a plane.
        seed: seed of the in-distribution initial states, one drawn per episode.
        window: side of the square window, in screen pixels (the world is scaled to fit).
        fps: control steps per second of wall time; the env runs at 10 Hz, so 10 feels
            like the real system; 0 runs as fast as events arrive (tests).
    """

    env: TeleopEnv = "rust-pusht"
    seed: int = 0
    window: int = 750
    fps: float = 10.0

    def __post_init__(self) -> None:
        if self.env not in get_args(TeleopEnv):
            raise ValueError(f"env: teleoperation supports {', '.join(get_args(TeleopEnv))}, got {self.env!r}")
        if isinstance(self.window, bool) or not isinstance(self.window, int) or self.window < 100:
            raise ValueError(f"window: expected an int of at least 100 screen pixels, got {self.window!r}")
        if not (np.isfinite(self.fps) and self.fps >= 0):
            raise ValueError(f"fps: expected a finite number >= 0, got {self.fps!r}")


HEADLESS_DRIVERS = ("offscreen", "dummy")
"""SDL video drivers that show nothing and deliver no input."""


class NoDisplayError(RuntimeError):
    """Live teleoperation needs a display that delivers mouse and keyboard input."""


@dataclass(frozen=True)
class TeleopResult:
    """What a session produced: the dataset written (None when nothing was: no episode was
    kept and `out` already existed), and how many episodes were kept of those finished."""

    path: Path | None
    kept: int
    finished: int


class _Recorder:
    """The steps of one episode, from its reset."""

    def __init__(self, init: np.ndarray, obs: np.ndarray) -> None:
        self.init = init
        self.obs = obs
        self.observations: list[Observation] = []
        self.actions: list[np.ndarray] = []
        self.rewards: list[float] = []
        self.success = False

    def episode(self, seed: int) -> Episode:
        return Episode(
            obs=Observation.stack(self.observations),
            actions=np.stack(self.actions),
            rewards=np.asarray(self.rewards, dtype=np.float64),
            init=self.init,
            success=self.success,
            meta={"start_seed": seed},
        )


def teleop(
    out: str | os.PathLike[str],
    config: TeleopConfig | None = None,
    *,
    events: EventSource | None = None,
    force: bool = False,
) -> TeleopResult:
    """Run a teleoperation session until Q or window close; write the kept episodes to `out`.

    `events` replaces `pygame.event.get` (a test's scripted frames); the window still opens,
    on whatever video driver SDL has (``SDL_VIDEODRIVER=dummy`` for none). Without `events`
    the session reads live input and needs a real display.

    Raises:
        FileExistsError: `out` exists and `force` is False (checked before anything opens).
        NoDisplayError: a live session without a usable display.
    """
    from pst.tasks import get_task

    config = config or TeleopConfig()
    out = Path(out)
    if out.exists() and not force:
        raise FileExistsError(errno.EEXIST, "already exists; pass --force (force=True) to replace it", str(out))
    task = get_task(config.env)
    binding = task.teleop_binding()
    source = pygame.event.get if events is None else events
    _open_display(live=events is None)
    env = binding.make_env()
    pygame.font.init()
    try:
        screen = pygame.display.set_mode((config.window, config.window))
        pygame.display.set_caption("pst teleop: mouse drives the agent; SPACE ends, K keeps, D discards, Q quits")
        font = pygame.font.Font(None, 24)
        clock = pygame.time.Clock()
        seeds = np.random.SeedSequence(config.seed)
        kept: list[Episode] = []
        finished = 0

        def start() -> tuple[_Recorder, int, np.ndarray]:
            episode_seed = int(seeds.spawn(1)[0].generate_state(1)[0])
            init = task.sample_initial_states("id", 1, episode_seed)[0]
            obs, _ = env.reset(options=binding.reset_options(init))
            return _Recorder(init, obs), episode_seed, env.render()

        # Frames are rendered only when the world changed: drawing one costs tens of ms.
        recorder, episode_seed, frame = start()
        phase: Literal["waiting", "running", "deciding"] = "waiting"
        mouse: tuple[float, float] | None = None
        running = True
        while running:
            for event in source():
                if event.type == pygame.QUIT or (event.type == pygame.KEYDOWN and event.key == pygame.K_q):
                    running = False
                elif event.type == pygame.MOUSEMOTION:
                    mouse = event.pos
                elif event.type == pygame.KEYDOWN and phase == "running" and event.key == pygame.K_SPACE:
                    phase = "deciding"
                elif event.type == pygame.KEYDOWN and phase == "deciding" and event.key in (pygame.K_k, pygame.K_d):
                    finished += 1
                    if event.key == pygame.K_k:
                        kept.append(recorder.episode(episode_seed))
                    recorder, episode_seed, frame = start()
                    phase, mouse = "waiting", None
            if not running:
                break
            if phase == "waiting" and mouse is not None:
                phase = "running"
            if phase == "running":
                assert mouse is not None  # running starts at the first mouse movement
                action = binding.action(mouse, config.window)
                recorder.observations.append(binding.observation(recorder.obs))
                recorder.obs, reward, terminated, truncated, info = env.step(action)
                recorder.actions.append(action)
                recorder.rewards.append(float(reward))
                recorder.success = bool(info["is_success"])
                frame = env.render()
                if recorder.success or terminated or truncated or len(recorder.actions) >= task.spec.horizon:
                    phase = "deciding"
            _draw(screen, font, frame, phase, len(recorder.actions), len(kept), finished, recorder)
            if config.fps > 0:
                clock.tick(config.fps)
    finally:
        pygame.display.quit()
        pygame.font.quit()
        env.close()
    if not kept and out.exists():
        # An empty session (closed at once, or ended by a signal) must not cost a dataset.
        return TeleopResult(path=None, kept=0, finished=finished)
    path = write_dataset(
        out, kept, layout=task.layout, task=task.name, params=task.params(), seed=config.seed, source="teleop"
    )
    return TeleopResult(path=path, kept=len(kept), finished=finished)


def _open_display(live: bool) -> None:
    """Initialise pygame's display; for a live session, refuse one that cannot show a window
    or deliver input (pygame falls back to its offscreen driver when there is no display)."""
    where = "run pst teleop in a desktop session (or over ssh -X)"
    no_display = not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if live and sys.platform.startswith("linux") and no_display and not os.environ.get("SDL_VIDEODRIVER"):
        # Refused before SDL probes for X11 and Wayland (and prints its own complaints).
        raise NoDisplayError(f"teleop needs a display, but neither DISPLAY nor WAYLAND_DISPLAY is set; {where}")
    try:
        pygame.display.init()
    except pygame.error as err:
        raise NoDisplayError(f"teleop needs a display, and SDL could not open one ({err}); {where}") from None
    driver = pygame.display.get_driver()
    if live and driver in HEADLESS_DRIVERS:
        pygame.display.quit()
        raise NoDisplayError(
            f"teleop needs a display, but SDL's video driver is {driver!r}, which shows no window and delivers "
            f"no input; {where}"
        )


def _draw(
    screen, font, frame: np.ndarray, phase: str, steps: int, kept: int, finished: int, recorder: _Recorder
) -> None:
    # Frames are (H, W, 3) rows-first; pygame surfaces are columns-first.
    surface = pygame.surfarray.make_surface(np.ascontiguousarray(frame.swapaxes(0, 1)))
    screen.blit(pygame.transform.smoothscale(surface, screen.get_size()), (0, 0))
    status = {
        "waiting": "move the mouse to start",
        "running": f"step {steps}   SPACE ends the episode",
        "deciding": f"{'SUCCESS' if recorder.success else 'ended'} after {steps} steps:  K keep   D discard",
    }[phase]
    for row, text in enumerate((status, f"kept {kept} of {finished}   Q quits and writes")):
        screen.blit(font.render(text, True, (0, 0, 0), (255, 255, 255)), (8, 8 + 24 * row))
    pygame.display.flip()
