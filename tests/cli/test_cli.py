"""The `pst` command: every option documented, `info` on good and damaged files, `collect` end to end."""

from __future__ import annotations

import argparse
import subprocess
import sys

import numpy as np
import pytest
from pst.cli import build_parser, main
from pst.data.dataset import Layout, read_dataset, write_dataset
from pst.data.episode import Episode
from pst.transforms.observation import Observation


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


def test_every_option_of_every_subcommand_has_help():
    subcommands = _subparsers(build_parser())
    assert {"collect", "teleop", "info"} <= set(subcommands)
    for name, sub in subcommands.items():
        assert sub.description, name
        for action in sub._actions:
            assert action.help and action.help.strip(), f"pst {name} {action.option_strings or action.dest}"


def test_python_dash_m_runs_the_command():
    out = subprocess.run([sys.executable, "-m", "pst", "--help"], capture_output=True, text=True, check=True).stdout
    assert "collect" in out and "teleop" in out and "info" in out


def test_info_prints_metadata_and_each_episode(tmp_path, capsys):
    layout = Layout("SE2", ("block",), ("goal",), (), ("x", "y"), ("x", "y", "theta"), 0.1)
    episodes = [
        Episode(
            Observation(np.zeros((T, 3)), np.zeros((T, 1, 3)), np.zeros((T, 1, 2)), np.zeros((T, 0))),
            np.zeros((T, 2)),
            -np.arange(1.0, T + 1),
            np.array([800.0, 760.0, 0.5]),
            T == 4,
        )
        for T in (4, 9)
    ]
    path = write_dataset(
        tmp_path / "d.mcap",
        episodes,
        layout=layout,
        task="rust-pusht",
        params={"horizon": 300},
        seed=7,
        source="scripted expert",
    )
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "rust-pusht" in out and "seed 7" in out and "scripted expert" in out and "'horizon': 300" in out
    assert "2 episodes, 13 steps, success 50.0%, mean length 6.5" in out
    lines = [line.split() for line in out.splitlines() if line.strip().startswith(("0 ", "1 "))]
    assert lines == [["0", "4", "True", "-4", "800,", "760,", "0.5"], ["1", "9", "False", "-9", "800,", "760,", "0.5"]]


def test_info_on_a_damaged_file_is_one_line_naming_it(tmp_path, capsys):
    path = tmp_path / "broken.mcap"
    path.write_bytes(b"\x89MCAP0\r\n truncated")
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pst: error: ") and str(path) in err and "Traceback" not in err


def test_unknown_env_is_refused_by_the_parser(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["collect", "--env", "nope", "--out", "x.mcap"])
    assert exit_.value.code == 2 and "invalid choice" in capsys.readouterr().err


def test_collect_writes_a_readable_dataset(tmp_path, capsys):
    out = tmp_path / "demos.mcap"
    assert main(["collect", "--env", "rust-pusht", "--demos", "3", "--seed", "4", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "3 episodes" in printed and "success" in printed and "mean length" in printed and str(out) in printed
    data = read_dataset(out)
    assert len(data.episodes) == 3
    assert (data.metadata.task, data.metadata.seed, data.metadata.source) == ("rust-pusht", 4, "scripted expert")
    assert data.metadata.params["horizon"] >= 300
    for e in data.episodes:
        assert e.obs.ee.shape == (len(e), 3) and e.actions.shape == (len(e), 2)
        # Every episode starts with the agent at the target, the T on the ID torus.
        np.testing.assert_allclose(e.obs.ee[0, :2], [750.0, 750.0])
        assert 32.0 <= np.hypot(*(e.init[:2] - 750.0)) <= 180.0
    # The same seed collects the same demonstrations.
    again = tmp_path / "again.mcap"
    assert main(["collect", "--env", "rust-pusht", "--demos", "3", "--seed", "4", "--out", str(again)]) == 0
    for a, b in zip(data.episodes, read_dataset(again).episodes):
        np.testing.assert_array_equal(a.actions, b.actions)
