"""`pst.deploy`: a `PolicyRunner` acting one step at a time takes exactly the actions the batched
`pst.eval.rollout` takes on the same env from the same start; observations that do not match the
checkpoint's layout are refused with the field named; `pst serve` answers a `RemotePolicy` over
loopback with the in-process actions."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from pst.cli import main
from pst.deploy import PolicyRunner, RemotePolicy, check_observation
from pst.eval.rollout import rollout
from pst.tasks import get_task
from pst.train import Agent
from pst.transforms.observation import Observation
from pst.transforms.problem_space import ProblemSpace

from tests.policy_server import free_port, running_server

HORIZON = 25
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module", autouse=True)
def _one_thread():
    # Tiny networks: a second thread only waits for the first on a loaded 2-core machine.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def pusht():
    return get_task("rust-pusht")


class RecordingEnv:
    """A batch env that remembers every action it was stepped with."""

    def __init__(self, env):
        self.env, self.actions = env, []
        self.num_envs = env.num_envs

    def reset(self):
        return self.env.reset()

    def step(self, actions):
        self.actions.append(np.array(actions[0]))
        return self.env.step(actions)

    def close(self):
        self.env.close()


def _rollout_actions(checkpoint, pusht, inits) -> np.ndarray:
    env = RecordingEnv(pusht.make_batch_env(inits))
    try:
        rollout(Agent.from_checkpoint(checkpoint, device="cpu"), env, HORIZON)
    finally:
        env.close()
    return np.array(env.actions)


def _runner_actions(policy, pusht, inits) -> np.ndarray:
    env = pusht.make_batch_env(inits)
    policy.reset()
    actions = []
    try:
        obs = env.reset()
        for _ in range(HORIZON):
            actions.append(policy.act(obs[0]))
            obs, _, _ = env.step(actions[-1][None])
    finally:
        env.close()
    return np.array(actions)


@pytest.mark.parametrize("which", ["mlp_checkpoint", "dp_checkpoint"])
def test_runner_takes_the_rollouts_actions_step_for_step(which, request, pusht):
    checkpoint = request.getfixturevalue(which)
    inits = pusht.sample_initial_states("ood", 1, 7)
    expected = _rollout_actions(checkpoint, pusht, inits)
    runner = PolicyRunner(checkpoint, device="cpu")
    got = _runner_actions(runner, pusht, inits)
    assert got.shape == expected.shape == (HORIZON, 2)
    np.testing.assert_array_equal(got, expected)
    # reset() starts the episode over: the same actions again, noise included.
    np.testing.assert_array_equal(_runner_actions(runner, pusht, inits), expected)
    n_exec = runner.agent.n_action_steps
    summary = runner.latency.summary()
    assert summary["calls"] == 2 * HORIZON
    assert summary["inference_calls"] == 2 * -(-HORIZON // n_exec)
    assert 0 < runner.latency.p50 <= runner.latency.p99


def test_runner_overrides_the_checkpoints_sampling(dp_checkpoint, mlp_checkpoint):
    runner = PolicyRunner(dp_checkpoint, device="cpu", num_inference_steps=2, sampler="ddpm")
    assert (runner.info()["sampler"], runner.info()["num_inference_steps"]) == ("ddpm", 2)
    with pytest.raises(ValueError, match="only a diffusion policy denoises"):
        PolicyRunner(mlp_checkpoint, device="cpu", num_inference_steps=16)


def _good() -> dict:
    return {"ee": [700.0, 650.0, 0.0], "entities": {"block": [760.0, 700.0, 0.3]}, "targets": {"goal": [750.0, 750.0]}}


@pytest.mark.parametrize(
    "change, message",
    [
        (
            lambda o: o["entities"].update(cube=[1.0, 2.0, 3.0]),
            r"observation.entities: .*\['block'\]; unknown \['cube'\]",
        ),
        (lambda o: o["entities"].pop("block"), r"observation.entities: .*missing \['block'\]"),
        (lambda o: o.update(ee=[1.0, 2.0]), r"observation.ee: expected shape \(3,\) \(x, y, theta\), got \(2,\)"),
        (lambda o: o["targets"].update(goal=[1.0, float("nan")]), r"observation.targets\['goal'\]: non-finite value"),
        (lambda o: o["entities"].update(block="far"), r"observation.entities\['block'\]: expected numbers"),
        (lambda o: o.update(joints=[0.0]), r"observation: unknown fields \['joints'\]"),
        (lambda o: o.pop("ee"), r"observation.ee: missing"),
    ],
)
def test_runner_refuses_a_named_observation_naming_the_field(mlp_checkpoint, change, message):
    runner = PolicyRunner(mlp_checkpoint, device="cpu")
    observation = _good()
    change(observation)
    with pytest.raises(ValueError, match=message):
        runner.act(observation)
    # A refused observation leaves the runner as it was: the next good one is its first step.
    assert runner.latency.calls == 0
    assert runner.act(_good()).shape == (2,)


def test_runner_refuses_an_observation_of_another_layout(mlp_checkpoint):
    runner = PolicyRunner(mlp_checkpoint, device="cpu")
    good = Observation(np.array([1.0, 2.0, 0.0]), np.zeros((1, 3)), np.zeros((1, 2)), np.zeros(0))
    assert runner.act(good).shape == (2,)
    with pytest.raises(ValueError, match=r"observation.entities: expected shape \(1, 3\) \(1 entities \['block'\]"):
        runner.act(Observation(good.ee, np.zeros((2, 3)), good.targets, good.extras))
    with pytest.raises(ValueError, match=r"observation.ee: expected shape \(3,\)"):
        runner.act(Observation(np.zeros(7), good.entities, good.targets, good.extras))
    with pytest.raises(ValueError, match=r"observation.entities: non-finite value at index \(0, 2\)"):
        runner.act(Observation(good.ee, np.array([[1.0, 2.0, np.inf]]), good.targets, good.extras))
    with pytest.raises(ValueError, match=r"observation.extras: expected shape \(0,\)"):
        runner.act(Observation(good.ee, good.entities, good.targets, np.zeros(1)))
    with pytest.raises(ValueError, match="observation: expected a pst.transforms.Observation or a mapping"):
        runner.act([1.0, 2.0, 0.0])


def test_se3_quaternions_must_be_unit():
    space = ProblemSpace(kind="T1", dim=3, frame="full", action="absolute", entity_names=("cube",), rotation="quat")
    pose = [0.1, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0]
    obs = check_observation({"ee": pose, "entities": {"cube": pose}}, space)
    assert obs.entities.shape == (1, 7) and obs.targets.shape == (0, 3) and obs.extras.shape == (0,)
    with pytest.raises(ValueError, match=r"observation.entities\['cube'\]: quaternion .* norm 2, expected 1"):
        check_observation({"ee": pose, "entities": {"cube": pose[:3] + [2.0, 0.0, 0.0, 0.0]}}, space)


def test_serve_answers_a_remote_policy_with_the_in_process_actions(mlp_checkpoint, pusht):
    inits = pusht.sample_initial_states("id", 1, 3)
    expected = _runner_actions(PolicyRunner(mlp_checkpoint, device="cpu"), pusht, inits)
    with running_server(PolicyRunner(mlp_checkpoint, device="cpu")) as server:
        with RemotePolicy(server.address, timeout_s=60) as remote:
            assert remote.info["entities"] == ["block"] and remote.info["action_dim"] == 2
            np.testing.assert_array_equal(_runner_actions(remote, pusht, inits), expected)
            with pytest.raises(ValueError, match=r"observation.entities: .*missing \['block'\]"):
                remote.act({"ee": [1.0, 2.0, 0.0], "targets": {"goal": [750.0, 750.0]}})
            # The server goes on after a refusal.
            assert remote.act(_good()).shape == (2,)


def test_remote_policy_times_out_without_a_server():
    with pytest.raises(TimeoutError, match="no reply within 0.2 s"):
        RemotePolicy(f"tcp://127.0.0.1:{free_port()}", timeout_s=0.2)


def test_pst_serve_refuses_bad_arguments_in_one_line(tmp_path, capsys):
    assert main(["serve", str(tmp_path / "none.pt")]) == 2
    assert (
        capsys.readouterr().err.strip()
        == f"pst: error: checkpoint: {tmp_path / 'none.pt'} is not a file; give a training run's last.pt"
    )
    assert main(["serve", str(tmp_path), "--port", "70000"]) == 2
    assert "--port: expected 1..65535, got 70000" in capsys.readouterr().err


@pytest.mark.slow
def test_pst_serve_command_answers_and_stops_on_ctrl_c(mlp_checkpoint):
    address = f"tcp://127.0.0.1:{free_port()}"
    env = {**os.environ, "PYTHONPATH": str(ROOT / "python")}
    command = [
        sys.executable,
        "-m",
        "pst",
        "serve",
        mlp_checkpoint,
        "--port",
        address.rsplit(":", 1)[1],
        "--device",
        "cpu",
    ]
    server = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # ZeroMQ queues the request until the server has bound its socket.
        with RemotePolicy(address, timeout_s=300) as remote:
            assert remote.info["policy"] == "mlp" and remote.info["space"] == "T2"
            remote.reset()
            assert np.isfinite(remote.act(_good())).all()
    finally:
        server.send_signal(signal.SIGINT)
        out, err = server.communicate(timeout=300)
    assert server.returncode == 0, err
    assert f"on {address}" in out and "stopped after 3 requests" in out
