"""A failed allocation inside the bindings is a `MemoryError` naming the argument, never an abort.

Before (issue 11, defect 1), an allocation that failed inside Rust aborted the interpreter (SIGABRT,
rc 134, "memory allocation of N bytes failed"), or, when numpy could not allocate an output,
raised `pyo3_runtime.PanicException`, a `BaseException` that `except Exception` misses.

Each case runs in a child process under an address-space limit (`RLIMIT_AS`) set, case by case,
a few hundred MB above what the child has mapped, so that the allocation really fails; the child checks that
every case raises `MemoryError` (or `ValueError` for a count beyond the bound) naming the
argument, and exits 0. An abort would end it with SIGABRT instead.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

CHILD = textwrap.dedent(
    """
    import resource, re
    import numpy as np
    from pst import _native
    from pst.envs import PushTExpert, RustPushTVec
    from pst.transforms import se2_to_frame, se3_points_to_frame

    # Start rayon's pool before any limit: its threads' stacks are address space too.
    se2_to_frame(np.zeros((8192, 3)), np.zeros((8192, 1, 3)))
    _, HARD = resource.getrlimit(resource.RLIMIT_AS)

    def headroom(mb):
        # The address space: what is mapped now plus `mb` MB (the soft limit only, so that
        # the next case can set its own).
        status = open("/proc/self/status").read()
        mapped = int(re.search(r"VmSize:\\s+(\\d+) kB", status).group(1)) * 1024
        resource.setrlimit(resource.RLIMIT_AS, (mapped + mb * 2**20, HARD))

    def refused(kind, names, call):
        try:
            call()
        except BaseException as err:  # a PanicException must fail the check, not escape it
            assert isinstance(err, kind), repr(err)
            for name in names:
                assert name in str(err), (name, str(err))
            print("refused:", type(err).__name__, err)
            return
        raise AssertionError(f"{call} was not refused")

    rows = 10**7  # (1, 10**7, 3) float64 = 240 MB
    headroom(350)
    refused(ValueError, ["num_envs", "65536"], lambda: RustPushTVec(10**7))
    refused(MemoryError, ["num_envs", "physics worlds"], lambda: RustPushTVec(60_000))
    refused(MemoryError, ["num_envs"], lambda: PushTExpert(10**9, 0))
    refused(MemoryError, ["n", "poses"], lambda: _native.pusht_sample_poses("id", 10**9, 0))
    # Room for the output (240 MB) but not also for the C-contiguous copy of a broadcast input.
    headroom(360)
    refused(MemoryError, ["poses", "copy"],
            lambda: se2_to_frame(np.zeros((1, 3)), np.broadcast_to(np.ones(3), (1, rows, 3))))
    # The input fits; its output does not (this was the PanicException).
    resource.setrlimit(resource.RLIMIT_AS, (HARD, HARD))
    big = np.ones((1, rows, 3))
    headroom(100)
    refused(MemoryError, ["points", "output"],
            lambda: se3_points_to_frame(np.array([[0, 0, 0, 1.0, 0, 0, 0]]), big))
    resource.setrlimit(resource.RLIMIT_AS, (HARD, HARD))
    del big
    # A float32 input (240 MB) whose float64 conversion (480 MB) does not fit.
    small = np.ones((1, 2 * rows, 3), np.float32)
    headroom(300)
    refused(MemoryError, ["poses"], lambda: se2_to_frame(np.zeros((1, 3)), small))
    del small
    # The interpreter is intact and the transforms still work.
    out = se2_to_frame(np.array([[1.0, 0.0, 0.0]]), np.array([[[3.0, 0.0, 0.0]]]))
    assert np.allclose(out, [[[2.0, 0.0, 0.0]]]), out
    print("child ok")
    """
)


def test_allocation_failures_raise_memory_error_naming_the_argument():
    child = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=300)
    assert child.returncode == 0, f"rc {child.returncode}\n{child.stdout}\n{child.stderr}"
    assert child.stdout.count("refused:") == 7 and "child ok" in child.stdout, child.stdout
