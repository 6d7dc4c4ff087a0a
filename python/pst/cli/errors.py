"""How `pst` and `train.py` end on a mistake: one line on stderr that names the argument or file
and what to do, never a traceback. Exit status 2 for a usage error (a bad argument, a file whose
content is not what it should be), 1 for a failure (a file that cannot be read or written, no
display, out of memory). `--debug` or `PST_DEBUG=1` shows the traceback instead.
"""

from __future__ import annotations

import errno
import os
import sys
from collections.abc import Callable

DEBUG_ENV = "PST_DEBUG"
"""Set to 1 to see the traceback of an error (as `--debug` does)."""


class UsageError(ValueError):
    """A mistake in the command line itself: exit status 2."""


_HINTS = {
    errno.ENOENT: "check the path",
    errno.EACCES: "check its permissions, or choose another location",
    errno.EPERM: "check its permissions, or choose another location",
    errno.EROFS: "the file system is read-only; choose another location",
    errno.ENOSPC: "the disk is full; free some space or choose another location",
    errno.EISDIR: "give a file, not a directory",
    errno.ENOTDIR: "a part of the path is a file, not a directory",
}


def debug_requested(flag: bool = False) -> bool:
    """`--debug`, or `PST_DEBUG` set to anything but empty or 0."""
    return flag or os.environ.get(DEBUG_ENV, "") not in ("", "0")


def report_errors(
    prog: str, work: Callable[[], int], *, paths: dict[str, object] | None = None, debug: bool = False
) -> int:
    """Run `work` and return its exit status; an error becomes one line on stderr.

    `paths` maps argument names (`--out`, `dataset`) to the paths they hold, so that an
    OSError about a file names the argument that gave it. Exit status: 2 for a ValueError (a
    bad argument, or a file whose content is wrong: the message names it), 1 for an OSError,
    MemoryError or RuntimeError (no display, training diverged), 130 for Ctrl-C. Any other
    exception is a bug: one line too, with the hint to re-run with --debug. With `debug`,
    every error propagates with its traceback.
    """
    by_path = {os.path.abspath(str(v)): k for k, v in (paths or {}).items() if v is not None}
    try:
        return work()
    except BrokenPipeError:
        # `pst info ... | head`: the reader left; say nothing more, and keep Python's exit-time
        # flush from raising again on the closed pipe.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as err:
        if debug:
            raise
        if isinstance(err, ValueError):
            message, status = str(err), 2
        elif isinstance(err, OSError) and err.filename is not None:
            arg = by_path.get(os.path.abspath(str(err.filename)))
            hint = _HINTS.get(err.errno or 0)
            message = f"{arg + ': ' if arg else ''}{err.filename}: {err.strerror or err}{'; ' + hint if hint else ''}"
            status = 1
        elif isinstance(err, (OSError, MemoryError, RuntimeError)):
            message, status = f"{err}" or type(err).__name__, 1
        else:
            message, status = f"unexpected {type(err).__name__}: {err} (re-run with --debug for the traceback)", 1
        print(f"{prog}: error: {message}", file=sys.stderr)
        return status
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
