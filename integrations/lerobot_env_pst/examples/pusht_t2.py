"""End to end, small: pst's PushT demonstrations -> LeRobotDataset v3.0 (`pst export lerobot`) -> LeRobot's ACT trained
in pst's T2 through `lerobot-train` -> reloaded with its T2 steps -> `lerobot-eval` on pst's
OOD starts through the env plugin. It proves the wiring, not a result: a few hundred
optimiser steps on a few dozen demonstrations do not make a policy that pushes the T.

Run in the LeRobot venv (`make lerobot-env`), offline::

    HF_HUB_OFFLINE=1 .venv-lerobot/bin/python integrations/lerobot_env_pst/examples/pusht_t2.py --out /tmp/pst-lerobot

It writes, under `--out`: `demos.mcap` (pst's dataset), `lerobot/` (the v3.0 dataset), `init/`
(the untrained ACT with its T2 pipelines, what `lerobot-train --policy.path` starts from),
`train/` (lerobot-train's output; the policy in `train/checkpoints/last/pretrained_model`) and
`eval/eval_info.json` (lerobot-eval's). docs/LEROBOT.md explains each step.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

from lerobot.configs import FeatureType, NormalizationMode, PolicyFeature
from lerobot.policies import make_pre_post_processors
from lerobot.policies.act import ACTConfig, ACTPolicy
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE
from lerobot_env_pst import ProblemSpaceObservationStep, input_features, make_processors
from pst.data.lerobot import export_lerobot
from pst.tasks import get_task
from pst.transforms.locality import choose_lam, episode_distances

REPO_ID = "pst/rust-pusht"
CHUNK = 8
"""ACT's chunk: trained on 8-step chunks, executing 1 step per prediction (the T2 action step
maps a chunk back with the pose of the step that predicted it)."""


def make_initial_policy(task, episodes, lam: float, out: Path, state_names, env_names) -> None:
    """An untrained ACT whose pipelines carry pst's T2 steps, saved where `lerobot-train
    --policy.path` reads it."""
    space = task.problem_space("T2", lam, 1, CHUNK)
    config = ACTConfig(
        input_features=input_features(space),
        output_features={ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(space.action_dim,))},
        chunk_size=CHUNK,
        n_action_steps=1,
        dim_model=64,
        dim_feedforward=256,
        n_heads=4,
        n_encoder_layers=2,
        n_decoder_layers=1,
        device="cpu",
        push_to_hub=False,
        normalization_mapping={
            "VISUAL": NormalizationMode.MEAN_STD,
            "STATE": NormalizationMode.IDENTITY,
            "ENV": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        },
    )
    preprocessor, postprocessor = make_processors(config, space, state_names, env_names, episodes)
    ACTPolicy(config).save_pretrained(out)
    preprocessor.save_pretrained(out)
    postprocessor.save_pretrained(out)


def run(cmd: list[str]) -> None:
    print("+", " ".join(cmd), flush=True)
    # One torch thread: for this small a model, on a 2-core machine shared with other work, a
    # training step took 0.2-0.4 s on one thread and 2.4-11 s on two.
    subprocess.run(cmd, check=True, env={"OMP_NUM_THREADS": "1", **os.environ, "HF_HUB_OFFLINE": "1"})


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--out", type=Path, required=True, help="the folder to write everything into (replaced)")
    p.add_argument("--demos", type=int, default=50, help="expert demonstrations (ID starts, seed 0)")
    p.add_argument("--steps", type=int, default=300, help="lerobot-train's optimiser steps")
    p.add_argument("--episodes", type=int, default=10, help="lerobot-eval's episodes (pst's first OOD starts)")
    args = p.parse_args(argv)

    bin_dir = Path(sys.executable).parent
    if args.out.exists():
        shutil.rmtree(args.out)
    args.out.mkdir(parents=True)
    task = get_task("rust-pusht")
    episodes = task.record_demos(args.demos, 0, args.out / "demos.mcap")
    lam = choose_lam(episode_distances(episodes, task.layout.entities, task.layout.targets)).lam
    print(f"{len(episodes)} demonstrations, {sum(len(e.actions) for e in episodes)} steps; T2's lambda {lam:g} px")

    data = args.out / "lerobot"
    export_lerobot(args.out / "demos.mcap", data)
    info = json.loads((data / "meta" / "info.json").read_text())
    names = {k: info["features"][k]["names"] for k in (OBS_STATE, OBS_ENV_STATE)}
    print(f"LeRobotDataset {info['codebase_version']} at {data}: {info['total_episodes']} episodes")

    init = args.out / "init"
    make_initial_policy(task, episodes, lam, init, names[OBS_STATE], names[OBS_ENV_STATE])

    train = args.out / "train"
    run(
        [
            str(bin_dir / "lerobot-train"),
            f"--policy.path={init}",
            f"--dataset.repo_id={REPO_ID}",
            f"--dataset.root={data}",
            f"--output_dir={train}",
            f"--steps={args.steps}",
            "--batch_size=64",
            "--num_workers=0",
            f"--save_freq={args.steps}",
            "--log_freq=50",
            "--wandb.enable=false",
            "--policy.push_to_hub=false",
            "--policy.device=cpu",
        ]
    )
    trained = train / "checkpoints" / "last" / "pretrained_model"

    # Reload as lerobot-eval does: the T2 steps come back from the saved pipeline, fitted.
    policy = ACTPolicy.from_pretrained(trained)
    preprocessor, _ = make_pre_post_processors(policy.config, pretrained_path=str(trained))
    step = next(s for s in preprocessor.steps if isinstance(s, ProblemSpaceObservationStep))
    print(f"reloaded {trained}: {step.problem_space.kind}, lambda {step.problem_space.lam:g} px")

    run(
        [
            str(bin_dir / "lerobot-eval"),
            f"--policy.path={trained}",
            "--env.type=pst",
            "--env.split=ood",
            f"--eval.n_episodes={args.episodes}",
            f"--eval.batch_size={args.episodes}",
            "--seed=0",
            "--eval.use_async_envs=false",
            "--policy.device=cpu",
            f"--output_dir={args.out / 'eval'}",
        ]
    )
    overall = json.loads((args.out / "eval" / "eval_info.json").read_text())["overall"]
    print(f"lerobot-eval on pst's first {args.episodes} OOD starts: {json.dumps(overall)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
