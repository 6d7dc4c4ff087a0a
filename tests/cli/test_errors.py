"""A CLI mistake is one line naming the argument or file, exit status 2 or 1, never a traceback.

Before (issue 11, defect 5), CLI mistakes printed tracebacks: `pst info missing.mcap`
(FileNotFoundError), `--out` in a read-only directory (a PermissionError naming the hidden
temporary file), `pst collect --seed -1` (an OverflowError from deep inside), `train.py`'s
resume refusal (traceback, rc 1), a damaged dataset cache or `run_config.json` (JSON errors
without the file). Each is now one line on stderr naming the argument or file and what to
do; exit status 2 for usage errors, 1 for failures; `--debug` or `PST_DEBUG=1` shows the
traceback.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest
from pst.cli import main
from pst.fileio import write_text_atomic

ROOT = Path(__file__).resolve().parents[2]


def _train_py():
    spec = importlib.util.spec_from_file_location("train_py", ROOT / "train.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main


def _read_only_dir(tmp_path: Path) -> Path:
    """A directory in which creating a file fails with EACCES: a chmod-ed one, or for root
    (whom permissions do not stop) sysfs, which refuses new files to everyone."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        (ro / "probe").open("xb").close()
    except PermissionError:
        return ro
    (ro / "probe").unlink()
    return Path("/sys")


def _one_line(err: str, *needles: str) -> None:
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, (needle, err)


def test_info_on_a_missing_file_is_a_usage_error_naming_it(tmp_path, capsys):
    missing = tmp_path / "missing.mcap"
    assert main(["info", str(missing)]) == 2
    _one_line(capsys.readouterr().err, "pst: error: dataset:", str(missing), "does not exist")
    assert main(["info", str(tmp_path)]) == 2
    _one_line(capsys.readouterr().err, "is a directory")


def test_the_process_prints_one_line_and_exits_2(tmp_path):
    child = subprocess.run(
        [sys.executable, "-m", "pst", "info", str(tmp_path / "missing.mcap")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert child.returncode == 2
    _one_line(child.stderr, "missing.mcap")


def test_out_in_a_read_only_directory_names_out_not_the_temporary_file(tmp_path, capsys):
    out = _read_only_dir(tmp_path) / "demos.mcap"
    assert main(["collect", "--env", "rust-pusht", "--demos", "1", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    _one_line(err, f"pst: error: --out: {out}: Permission denied", "choose another location")
    assert ".tmp" not in err and ".probe" not in err and not out.exists()


def test_write_atomic_names_the_target_when_its_directory_refuses(tmp_path):
    target = _read_only_dir(tmp_path) / "x.json"
    with pytest.raises(PermissionError) as err:
        write_text_atomic(target, "{}")
    assert err.value.filename == str(target) and ".tmp" not in str(err.value)


@pytest.mark.parametrize("command", ["collect", "teleop"])
@pytest.mark.parametrize("seed", ["-1", "18446744073709551616", "1.5"])
def test_a_bad_seed_is_refused_by_the_parser_naming_it(tmp_path, capsys, command, seed):
    args = [command, "--env", "rust-pusht", "--out", str(tmp_path / "x.mcap"), "--seed", seed]
    with pytest.raises(SystemExit) as exit_:
        main(args)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "argument --seed" in err and "Traceback" not in err and not (tmp_path / "x.mcap").exists()


def test_debug_and_pst_debug_show_the_traceback(tmp_path, monkeypatch):
    missing = str(tmp_path / "missing.mcap")
    with pytest.raises(ValueError, match="does not exist"):
        main(["--debug", "info", missing])
    monkeypatch.setenv("PST_DEBUG", "1")
    with pytest.raises(ValueError, match="does not exist"):
        main(["info", missing])
    child = subprocess.run(
        [sys.executable, "-m", "pst", "--debug", "info", missing], capture_output=True, text=True, timeout=300
    )
    assert child.returncode == 1 and "Traceback" in child.stderr


TINY_RUN = [
    "--env",
    "rust-pusht",
    "--spaces",
    "P",
    "--seeds",
    "1",
    "--epochs",
    "1",
    "--demos",
    "2",
    "--eval-id",
    "1",
    "--eval-ood",
    "1",
    "--device",
    "cpu",
]


def test_train_py_resume_refusal_is_one_line_with_status_2(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "run_config.json").write_text(json.dumps({"env": "rust-pusht", "policy": "diffusion"}))
    assert _train_py()([*TINY_RUN, "--out", str(out), "--data-dir", str(tmp_path / "data")]) == 2
    _one_line(capsys.readouterr().err, "train.py: error:", "another configuration", "--out")


def test_train_py_damaged_run_config_names_the_file_and_what_to_do(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "run_config.json").write_bytes(b'{"env": "rust-pu\x00\xff')
    assert _train_py()([*TINY_RUN, "--out", str(out), "--data-dir", str(tmp_path / "data")]) == 2
    err = capsys.readouterr().err
    _one_line(err, "train.py: error:", str(out / "run_config.json"), "damaged run configuration", "delete it")


def test_train_py_damaged_dataset_cache_names_the_file_and_says_to_delete_it(tmp_path, capsys):
    from pst.run import job
    from pst.run.config import make_run_config

    main_ = _train_py()
    data = tmp_path / "data"
    cfg = make_run_config(
        "rust-pusht",
        "mlp",
        "default",
        spaces=("P",),
        seeds=(0,),
        epochs=1,
        demos=2,
        eval_id=1,
        eval_ood=1,
        device="cpu",
        data_dir=str(data),
    )
    cache = job.dataset_path(cfg)
    cache.parent.mkdir(parents=True)
    cache.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 100)
    assert main_([*TINY_RUN, "--out", str(tmp_path / "run"), "--data-dir", str(data)]) == 2
    _one_line(capsys.readouterr().err, "train.py: error:", str(cache), "cached dataset", "delete it")


def test_train_py_unwritable_out_names_out(tmp_path, capsys):
    out = _read_only_dir(tmp_path) / "run"
    assert _train_py()([*TINY_RUN, "--out", str(out), "--data-dir", str(tmp_path / "data")]) == 1
    _one_line(capsys.readouterr().err, f"train.py: error: --out: {out}: ", "choose another location")


def test_train_py_debug_shows_the_traceback(tmp_path, monkeypatch):
    out = tmp_path / "run"
    out.mkdir()
    (out / "run_config.json").write_text("{}")
    with pytest.raises(ValueError, match="another configuration"):
        _train_py()([*TINY_RUN, "--out", str(out), "--data-dir", str(tmp_path / "data"), "--debug"])
    monkeypatch.setenv("PST_DEBUG", "1")
    with pytest.raises(ValueError, match="another configuration"):
        _train_py()([*TINY_RUN, "--out", str(out), "--data-dir", str(tmp_path / "data")])
