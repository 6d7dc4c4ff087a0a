"""The one interface between a task and the pipeline (collect, train, evaluate, report)."""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING, Literal, Protocol

import numpy as np

from pst.transforms.observation import Observation

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from pst.data.dataset import Layout
    from pst.data.episode import Episode
    from pst.transforms import ProblemSpace

Split = Literal["id", "ood"]


class BatchEnv(Protocol):
    """N episodes stepped together, each started from its own initial state."""

    num_envs: int

    def reset(self) -> Observation:
        """Reset every env to its initial state; returns the `(N, ...)` observation."""

    def step(self, actions: np.ndarray) -> tuple[Observation, np.ndarray, dict[str, np.ndarray]]:
        """Apply world-frame actions `(N, D_a)`; returns the observation, rewards `(N,)` and
        per-env info arrays, at least `distance (N,)` and `is_success (N,)`."""

    def close(self) -> None: ...


class Task(abc.ABC):
    """Everything the pipeline needs to know about one `--env`."""

    name: str
    """The `--env` name, e.g. `rust-pusht`."""
    horizon: int
    """Env steps per evaluation episode."""
    default_lam: float
    """λ of T2, in the task's length unit."""
    n_demos: int
    n_eval_id: int
    n_eval_ood: int
    layout: Layout
    """What each number of the task's episodes means (names, pose group, control period);
    recorded in its datasets."""

    def params(self) -> dict:
        """The task's parameters (JSON values), recorded in the metadata of its datasets."""
        return {
            "horizon": self.horizon,
            "default_lam": self.default_lam,
            "n_demos": self.n_demos,
            "n_eval_id": self.n_eval_id,
            "n_eval_ood": self.n_eval_ood,
        }

    @abc.abstractmethod
    def problem_space(self, kind: str, lam: float | None, history: int, chunk: int) -> ProblemSpace:
        """The problem space `kind` (`P`, `T1`, `T2`) of this task for `T_X = history`, `T_A = chunk`."""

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

    def expert_episodes(self, inits: np.ndarray, seed: int) -> list[Episode]:
        """The scripted expert's episodes from the starts `inits (n, D_init)`, one per row (what
        `collect_demos` records from ID starts; `pst coverage --states expert` runs it from the
        evaluation starts). A task whose expert cannot start from given states raises
        NotImplementedError."""
        raise NotImplementedError(f"{self.name}: no scripted expert that starts from given initial states")
