"""pst's problem spaces (P, T1, T2) as LeRobot processor steps.

`ProblemSpaceObservationStep` (registry name ``pst_problem_space_observation``) goes into a
policy's preprocessor: it reads pst's world-frame observation out of LeRobot's
``observation.state`` and ``observation.environment_state`` (columns found by name,
`pst.data.lerobot_features`), maps it with pst's batched transforms into the problem space (T1:
the EE frame; T2: then the λ-ball), normalises it with statistics fitted on the transformed
demonstrations, and hands it to the policy under the same two keys: ``observation.state`` the
EE's features and the extras, ``observation.environment_state`` the entities' and targets'
(`input_features`; columns as `ProblemSpace.feature_names` orders them). A training batch's
action chunk `(B, T_A, D_a)` is mapped into the same frame and normalised likewise. It
remembers the observation it saw last.

`ProblemSpaceActionStep` (``pst_problem_space_action``) goes into the postprocessor: it
unnormalises the policy's action `(B, D_a)` or chunk `(B, T_A, D_a)` and maps it back to the
world frame with the pose its observation step saw last, the exact inverse of the
preprocessor's action mapping (float64 throughout; the pipeline's device step casts the
policy's inputs to float32 after the observation step). Like LeRobot's relative/absolute
action pair (processor/relative_action_processor.py) the link to that step cannot be saved:
both steps carry the same `link` id in their saved config, and the action step finds the one
live observation step with its id; `connect` wires a pair explicitly (needed only when two
copies of one saved pipeline are loaded in one process).

Both are configured by the same names as pst's problem spaces: `space` is
`ProblemSpace.to_dict()` (kind, λ, which names are entities, targets, extras, ...), the
statistics are pst's `Normalizer` (standard) fitted on `pst.data.windows.make_dataset`'s
inputs and targets, and they travel in the steps' state files (safetensors) through
`save_pretrained` / `from_pretrained`.

An action chunk is mapped back with the observation of the step that predicted it: run such
policies with ``n_action_steps=1`` (ACT, Diffusion), since a queued action popped at a later
step would be mapped with that later step's pose (LeRobot's relative actions share the limit).
"""

from __future__ import annotations

import uuid
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch
from lerobot.configs import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.lerobot_types import EnvTransition, TransitionKey
from lerobot.processor import PolicyProcessorPipeline, ProcessorStep, ProcessorStepRegistry
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE
from pst.data.episode import Episode
from pst.data.lerobot_features import FeatureColumns
from pst.data.windows import make_dataset
from pst.policies.normalizer import Normalizer
from pst.transforms.observation import Observation
from pst.transforms.problem_space import ProblemSpace

OBSERVATION_STEP = "pst_problem_space_observation"
ACTION_STEP = "pst_problem_space_action"

# Observation steps by link id, so that an action step rebuilt from its saved config finds the
# step its pipeline pair was saved with. Weak: a dropped pipeline leaves no entry behind.
_LIVE: dict[str, weakref.WeakSet] = {}


def _space(d: dict[str, Any]) -> ProblemSpace:
    space = ProblemSpace.from_dict(d)
    if space.history != 1:
        # LeRobot policies queue preprocessed steps themselves (Diffusion's n_obs_steps), each
        # then in its own frame, not in the frame of the history's last step as pst trains it.
        raise ValueError(f"space: history must be 1 inside a LeRobot pipeline, got {space.history}")
    return space


def _identity(dim: int) -> dict[str, torch.Tensor]:
    return {"scale": torch.ones(dim, dtype=torch.float64), "offset": torch.zeros(dim, dtype=torch.float64)}


def _stats_of(normalizer: Normalizer) -> dict[str, torch.Tensor]:
    return {"scale": normalizer.scale.double(), "offset": normalizer.offset.double()}


def _check_stats(name: str, stats: dict[str, torch.Tensor], dim: int) -> dict[str, torch.Tensor]:
    if set(stats) != {"scale", "offset"}:
        raise ValueError(f"{name}: expected the keys scale and offset, got {sorted(stats)}")
    out = {k: torch.as_tensor(v, dtype=torch.float64).clone() for k, v in stats.items()}
    for k, v in out.items():
        if v.shape != (dim,):
            raise ValueError(f"{name}.{k}: expected shape ({dim},), got {tuple(v.shape)}")
    return out


def _state_mask(space: ProblemSpace) -> np.ndarray:
    """`(D_in,)` bool: which of `space`'s input columns are the EE's or an extra (``observation.state``)."""
    robot = {"ee", *space.extra_names}
    return np.array([n.split(".")[0].split("[")[0] in robot for n in space.feature_names])


def input_features(space: ProblemSpace) -> dict[str, PolicyFeature]:
    """The policy's input features behind `ProblemSpaceObservationStep(space)`: ``observation.state``
    `(n_s,)` and ``observation.environment_state`` `(D_in - n_s,)`. ValueError when one is empty:
    LeRobot's ACT and Diffusion read both (a space that drops the EE's own pose, T1/T2 at
    history 1 and chunk 1, needs extras or a chunk > 1)."""
    n_state = int(_state_mask(space).sum())
    if n_state == 0:
        raise ValueError(
            f"space: none of its {space.input_dim} input features is the EE's or an extra (T1/T2 at chunk 1 drop the "
            "EE's own pose), and LeRobot's policies read observation.state: use a chunk > 1"
        )
    if n_state == space.input_dim:
        raise ValueError("space: no entity or target, and LeRobot's policies read observation.environment_state")
    return {
        OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=(n_state,)),
        OBS_ENV_STATE: PolicyFeature(type=FeatureType.ENV, shape=(space.input_dim - n_state,)),
    }


def _chunked(a: torch.Tensor, name: str) -> tuple[np.ndarray, bool]:
    """`(B, T_A, D)` float64 of an action `(B, D)` or chunk `(B, T_A, D)`; whether it was a chunk."""
    if a.ndim not in (2, 3):
        raise ValueError(f"{name}: expected an action (B, D_a) or a chunk (B, T_A, D_a), got {tuple(a.shape)}")
    arr = a.detach().to("cpu", torch.float64).numpy()
    return (arr if a.ndim == 3 else arr[:, None]), a.ndim == 3


@ProcessorStepRegistry.register(OBSERVATION_STEP)
@dataclass(eq=False)
class ProblemSpaceObservationStep(ProcessorStep):
    """World-frame LeRobot observation (and training action) into pst's problem space.

    Attributes:
        space: `ProblemSpace.to_dict()`; `history` must be 1, `chunk` is the policy's chunk
            (it decides whether the EE's own pose is a feature, `ProblemSpace.drops_ee`).
        state_names: the column names of ``observation.state`` (the dataset's info.json).
        env_state_names: the column names of ``observation.environment_state`` (empty: none).
        link: the id its `ProblemSpaceActionStep` finds it by.
    """

    space: dict[str, Any]
    state_names: list[str]
    env_state_names: list[str] = field(default_factory=list)
    link: str = field(default_factory=lambda: uuid.uuid4().hex)
    _problem_space: ProblemSpace = field(init=False, repr=False)
    _columns: FeatureColumns = field(init=False, repr=False)
    _input: dict[str, torch.Tensor] = field(init=False, repr=False)
    _target: dict[str, torch.Tensor] = field(init=False, repr=False)
    _features: dict[str, PolicyFeature] = field(init=False, repr=False)
    _state: np.ndarray = field(init=False, repr=False)
    _last: Observation | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self._problem_space = _space(self.space)
        self._features = input_features(self._problem_space)
        self._state = _state_mask(self._problem_space)
        self._columns = FeatureColumns(self._problem_space, tuple(self.state_names), tuple(self.env_state_names))
        self._input = _identity(self._problem_space.input_dim)
        self._target = _identity(self._problem_space.action_dim)
        _LIVE.setdefault(self.link, weakref.WeakSet()).add(self)

    @property
    def problem_space(self) -> ProblemSpace:
        return self._problem_space

    @property
    def last_observation(self) -> Observation | None:
        """The world-frame observation `(B, 1, ...)` of the last call; None before the first."""
        return self._last

    def fit(self, episodes: Sequence[Episode]) -> None:
        """Fit the input and target normalisation on `episodes` (world frame, pst's), mapped into
        the problem space first: statistics of world-frame values would not fit the EE frame."""
        data = make_dataset(episodes, self._problem_space)
        self._input = _stats_of(Normalizer.fit(data.x, "standard"))
        self._target = _stats_of(Normalizer.fit(data.y, "standard"))

    def __call__(self, transition: EnvTransition) -> EnvTransition:
        observation = transition.get(TransitionKey.OBSERVATION)
        if not observation or OBS_STATE not in observation:
            raise ValueError(f"{OBSERVATION_STEP}: the transition has no {OBS_STATE!r} observation")
        state = torch.as_tensor(observation[OBS_STATE])
        if state.ndim != 2:
            raise ValueError(f"{OBS_STATE}: expected a batch (B, {len(self.state_names)}), got {tuple(state.shape)}")
        env_state = observation.get(OBS_ENV_STATE) if self.env_state_names else None
        obs = self._columns.observation(
            state.detach().to("cpu", torch.float64).numpy(),
            None if env_state is None else torch.as_tensor(env_state).detach().to("cpu", torch.float64).numpy(),
        )[:, None]
        x = torch.from_numpy(self._problem_space.transform_obs(obs)) * self._input["scale"] + self._input["offset"]
        self._last = obs
        new_obs = dict(observation)
        new_obs[OBS_STATE] = x[:, self._state].to(state.device)
        new_obs[OBS_ENV_STATE] = x[:, ~self._state].to(state.device)
        out = transition.copy()
        out[TransitionKey.OBSERVATION] = new_obs
        action = transition.get(TransitionKey.ACTION)
        if action is not None:
            a, is_chunk = _chunked(torch.as_tensor(action), "action")
            space = replace(self._problem_space, chunk=a.shape[1])
            y = torch.from_numpy(space.transform_actions(obs, a)) * self._target["scale"] + self._target["offset"]
            out[TransitionKey.ACTION] = (y if is_chunk else y[:, 0]).to(torch.as_tensor(action).device)
        return out

    def to_world(self, action: torch.Tensor) -> torch.Tensor:
        """World-frame float64 actions of normalised problem-space ones `(B, D_a)` or `(B, T_A, D_a)`,
        with the last observation's pose."""
        if self._last is None:
            raise RuntimeError(
                f"{ACTION_STEP}: its observation step has seen no observation yet (run the preprocessor first)"
            )
        a, is_chunk = _chunked(action, "action")
        if a.shape[0] != self._last.ee.shape[0]:
            raise ValueError(f"action: a batch of {a.shape[0]} for an observation batch of {self._last.ee.shape[0]}")
        raw = (torch.from_numpy(a) - self._target["offset"]) / self._target["scale"]
        space = replace(self._problem_space, chunk=a.shape[1])
        world = torch.from_numpy(space.inverse_action(self._last, raw.numpy()))
        return world if is_chunk else world[:, 0]

    def get_config(self) -> dict[str, Any]:
        return {
            "space": self.space,
            "state_names": list(self.state_names),
            "env_state_names": list(self.env_state_names),
            "link": self.link,
        }

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {
            **{f"input.{k}": v for k, v in self._input.items()},
            **{f"target.{k}": v for k, v in self._target.items()},
        }

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        groups: dict[str, dict[str, torch.Tensor]] = {"input": {}, "target": {}}
        for key, value in state.items():
            group, _, stat = key.partition(".")
            if group not in groups:
                raise ValueError(f"state: unknown key {key!r} (expected input.* and target.*)")
            groups[group][stat] = value
        self._input = _check_stats("input", groups["input"], self._problem_space.input_dim)
        self._target = _check_stats("target", groups["target"], self._problem_space.action_dim)

    def reset(self) -> None:
        self._last = None

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        out = {k: dict(v) for k, v in features.items()}
        out.setdefault(PipelineFeatureType.OBSERVATION, {}).update(self._features)
        return out


@ProcessorStepRegistry.register(ACTION_STEP)
@dataclass(eq=False)
class ProblemSpaceActionStep(ProcessorStep):
    """A policy's normalised problem-space action back to the world frame.

    Attributes:
        link: the `link` of the `ProblemSpaceObservationStep` whose last observation it uses.
        observation_step: that step; found by `link` when None (it cannot be saved).
    """

    link: str
    observation_step: ProblemSpaceObservationStep | None = field(default=None, repr=False)

    def _source(self) -> ProblemSpaceObservationStep:
        if self.observation_step is not None:
            return self.observation_step
        live = list(_LIVE.get(self.link, ()))
        if len(live) != 1:
            found = "none is" if not live else f"{len(live)} are"
            raise RuntimeError(
                f"{ACTION_STEP}: {found} alive with link {self.link!r}; load the preprocessor saved with this "
                "postprocessor, or wire the pair with lerobot_env_pst.connect(preprocessor, postprocessor)"
            )
        return live[0]

    def __call__(self, transition: EnvTransition) -> EnvTransition:
        action = transition.get(TransitionKey.ACTION)
        if action is None:
            return transition
        out = transition.copy()
        out[TransitionKey.ACTION] = self._source().to_world(torch.as_tensor(action))
        return out

    def get_config(self) -> dict[str, Any]:
        return {"link": self.link}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features


def connect(preprocessor: PolicyProcessorPipeline, postprocessor: PolicyProcessorPipeline) -> None:
    """Point each `ProblemSpaceActionStep` of `postprocessor` at the `preprocessor`'s
    `ProblemSpaceObservationStep` of the same link (what LeRobot's factory does for its
    relative/absolute pair after loading). ValueError when one has no partner."""
    observers = {s.link: s for s in preprocessor.steps if isinstance(s, ProblemSpaceObservationStep)}
    for step in postprocessor.steps:
        if isinstance(step, ProblemSpaceActionStep):
            if step.link not in observers:
                raise ValueError(f"preprocessor: no {OBSERVATION_STEP} step with link {step.link!r}")
            step.observation_step = observers[step.link]


__all__ = [
    "ACTION_STEP",
    "OBSERVATION_STEP",
    "ProblemSpaceActionStep",
    "ProblemSpaceObservationStep",
    "connect",
    "input_features",
]
