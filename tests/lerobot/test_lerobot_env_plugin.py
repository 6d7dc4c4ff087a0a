"""pst's LeRobot env plugin (integrations/lerobot_env_pst), against the real LeRobot: LeRobot's
own plugin discovery finds it, its vector env starts from pst's fixed evaluation sets, and
pst's expert solves the starts through it. Runs in the venv of `make lerobot-env`."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

# A submodule: in an env without LeRobot, tests/lerobot itself imports as a namespace package `lerobot`.
pytest.importorskip("lerobot.processor", reason="needs lerobot (Python >= 3.12): make lerobot-env && make test-lerobot")

from lerobot.envs import make_env  # noqa: E402
from lerobot.envs.configs import EnvConfig  # noqa: E402
from lerobot.envs.utils import preprocess_observation  # noqa: E402
from lerobot_env_pst import PstEnv  # noqa: E402
from pst.envs.pusht import PushTExpert  # noqa: E402
from pst.eval.sets import EVAL_SEED, make_eval_sets  # noqa: E402
from pst.tasks import get_task  # noqa: E402


def test_lerobot_discovers_the_plugin_in_a_fresh_interpreter():
    code = (
        "from lerobot.utils.import_utils import register_third_party_plugins\n"
        "register_third_party_plugins()\n"
        "from lerobot.envs.configs import EnvConfig\n"
        "from lerobot.processor import ProcessorStepRegistry\n"
        "print(EnvConfig.get_choice_class('pst').__module__)\n"
        "print(sorted(n for n in ProcessorStepRegistry.list() if n.startswith('pst_')))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split("\n")[:2] == [
        "lerobot_env_pst.env",
        "['pst_problem_space_action', 'pst_problem_space_observation']",
    ]


def test_config_refuses_an_unknown_split_and_task():
    with pytest.raises(ValueError, match="split"):
        PstEnv(split="far")
    with pytest.raises(ValueError, match="task: expected one of"):
        PstEnv(task="metaworld-pickplace")
    assert EnvConfig.get_choice_class("pst") is PstEnv


def test_episodes_start_from_pst_evaluation_sets_and_the_expert_solves_them():
    task = get_task("rust-pusht")
    ood = make_eval_sets(task, task.spec.n_eval_id, task.spec.n_eval_ood, EVAL_SEED).ood
    env = make_env(PstEnv(split="ood", render_mode="rgb_array"), n_envs=3)["pst"][0]
    try:
        seeds = [0, 5, 399]
        obs, _ = env.reset(seed=seeds)
        np.testing.assert_allclose(obs["environment_state"][:, :3], ood[seeds], rtol=0, atol=1e-9)
        lerobot_obs = preprocess_observation(obs)
        assert lerobot_obs["observation.state"].shape == (3, 3)
        assert lerobot_obs["observation.environment_state"].shape == (3, 5)
        assert env.envs[0].render().shape == (512, 512, 3)
        expert = PushTExpert(3, 0)
        for _ in range(task.spec.horizon):
            raw = np.concatenate([obs["agent_pos"][:, :2], obs["environment_state"][:, :3]], axis=1)
            obs, reward, terminated, truncated, info = env.step(expert.act(raw))
            if truncated.all():
                break
        assert truncated.all() and not terminated.any()
        assert env.call("_max_episode_steps")[0] == task.spec.horizon
        # LeRobot's vector envs reset a finished episode in the same step: its last info is final_info.
        assert info["final_info"]["is_success"].all(), info["final_info"]
    finally:
        env.close()
