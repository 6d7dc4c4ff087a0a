"""pst's problem spaces as LeRobot processor steps (integrations/lerobot_env_pst), against the
real LeRobot: the observation step gives pst's own T2 features, the action step is the exact
inverse of the preprocessor's action mapping, and both come back from LeRobot's
`save_pretrained` / `from_pretrained` fitted and linked. Runs in the venv of `make lerobot-env`."""

from __future__ import annotations

import gc

import numpy as np
import pytest

# A submodule: in an env without LeRobot, tests/lerobot itself imports as a namespace package `lerobot`.
pytest.importorskip("lerobot.processor", reason="needs lerobot (Python >= 3.12): make lerobot-env && make test-lerobot")

import torch  # noqa: E402
from lerobot.configs import FeatureType, NormalizationMode, PolicyFeature  # noqa: E402
from lerobot.lerobot_types import TransitionKey  # noqa: E402
from lerobot.policies import make_pre_post_processors  # noqa: E402
from lerobot.policies.act import ACTConfig, ACTPolicy  # noqa: E402
from lerobot.processor import ProcessorStepRegistry  # noqa: E402
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE  # noqa: E402
from lerobot_env_pst import (  # noqa: E402
    ACTION_STEP,
    OBSERVATION_STEP,
    ProblemSpaceActionStep,
    ProblemSpaceObservationStep,
    connect,
    input_features,
    make_processors,
)
from pst.data.lerobot_features import feature_names, features  # noqa: E402
from pst.tasks import get_task  # noqa: E402

CHUNK = 4
IDENTITY = {"VISUAL": "MEAN_STD", "STATE": "IDENTITY", "ENV": "IDENTITY", "ACTION": "IDENTITY"}


@pytest.fixture(scope="module")
def pusht():
    task = get_task("rust-pusht")
    return task, task.collect_demos(3, 0)


def _config(space, **kwargs) -> ACTConfig:
    return ACTConfig(
        input_features=input_features(space),
        output_features={ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(space.action_dim,))},
        chunk_size=CHUNK,
        n_action_steps=1,
        dim_model=16,
        dim_feedforward=32,
        n_heads=2,
        n_encoder_layers=1,
        n_decoder_layers=1,
        device="cpu",
        push_to_hub=False,
        normalization_mapping={k: NormalizationMode(v) for k, v in IDENTITY.items()},
        **kwargs,
    )


def _batch(task, episodes, lam=248.0):
    """A training batch: B steps of the demonstrations, their action chunks, as float64 tensors."""
    space = task.problem_space("T2", lam, 1, CHUNK)
    ep = episodes[0]
    t = np.arange(0, len(ep.actions) - CHUNK, 7)
    state, env_state = features(space, ep.obs[t])
    chunks = np.stack([ep.actions[i : i + CHUNK] for i in t])
    return space, ep.obs[t], {OBS_STATE: torch.from_numpy(state), OBS_ENV_STATE: torch.from_numpy(env_state)}, chunks


def _pair(task, episodes, space):
    names = feature_names(task.problem_space("P", None, 1, 1))
    return make_processors(_config(space), space, *names, episodes)


def _steps(pre, post):
    return (
        next(s for s in pre.steps if isinstance(s, ProblemSpaceObservationStep)),
        next(s for s in post.steps if isinstance(s, ProblemSpaceActionStep)),
    )


def test_steps_are_registered_under_their_names():
    assert ProcessorStepRegistry.get(OBSERVATION_STEP) is ProblemSpaceObservationStep
    assert ProcessorStepRegistry.get(ACTION_STEP) is ProblemSpaceActionStep


def test_observation_step_gives_pst_t2_features_normalised(pusht):
    task, episodes = pusht
    space, obs, batch, chunks = _batch(task, episodes)
    pre, post = _pair(task, episodes, space)
    observe, _ = _steps(pre, post)
    out = observe({TransitionKey.OBSERVATION: batch, TransitionKey.ACTION: torch.from_numpy(chunks)})
    state = observe.state_dict()
    expected = space.transform_obs(obs[:, None]) * state["input.scale"].numpy() + state["input.offset"].numpy()
    # The EE's features (in its own frame) as the state, the T's and the goal's as the environment.
    assert space.feature_names[:2] == ("ee.x", "ee.y")
    got = out[TransitionKey.OBSERVATION]
    np.testing.assert_allclose(got[OBS_STATE].numpy(), expected[:, :2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[OBS_ENV_STATE].numpy(), expected[:, 2:], rtol=0, atol=1e-12)
    target = (
        space.transform_actions(obs[:, None], chunks) * state["target.scale"].numpy() + state["target.offset"].numpy()
    )
    np.testing.assert_allclose(out[TransitionKey.ACTION].numpy(), target, rtol=0, atol=1e-12)
    # Fitted on the transformed demonstrations: the T2 inputs are far from world coordinates.
    assert np.abs(got[OBS_ENV_STATE].numpy()).max() < 10


def test_action_step_is_the_exact_inverse_of_the_preprocessor_mapping(pusht):
    task, episodes = pusht
    space, _, batch, chunks = _batch(task, episodes)
    pre, post = _pair(task, episodes, space)
    observe, act = _steps(pre, post)
    out = observe({TransitionKey.OBSERVATION: batch, TransitionKey.ACTION: torch.from_numpy(chunks)})
    back = act({TransitionKey.ACTION: out[TransitionKey.ACTION]})[TransitionKey.ACTION]
    np.testing.assert_allclose(back.numpy(), chunks, rtol=0, atol=1e-9)
    # One action (B, D_a), as lerobot-eval's select_action hands it over.
    one = act({TransitionKey.ACTION: out[TransitionKey.ACTION][:, 0]})[TransitionKey.ACTION]
    np.testing.assert_allclose(one.numpy(), chunks[:, 0], rtol=0, atol=1e-9)


def test_full_pipelines_feed_the_policy_float32_and_return_world_actions(pusht):
    task, episodes = pusht
    space, _, batch, chunks = _batch(task, episodes)
    pre, post = _pair(task, episodes, space)
    x = pre({**batch, ACTION: torch.from_numpy(chunks)})
    assert x[OBS_ENV_STATE].dtype == torch.float32 and x[OBS_ENV_STATE].shape == (len(chunks), space.input_dim - 2)
    world = post(x[ACTION][:, 0])
    # float32 between the two: the world action comes back to float32's precision at 1500 px.
    np.testing.assert_allclose(world.numpy(), chunks[:, 0], rtol=0, atol=1e-3)


def test_save_and_reload_through_lerobot_keeps_the_space_and_the_statistics(pusht, tmp_path):
    task, episodes = pusht
    space, _, batch, chunks = _batch(task, episodes)
    pre, post = _pair(task, episodes, space)
    policy = ACTPolicy(_config(space))
    for obj in (policy, pre, post):
        obj.save_pretrained(tmp_path)
    x = pre({**batch, ACTION: torch.from_numpy(chunks)})
    expected = post(x[ACTION][:, 0])

    pre2, post2 = make_pre_post_processors(policy.config, pretrained_path=str(tmp_path))
    observe2, act2 = _steps(pre2, post2)
    observe, _ = _steps(pre, post)
    assert observe2.problem_space == space
    for key, value in observe.state_dict().items():
        torch.testing.assert_close(observe2.state_dict()[key], value, rtol=0, atol=0)
    # The original pair is alive beside the reloaded one: the link alone is ambiguous.
    pre2(dict(batch))
    with pytest.raises(RuntimeError, match="2 are alive"):
        post2(x[ACTION][:, 0])
    connect(pre2, post2)
    x2 = pre2({**batch, ACTION: torch.from_numpy(chunks)})
    torch.testing.assert_close(x2[OBS_ENV_STATE], x[OBS_ENV_STATE], rtol=0, atol=0)
    torch.testing.assert_close(post2(x2[ACTION][:, 0]), expected, rtol=0, atol=0)

    # Alone, as in lerobot-eval, the reloaded action step finds its observation step by link.
    del pre, post, observe
    gc.collect()
    pre3, post3 = make_pre_post_processors(policy.config, pretrained_path=str(tmp_path))
    del pre2, post2, observe2, act2
    gc.collect()
    x3 = pre3({**batch, ACTION: torch.from_numpy(chunks)})
    torch.testing.assert_close(post3(x3[ACTION][:, 0]), expected, rtol=0, atol=0)


def test_make_processors_refuses_lerobot_normalising_the_state(pusht):
    task, episodes = pusht
    space = task.problem_space("T2", 248.0, 1, CHUNK)
    config = _config(space)
    config.normalization_mapping["ENV"] = NormalizationMode.MEAN_STD
    with pytest.raises(ValueError, match="ENV must be IDENTITY"):
        make_processors(config, space, *feature_names(space), episodes)


def test_a_space_without_state_features_is_refused_with_the_way_out(pusht):
    task, _ = pusht
    with pytest.raises(ValueError, match="use a chunk > 1"):
        input_features(task.problem_space("T2", 248.0, 1, 1))


def test_a_history_is_refused(pusht):
    task, _ = pusht
    space = task.problem_space("T2", 248.0, 2, CHUNK)
    with pytest.raises(ValueError, match="history must be 1"):
        ProblemSpaceObservationStep(space=space.to_dict(), state_names=list(feature_names(space)[0]))
