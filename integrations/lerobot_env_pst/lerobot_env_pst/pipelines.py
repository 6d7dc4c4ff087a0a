"""A LeRobot policy's pre- and postprocessor with pst's problem-space steps in them."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from lerobot.configs import FeatureType, NormalizationMode, PreTrainedConfig
from lerobot.processor import DeviceProcessorStep, PolicyProcessorPipeline
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines
from pst.data.episode import Episode
from pst.transforms.problem_space import ProblemSpace

from lerobot_env_pst.processor import ProblemSpaceActionStep, ProblemSpaceObservationStep, input_features

_PST_NORMALISED = (FeatureType.STATE, FeatureType.ENV, FeatureType.ACTION)


def make_processors(
    config: PreTrainedConfig,
    space: ProblemSpace,
    state_names: Sequence[str],
    env_state_names: Sequence[str],
    episodes: Sequence[Episode],
) -> tuple[PolicyProcessorPipeline[dict[str, Any], dict[str, Any]], PolicyProcessorPipeline]:
    """LeRobot's default policy pipelines with `space`'s steps, fitted on `episodes`.

    Preprocessor: rename, batch, `ProblemSpaceObservationStep`, device (float32 from here on),
    LeRobot's normaliser; postprocessor: LeRobot's unnormaliser, to CPU, `ProblemSpaceActionStep`.
    pst normalises in its own steps, on the transformed values, so `config.normalization_mapping`
    must leave state, environment state and action to them (IDENTITY): lerobot-train hands
    LeRobot's normaliser the dataset's world-frame statistics, which do not describe the EE frame.

    Args:
        config: the policy's config; its `input_features` must be the steps' output
            (`lerobot_env_pst.processor.input_features(space)`).
        space: the problem space (`history` 1; `chunk` the policy's chunk size).
        state_names, env_state_names: the column names of ``observation.state`` and
            ``observation.environment_state`` (the dataset's info.json).
        episodes: pst's world-frame demonstrations the normalisation is fitted on.
    """
    expected = input_features(space)
    if dict(config.input_features) != expected:
        raise ValueError(
            f"config.input_features: expected {expected} (input_features(space)), got {config.input_features}"
        )
    for kind in _PST_NORMALISED:
        mode = config.normalization_mapping.get(kind.value, NormalizationMode.IDENTITY)
        if NormalizationMode(mode) != NormalizationMode.IDENTITY:
            raise ValueError(
                f"config.normalization_mapping: {kind.value} must be IDENTITY (pst's steps normalise it), got {mode}"
            )
    observe = ProblemSpaceObservationStep(
        space=space.to_dict(), state_names=list(state_names), env_state_names=list(env_state_names)
    )
    observe.fit(episodes)
    s = make_default_policy_processor_steps(config)
    # pst's steps work in float64; the policy's layers take float32.
    to_device = DeviceProcessorStep(device=config.device, float_dtype="float32")
    return make_policy_processor_pipelines(
        input_steps=[s.rename_observations, s.add_batch_dim, observe, to_device, s.normalize],
        output_steps=[s.unnormalize, s.to_cpu, ProblemSpaceActionStep(link=observe.link)],
    )


__all__ = ["make_processors"]
