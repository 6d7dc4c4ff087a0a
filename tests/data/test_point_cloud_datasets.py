"""A point-cloud run's datasets hold the state, not the clouds: the cloud of every step is
regenerated bit for bit from a dataset read back (docs/POINT_CLOUDS.md, "Datasets")."""

from __future__ import annotations

import numpy as np
from pst.data.dataset import read_dataset
from pst.data.windows import make_dataset
from pst.tasks import get_task
from pst.transforms.point_clouds import PointCloudSpace, PushTSensor


def test_clouds_regenerate_exactly_from_a_recorded_dataset(tmp_path):
    task = get_task("rust-pusht")
    episodes = task.record_demos(3, 0, tmp_path / "demos.mcap")
    back = read_dataset(tmp_path / "demos.mcap").episodes
    for kind in ("P", "T2"):
        space = PointCloudSpace.of(task.problem_space(kind, 150.0 if kind == "T2" else None, 1, 1), PushTSensor(32))
        a, b = make_dataset(episodes, space), make_dataset(back, space)
        np.testing.assert_array_equal(a.x, b.x)
        # The clouds are noisy and differ from step to step: the match is not one of constants.
        clouds = a.x[:, -32 * 4 :].reshape(len(a.x), 32, 4)
        assert len(np.unique(clouds[:, 0, 0])) > len(a.x) // 2
