"""aloha-pusht's scripted expert run as a policy on the default profile's evaluation starts (100 ID
+ 450 OOD, `EVAL_SEED`) and scored as a trained policy is: success and distances
at the last of the 300 steps, the paper's real-world table (docs/ALOHA_PUSHT.md's expert row).

    python scripts/aloha_expert_eval.py
"""

from __future__ import annotations

import time

import numpy as np
from pst.envs import aloha_pusht as E
from pst.eval.records import episode_records
from pst.eval.report import real_world_markdown
from pst.eval.rollout import rollout
from pst.eval.sets import EVAL_SEED, make_eval_sets
from pst.tasks import get_task


class ExpertPolicy:
    """`pst.eval.rollout.Policy` of the stateless expert: the latest observation, one action."""

    history = 1
    n_action_steps = 1

    def act(self, obs_history):
        return E.expert(obs_history[:, -1])[:, None]


def main():
    task = get_task("aloha-pusht")
    sets = make_eval_sets(task, 100, 450, EVAL_SEED)
    t0 = time.time()
    env = task.make_batch_env(sets.inits)
    try:
        result = rollout(ExpertPolicy(), env, task.spec.horizon)
    finally:
        env.close()
    recs = episode_records(
        result, sets, task.ood_distance(sets.inits), space="expert", lam=None, policy="expert", seed=0
    )
    for split in ("id", "ood"):
        rows = [r for r in recs if r["split"] == split]
        print(split, len(rows), "success at the last step", np.mean([r["success"] for r in rows]))
    print(real_world_markdown(recs))
    print(f"{time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
