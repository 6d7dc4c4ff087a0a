"""Atomic file writes: every dataset, checkpoint and result file goes through `write_atomic`,
every folder a command creates (a LeRobot export) through `atomic_folder`.

A write goes to a hidden temporary beside its target, named `.NAME.PID.HEX.tmp`, and is renamed
onto it once complete and synced. A process killed mid-write (`kill -9`, the OOM killer) leaves
that temporary behind; the next write to the same target removes it, once the process named in it
is gone (on this machine: the PID is read as a local one).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
import shutil
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import IO, Any


def _temp_path(path: Path) -> Path:
    return path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"


def process_alive(pid: int) -> bool:
    """Whether process `pid` of this machine is alive: it exists and is not a zombie (an orphan
    whose exit nobody collected still has a PID until then). This process counts as alive."""
    if pid == os.getpid():
        return True
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's
    except OverflowError:
        return False  # no PID at all
    try:
        # /proc/PID/stat: "PID (COMM) STATE ...", COMM may hold spaces and parentheses.
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except (OSError, IndexError):
        return True  # no /proc (macOS): os.kill's answer stands
    return state not in ("Z", "X")


def remove_stale_temps(path: str | os.PathLike) -> list[Path]:
    """Delete the temporaries (files or folders) that writes to `path` left beside it when their
    process was killed; returns what was removed. A temporary of a live process is kept: it
    is being written."""
    path = Path(path)
    pattern = re.compile(rf"\.{re.escape(path.name)}\.(\d+)(?:\.[0-9a-f]+)?\.tmp")
    removed = []
    try:
        candidates = list(path.parent.iterdir())
    except OSError:
        return removed
    for candidate in candidates:
        match = pattern.fullmatch(candidate.name)
        if match is None or process_alive(int(match.group(1))):
            continue
        if candidate.is_dir() and not candidate.is_symlink():
            shutil.rmtree(candidate, ignore_errors=True)
        else:
            candidate.unlink(missing_ok=True)
        removed.append(candidate)
    return removed


def _sync_folder(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _named_error(err: OSError, tmp: Path, path: Path) -> OSError | None:
    """`err` naming `path` (or the same place inside it) instead of the temporary `tmp`, or None
    when `err` is about another file."""
    if err.errno is None:
        return None
    name = None if err.filename is None else Path(os.fsdecode(err.filename))
    if name is None or name in (tmp, path, path.parent):
        shown = path
    elif tmp in name.parents:
        shown = path / name.relative_to(tmp)
    else:
        return None
    return type(err)(err.errno, err.strerror, str(shown))


def write_atomic(
    path: str | os.PathLike,
    write: Callable[[IO[bytes]], None],
    *,
    before_replace: Callable[[], None] | None = None,
) -> Path:
    """Call `write(f)` on a temporary file next to `path`, then rename it onto `path`.

    A reader never sees a half-written file, and an interrupted run leaves the old one intact.
    The file is synced before the rename and its folder after it, so a power loss leaves the old
    file or the new one. `before_replace` runs once the new file is complete and synced, just
    before the rename (a checkpoint rotates the old file there). An OSError of the file system
    (a read-only or missing directory, a full disk) names `path`, never the hidden temporary file.
    """
    path = Path(path)
    # Opened by name rather than with mkstemp so that the file gets the umask's permissions, not 0600.
    tmp = _temp_path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(path)
        with open(tmp, "xb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        if before_replace is not None:
            before_replace()
        os.replace(tmp, path)
        _sync_folder(path.parent)
    except BaseException as err:
        tmp.unlink(missing_ok=True)
        named = _named_error(err, tmp, path) if isinstance(err, OSError) else None
        if named is not None:
            raise named from err
        raise
    return path


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike) -> Iterator[Path]:
    """Build a folder to appear at `path` all at once: yields a temporary folder beside it to
    fill; when the block ends without error, every file and folder in it is synced and it is
    renamed onto `path`, which must then be absent or an empty folder. On an error the temporary
    is removed and `path` left as it was; an OSError inside it names the place under `path`."""
    path = Path(path)
    tmp = _temp_path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(path)
        tmp.mkdir()
        yield tmp
        for folder, _, files in os.walk(tmp):
            for name in files:
                fd = os.open(os.path.join(folder, name), os.O_RDONLY)
                try:
                    os.fsync(fd)
                finally:
                    os.close(fd)
            _sync_folder(Path(folder))
        if path.is_dir() and not path.is_symlink():
            path.rmdir()
        os.replace(tmp, path)
        _sync_folder(path.parent)
    except BaseException as err:
        shutil.rmtree(tmp, ignore_errors=True)
        named = _named_error(err, tmp, path) if isinstance(err, OSError) else None
        if named is not None:
            raise named from err
        raise


def refuse_input_as_output(
    out: str | os.PathLike, inputs: Mapping[str, str | os.PathLike], *, arg: str = "--out"
) -> None:
    """Raise ValueError naming `arg` when writing `out` would destroy an input: `out` is one of
    `inputs` (by any name: a symlink, a hard link, `./x`), lies inside one (a folder input), or
    holds one (`out` a folder that would be replaced). `inputs` maps argument names to paths."""
    target = Path(out).resolve()
    for name, value in inputs.items():
        source = Path(value).resolve()
        same = target == source
        if not same and target.exists() and source.exists():
            same = os.path.samefile(target, source)
        if same:
            where = "is"
        elif source in target.parents:
            where = "lies inside"
        elif target in source.parents:
            where = "holds"
        else:
            continue
        raise ValueError(
            f"{arg}: {out} {where} the input {name} ({value}); writing it would destroy the input: choose another path"
        )


def read_json(
    path: str | os.PathLike,
    what: str = "JSON file",
    *,
    expect: type | None = None,
    hint: str = "delete it to start afresh",
) -> Any:
    """The JSON document at `path` (of type `expect`, if given). A file that is not one raises
    ValueError naming it, saying what it is (`what`) and what to do (`hint`)."""
    path = Path(path)
    try:
        payload = json.loads(path.read_bytes())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: damaged {what}, not valid JSON ({err}); {hint}") from None
    if expect is not None and not isinstance(payload, expect):
        raise ValueError(
            f"{path}: damaged {what}, a JSON {type(payload).__name__} where a {expect.__name__} belongs; {hint}"
        )
    return payload


def write_json_atomic(path: str | os.PathLike, payload: Any) -> Path:
    """Write `payload` as indented, strict JSON (NaN refused), atomically."""
    data = (json.dumps(payload, indent=1, allow_nan=False) + "\n").encode()
    return write_atomic(path, lambda f: f.write(data))


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write `text` as UTF-8, atomically."""
    data = text.encode()
    return write_atomic(path, lambda f: f.write(data))


def save_figure(fig, path: str | os.PathLike, dpi: int = 120) -> Path:
    """Save a matplotlib figure as PNG, atomically, and close it."""
    import io

    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return write_atomic(path, lambda f: f.write(buf.getvalue()))
