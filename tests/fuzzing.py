"""What the fuzz layers (tests/**/*_fuzz.py) share: hypothesis' settings for the default suite
and for the `slow` marker, the guard against libcst's import warning, and the damage done to a
file's bytes."""

from __future__ import annotations

import warnings

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

# Where libcst is installed, hypothesis' pytest plugin imports it to write a patch for a
# failing example, and libcst's import warns (DeprecationWarning); under the suite's
# warnings-as-errors that turned a fuzz failure into an INTERNALERROR of the whole session.
with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    try:
        import hypothesis.extra._patching  # noqa: F401
    except ImportError:
        pass


def fuzz_settings(fast: int, slow: int = 3000) -> tuple[settings, settings]:
    """The default suite's settings (`fast` derandomized examples: bounded, the same every run)
    and the `slow` marker's (`slow` random ones); no example database, no deadline (the machine
    may be loaded)."""
    common = {"database": None, "deadline": None, "suppress_health_check": [HealthCheck.too_slow]}
    return settings(max_examples=fast, derandomize=True, **common), settings(max_examples=slow, **common)


DAMAGE = st.one_of(
    st.tuples(st.just("cut"), st.integers(0, 2**32)),
    st.tuples(st.just("append"), st.binary(min_size=1, max_size=64)),
    st.tuples(
        st.just("flip"),
        st.lists(st.tuples(st.integers(0, 2**32), st.integers(1, 255)), min_size=1, max_size=4),
    ),
)
"""How to damage a file: cut it at a byte, append bytes, or XOR one to four bytes (positions
taken modulo the file's length)."""


def damaged(data: bytes, how) -> bytes:
    """`data` damaged as `how` (one of `DAMAGE`) says."""
    kind, arg = how
    if kind == "cut":
        return data[: arg % len(data)]
    if kind == "append":
        return data + arg
    out = bytearray(data)
    for at, mask in dict(arg).items():
        out[at % len(data)] ^= mask
    return bytes(out)
