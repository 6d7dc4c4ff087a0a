"""pst's observation in LeRobot's two flat state features (`pst.data.lerobot_features`): the
columns are found by name in any order, cut into the `Observation` that was written, and
named as `pst export lerobot` names them (the processor steps of integrations/lerobot_env_pst
rely on both)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pst.data.dataset import Layout, write_dataset
from pst.data.episode import Episode
from pst.data.lerobot import export_lerobot
from pst.data.lerobot_features import FeatureColumns, feature_names, features
from pst.tasks import get_task
from pst.transforms.observation import Observation
from pst.transforms.problem_space import ProblemSpace

SE3_SPACE = ProblemSpace(
    kind="T1",
    dim=3,
    frame="full",
    action="absolute",
    entity_names=("cube", "peg"),
    target_names=("goal",),
    extra_names=("gripper",),
    action_extra_names=("gripper",),
    rotation="quat",
)


def _observation(space: ProblemSpace, lead: tuple[int, ...], seed: int = 0) -> Observation:
    rng = np.random.default_rng(seed)
    P, K, F, E = space.pose_dim, len(space.entity_names), len(space.target_names), len(space.extra_names)
    return Observation(
        rng.normal(size=(*lead, P)),
        rng.normal(size=(*lead, K, P)),
        rng.normal(size=(*lead, F, space.dim)),
        rng.normal(size=(*lead, E)),
    )


def test_columns_in_any_order_give_back_the_observation_exactly():
    obs = _observation(SE3_SPACE, (4, 2))
    state, env = features(SE3_SPACE, obs)
    state_names, env_names = feature_names(SE3_SPACE)
    # A dataset that lists the columns in another order, and one more column pst does not read.
    perm_s, perm_e = np.random.default_rng(1).permutation(len(state_names)), np.arange(len(env_names))[::-1]
    cols = FeatureColumns(
        SE3_SPACE,
        tuple(state_names[i] for i in perm_s) + ("battery",),
        tuple(env_names[i] for i in perm_e),
    )
    back = cols.observation(np.concatenate([state[..., perm_s], np.ones((4, 2, 1))], axis=-1), env[..., perm_e])
    for name in ("ee", "entities", "targets", "extras"):
        np.testing.assert_array_equal(getattr(back, name), getattr(obs, name))


def test_names_are_those_pst_export_lerobot_writes(tmp_path):
    task = get_task("rust-pusht")
    layout: Layout = task.layout
    obs = _observation(task.problem_space("P", None, 1, 1), (3,))
    episode = Episode(obs, np.zeros((3, 2)), np.zeros(3), np.zeros(3), True, {})
    write_dataset(tmp_path / "d.mcap", [episode], layout=layout, task=task.name, params={}, seed=0, source="test")
    export_lerobot(tmp_path / "d.mcap", tmp_path / "lr")
    info = json.loads((tmp_path / "lr" / "meta" / "info.json").read_text())
    written = tuple(info["features"][k]["names"] for k in ("observation.state", "observation.environment_state"))
    assert written == tuple(list(n) for n in feature_names(task.problem_space("T2", None, 1, 1)))


def test_a_missing_column_is_named():
    state_names, env_names = feature_names(SE3_SPACE)
    with pytest.raises(ValueError, match=r"no column named \['peg.qz'\]"):
        FeatureColumns(SE3_SPACE, state_names, env_names[:-4] + env_names[-3:])


def test_a_wrong_width_is_refused_with_the_expected_shape():
    cols = FeatureColumns(SE3_SPACE, *feature_names(SE3_SPACE))
    with pytest.raises(ValueError, match=r"state: expected shape \(\.\.\., 8\)"):
        cols.observation(np.zeros((2, 7)), np.zeros((2, 17)))
    with pytest.raises(ValueError, match=r"env_state: expected shape \(2, 17\)"):
        cols.observation(np.zeros((2, 8)), np.zeros((2, 16)))
