"""The one interface between a task and the pipeline (collect, train, evaluate, report)."""

from __future__ import annotations

import abc
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from pst.data.dataset import read_dataset, write_dataset
from pst.tasks.spec import TaskSpec
from pst.transforms.observation import Observation
from pst.transforms.problem_space import ProblemSpace

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from pst.data.dataset import Layout
    from pst.data.episode import Episode
    from pst.envs.splits import Split
    from pst.transforms.point_clouds import BallMode, PushTSensor
    from pst.transforms.problem_space import Kind

DEMO_TAIL = 20
"""Steps a demonstration goes on after its first success (then it ends): evaluation scores the
final step of a full-horizon rollout, so the demonstrations show the object held at the goal and
the agent staying off it, not only the moment it arrives."""


class BatchEnv(Protocol):
    """N episodes stepped together, each started from its own initial state."""

    num_envs: int

    def reset(self) -> Observation:
        """Reset every env to its initial state; returns the `(N, ...)` observation."""

    def step(self, actions: np.ndarray) -> tuple[Observation, np.ndarray, dict[str, np.ndarray]]:
        """Apply world-frame actions `(N, D_a)`; returns the observation, rewards `(N,)` and
        per-env info arrays, at least `distance (N,)` and `is_success (N,)`."""

    def close(self) -> None: ...


class TeleopBinding(Protocol):
    """How `pst teleop` drives a task's env with the mouse: the window shows the env's rendering
    scaled to a square, and the pointer's window position becomes the action."""

    def make_env(self):
        """The gymnasium env, made with `render_mode="rgb_array"` (episodes at the task's horizon)."""

    def reset_options(self, init: np.ndarray) -> dict:
        """The env's reset options that start an episode at the initial state `init (D_init,)`."""

    def action(self, pos: tuple[float, float], window: int) -> np.ndarray:
        """The action `(D_a,)` for the pointer at window pixel `pos` of a `window`-pixel square
        window (x right, y down)."""

    def observation(self, obs) -> Observation:
        """The structured observation of an env observation."""


class Task(abc.ABC):
    """Everything the pipeline needs to know about one `--env`: what it declares (`name`,
    `layout`, `spec`) and what it does (the abstract methods). Adding a task is one subclass in
    its own module, registered by name in `pst.tasks`."""

    name: str
    """The `--env` name, e.g. `rust-pusht`."""
    layout: Layout
    """What each number of the task's episodes means (names, pose group, control period);
    recorded in its datasets."""
    spec: TaskSpec
    """Its sizes, T2's λ, its problem spaces' template and its training recipes."""

    def params(self) -> dict:
        """The task's parameters (JSON values), recorded in the metadata of its datasets."""
        spec = self.spec
        return {
            "horizon": spec.horizon,
            "default_lam": spec.default_lam,
            "n_demos": spec.n_demos,
            "n_eval_id": spec.n_eval_id,
            "n_eval_ood": spec.n_eval_ood,
            "action": spec.space.action,
        }

    def problem_space(self, kind: Kind, lam: float | None, history: int, chunk: int) -> ProblemSpace:
        """The problem space `kind` (`P`, `T1`, `T2`) of this task for `T_X = history`, `T_A = chunk`:
        the spec's template with the layout's names. T2's λ is `lam` (the task's length unit), the
        spec's `default_lam` when None; the other kinds take none, and ignore `lam`.
        `ProblemSpace` checks the kind and λ."""
        template = self.spec.space
        return ProblemSpace(
            kind=kind,
            dim=template.dim,
            frame=template.frame,
            action=template.action,
            entity_names=self.layout.entities,
            target_names=self.layout.targets,
            extra_names=self.layout.extras,
            action_extra_names=template.action_extra_names,
            lam=(self.spec.default_lam if lam is None else lam) if kind == "T2" else None,
            history=history,
            chunk=chunk,
            rotation=template.rotation,
        )

    def point_cloud_space(self, space: ProblemSpace, sensor: PushTSensor, ball: BallMode) -> ProblemSpace:
        """`space` observed through the task's point-cloud sensor (`train.py --obs points`); a
        task without a sensor raises NotImplementedError."""
        raise NotImplementedError(f"{self.name}: no point-cloud sensor (--obs points is rust-pusht's)")

    def record_demos(self, n: int, seed: int, path: str | os.PathLike[str]) -> list[Episode]:
        """`collect_demos(n, seed)`, written atomically to the dataset `path` with the task's
        layout and parameters."""
        if n < 1:
            raise ValueError(f"n: expected at least 1 demonstration, got {n}")
        episodes = self.collect_demos(n, seed)
        write_dataset(
            path,
            episodes,
            layout=self.layout,
            task=self.name,
            params=self.params(),
            seed=seed,
            source="scripted expert",
        )
        return episodes

    def load_demos(self, n: int, seed: int, path: str | os.PathLike[str]) -> list[Episode]:
        """The demonstrations `record_demos(n, seed, path)` wrote: `path` must hold this task's
        `n` episodes from `seed`, recorded with the task's parameters as they are now (a dataset
        recorded before the task changed is refused, not reused)."""
        data = read_dataset(path)
        meta = data.metadata
        found = (meta.task, len(data.episodes), meta.seed)
        if found != (self.name, n, seed):
            raise ValueError(f"path: {Path(path)} holds (task, demos, seed) = {found}, not {(self.name, n, seed)}")
        if meta.params != json.loads(json.dumps(self.params())):
            raise ValueError(
                f"path: {Path(path)} was recorded with other task parameters ({meta.params}) than the task's now "
                f"({self.params()}); delete it to collect again"
            )
        return data.episodes

    @abc.abstractmethod
    def sample_initial_states(self, split: Split, n: int, seed: int) -> np.ndarray:
        """`(n, D_init)` initial object poses, as the env's reset option takes them."""

    @abc.abstractmethod
    def ood_distance(self, inits: np.ndarray) -> np.ndarray:
        """`(n,)` normalised distance of each initial state from the ID manifold; 0 inside it."""

    @abc.abstractmethod
    def object_position(self, inits: np.ndarray) -> np.ndarray:
        """`(n, 2)` object position in the plane the heat maps show."""

    @abc.abstractmethod
    def draw_id_region(self, ax: Axes) -> None:
        """Outline the ID region on a heat-map axis (red, as in the paper)."""

    @abc.abstractmethod
    def collect_demos(self, n: int, seed: int) -> list[Episode]:
        """`n` scripted-expert demonstrations from seeded ID starts."""

    @abc.abstractmethod
    def make_batch_env(self, inits: np.ndarray) -> BatchEnv:
        """An env that runs one episode per row of `inits`."""

    def teleop_binding(self) -> TeleopBinding:
        """How `pst teleop` drives this task with the mouse; a task without one raises
        NotImplementedError."""
        raise NotImplementedError(f"{self.name}: no teleoperation binding")

    def expert_episodes(self, inits: np.ndarray, seed: int) -> list[Episode]:
        """The scripted expert's episodes from the starts `inits (n, D_init)`, one per row (what
        `collect_demos` records from ID starts; `pst coverage --states expert` runs it from the
        evaluation starts). A task whose expert cannot start from given states raises
        NotImplementedError."""
        raise NotImplementedError(f"{self.name}: no scripted expert that starts from given initial states")


def batched_expert_episodes(task: Task, expert, inits: np.ndarray, seed: int) -> list[Episode]:
    """One episode of `expert` (`Observation (N, ...)` -> world-frame actions `(N, D_a)`) per
    start of `inits (n, D_init)`, all stepped together in `task.make_batch_env(inits)`. Each
    ends `DEMO_TAIL` steps after its first success or at the task's horizon; all are kept, with
    `success` and the first success step recorded, and `seed` (the caller's) in `meta`."""
    from tqdm import tqdm

    from pst.data.episode import Episode

    n = len(inits)
    if n < 1:
        raise ValueError("inits: expected at least one start, got none")
    horizon = task.spec.horizon
    env = task.make_batch_env(inits)
    try:
        obs = env.reset()
        history, actions, rewards = [], [], []
        length = np.full(n, horizon)
        first = np.full(n, -1)
        with tqdm(total=horizon, desc=f"{task.name} expert", unit="step", leave=False) as bar:
            for t in range(horizon):
                action = expert(obs)
                history.append(obs)
                obs, reward, info = env.step(action)
                actions.append(action)
                rewards.append(reward)
                newly = info["is_success"] & (first < 0)
                first[newly] = t
                length[newly] = np.minimum(t + 1 + DEMO_TAIL, horizon)
                bar.update()
                bar.set_postfix(success=f"{(first >= 0).mean():.0%}")
                if t + 1 >= length.max():
                    break
    finally:
        env.close()
    structured = Observation.stack(history, axis=1)
    actions_, rewards_ = np.stack(actions, axis=1), np.stack(rewards, axis=1)
    return [
        Episode(
            obs=structured[i, : length[i]],
            actions=actions_[i, : length[i]],
            rewards=rewards_[i, : length[i]],
            init=inits[i],
            success=bool(first[i] >= 0),
            meta={"seed": seed, "index": i, "first_success_step": int(first[i])},
        )
        for i in range(n)
    ]
