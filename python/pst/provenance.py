"""What a training and a run record about the code and the machine that made them: package
versions, the platform, the CPU (its timings mean nothing without it) and pst's git commit."""

from __future__ import annotations

import platform
import subprocess
from pathlib import Path

CODE_KEYS = ("pst", "torch", "numpy", "python", "git", "native")
"""The keys of `versions` that name code; the others (platform, cpu) name the machine."""


def versions() -> dict[str, str]:
    """Versions of pst, torch, numpy and Python, the platform, the CPU (`pst.device.cpu_summary`),
    pst's git commit and the commit its native extension was built from (`native`: an extension
    left from another commit shows), as recorded in a training's run.json and checkpoint and in
    results.json (and report.md's Versions line)."""
    import numpy as np
    import torch

    import pst
    from pst.device import cpu_summary

    return {
        "pst": str(pst.__version__),
        "torch": str(torch.__version__),
        "numpy": str(np.__version__),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": cpu_summary(),
        "git": git_commit(),
        "native": native_build_commit(),
    }


def native_build_commit() -> str:
    """The commit the native extension was built from; `unknown` for one built before it
    recorded it (no `__build_commit__`)."""
    from pst import _native

    return getattr(_native, "__build_commit__", "unknown")


def git_commit() -> str:
    """The commit of the git checkout pst runs from, `+dirty` when its tracked files have
    uncommitted changes; outside a checkout, the commit of the `git archive` it was exported
    from (`<commit> (archive)`), else the one its native extension was built from
    (`<commit> (built)`: an installed wheel), else `unknown`.

    A checkout counts only if it tracks this file: a wheel installed under some other repository
    (pyenv's own checkout holds its site-packages) must not report that repository's commit."""
    from pst._archive_commit import COMMIT

    here = Path(__file__).parent

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(here), *args], capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()

    try:
        git("ls-files", "--error-unmatch", Path(__file__).name)
        commit = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        if not COMMIT.startswith("$"):
            return f"{COMMIT} (archive)"
        built = native_build_commit()
        return "unknown" if built == "unknown" else f"{built} (built)"
    return commit + ("+dirty" if dirty else "")
