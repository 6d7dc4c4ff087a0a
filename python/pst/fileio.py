"""Atomic file writes: every dataset, checkpoint and result file goes through `write_atomic`."""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any


def write_atomic(
    path: str | os.PathLike,
    write: Callable[[IO[bytes]], None],
    *,
    before_replace: Callable[[], None] | None = None,
) -> Path:
    """Call `write(f)` on a temporary file next to `path`, then rename it onto `path`.

    A reader never sees a half-written file, and an interrupted run leaves the old one intact.
    `before_replace` runs once the new file is complete and synced, just before the rename
    (a checkpoint rotates the old file there). An OSError of the file system (a read-only
    or missing directory, a full disk) names `path`, never the hidden temporary file.
    """
    path = Path(path)
    # Opened by name rather than with mkstemp so that the file gets the umask's permissions, not 0600.
    tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "xb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        if before_replace is not None:
            before_replace()
        os.replace(tmp, path)
    except BaseException as err:
        tmp.unlink(missing_ok=True)
        if (
            isinstance(err, OSError)
            and err.filename in (str(tmp), str(path.parent), str(path))
            and err.errno is not None
        ):
            raise type(err)(err.errno, err.strerror, str(path)) from err
        raise
    return path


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
