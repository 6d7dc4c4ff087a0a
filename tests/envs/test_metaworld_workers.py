"""Resource handling of the Meta-World evaluation: one compiled model per process, copied per
env; the parent's torch threads limited while worker processes occupy the cores."""

from __future__ import annotations

import os

import numpy as np
import torch
from pst.envs.metaworld.assembly import MetaWorldAssemblyEnv
from pst.envs.metaworld.pickplace import MetaWorldPickPlaceEnv
from pst.envs.process_pool import ProcessBatchEnv


def test_envs_own_copies_of_the_compiled_model():
    a, b = MetaWorldPickPlaceEnv(), MetaWorldPickPlaceEnv()
    assert a.model is not b.model
    a.model.site("goal").pos = (0.0, 0.0, 0.0)
    np.testing.assert_array_equal(b.model.site("goal").pos, (0.1, 0.8, 0.2))
    # A copy of the cached compile is still the cube model, not the stock cylinder.
    assert b.model.geom("objGeom").type == 6  # mjGEOM_BOX
    c = MetaWorldAssemblyEnv()
    assert c.model.nbody != b.model.nbody


def test_parent_torch_threads_are_limited_while_workers_run_and_restored_after():
    before = torch.get_num_threads()
    cores = len(os.sched_getaffinity(0))
    with ProcessBatchEnv(MetaWorldPickPlaceEnv, [{"object_pose": (0.0, 0.5)}] * cores):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before
