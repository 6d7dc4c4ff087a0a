"""Wall time of evaluating PushT's 500 fixed starts (100 ID + 400 OOD) with the MLP, batched,
and where the time goes (env stepping, policy network, problem-space transforms).

The MLP has the paper's architecture, briefly trained (so that it pushes the T as a trained
policy does: the simulator's cost depends on contacts). The baseline in the same process is
the unbatched loop the peers run, one episode at a time through the same env and agent, over
a few episodes and extrapolated to 500.

    python benches/bench_eval.py [--demos 40] [--epochs 3] [--sequential 4] [--threads 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch
from pst.eval.rollout import rollout
from pst.eval.sets import make_eval_sets
from pst.policies import MLPConfig
from pst.tasks import get_task
from pst.train import Agent, TrainConfig, train


class TimedSpace:
    """Delegates to a ProblemSpace and adds up the seconds of the calls an agent makes."""

    def __init__(self, space):
        self._space, self.seconds = space, 0.0

    def __getattr__(self, name):
        return getattr(self._space, name)

    def _timed(self, fn, *args):
        t = time.perf_counter()
        out = fn(*args)
        self.seconds += time.perf_counter() - t
        return out

    def transform_obs(self, obs):
        return self._timed(self._space.transform_obs, obs)

    def inverse_action(self, obs, pred):
        return self._timed(self._space.inverse_action, obs, pred)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--demos", type=int, default=40, help="demonstrations to train the benchmark's MLP on")
    p.add_argument("--epochs", type=int, default=3, help="training epochs of the benchmark's MLP")
    p.add_argument("--sequential", type=int, default=4, help="episodes of the one-at-a-time baseline")
    p.add_argument("--threads", type=int, default=torch.get_num_threads(), help="torch intra-op threads")
    p.add_argument("--space", default="T2", choices=("P", "T1", "T2"), help="problem space of the MLP")
    p.add_argument(
        "--checkpoint",
        type=Path,
        default=None,
        help="evaluate this trained checkpoint (e.g. runs/.../train/T2/seed0/last.pt, an MLP or a "
        "Diffusion Policy) instead of briefly training an MLP",
    )
    p.add_argument(
        "--inference-steps",
        type=int,
        default=None,
        help="denoising steps of a Diffusion Policy checkpoint (default: the checkpoint's)",
    )
    args = p.parse_args()
    torch.set_num_threads(args.threads)

    task = get_task("rust-pusht")
    sets = make_eval_sets(task, task.spec.n_eval_id, task.spec.n_eval_ood, seed=1000)
    if args.checkpoint is not None:
        agent = Agent.from_checkpoint(args.checkpoint, device="cpu", num_inference_steps=args.inference_steps)
        cfg = agent.policy.config
        kind = (
            f"MLP {cfg.hidden_layers}x{cfg.hidden_dim}"
            if cfg.type == "mlp"
            else f"DP {cfg.n_layers}x{cfg.d_model}, {cfg.sampler.upper()} {cfg.num_inference_steps} steps"
        )
        trained = f"checkpoint {args.checkpoint}"
    else:
        space = task.problem_space(args.space, None, 1, 1)
        with tempfile.TemporaryDirectory() as tmp:
            episodes = task.collect_demos(args.demos, seed=0)
            cfg = TrainConfig(policy=MLPConfig(), epochs=args.epochs, batch_size=256)
            result = train(cfg, episodes, space, Path(tmp), seed=0, device="cpu", progress=False)
            agent = Agent.from_checkpoint(result.checkpoint, device="cpu")
        trained = f"{args.epochs} epochs on {args.demos} demos"
        kind = "MLP 5x512"
    agent.space = TimedSpace(agent.space)

    n = len(sets.inits)
    env = task.make_batch_env(sets.inits)
    t0 = time.perf_counter()
    res = rollout(agent, env, task.spec.horizon)
    wall = time.perf_counter() - t0
    env.close()
    transforms = agent.space.seconds
    network = res.seconds["policy"] - transforms
    other = wall - res.seconds["env"] - res.seconds["policy"]

    agent.space.seconds = 0.0
    t0 = time.perf_counter()
    for i in range(args.sequential):
        one = task.make_batch_env(sets.inits[i : i + 1])
        rollout(agent, one, task.spec.horizon)
        one.close()
    seq = (time.perf_counter() - t0) / args.sequential * n

    print(
        f"rust-pusht, {kind} in {agent.space.kind} ({trained}), "
        f"{n} episodes x {task.spec.horizon} steps, torch threads {torch.get_num_threads()}"
    )
    print(f"  batched (all {n} at once)   {wall:8.2f} s   {n * task.spec.horizon / wall:9.0f} env-steps/s")
    print(f"    env stepping              {res.seconds['env']:8.2f} s   {res.seconds['env'] / wall:6.1%}")
    print(f"    policy network            {network:8.2f} s   {network / wall:6.1%}")
    print(f"    problem-space transforms  {transforms:8.2f} s   {transforms / wall:6.1%}")
    print(f"    rollout bookkeeping       {other:8.2f} s   {other / wall:6.1%}")
    print(f"  one episode at a time       {seq:8.2f} s   (from {args.sequential} episodes, extrapolated to {n})")
    print(f"  ratio sequential/batched    {seq / wall:8.1f}x")
    print(f"  final reward mean {res.final_reward.mean():.1f}, success {res.success.mean():.2f}")


if __name__ == "__main__":
    main()
