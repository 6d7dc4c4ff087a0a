"""The parsers of pst's argument values, one per syntax: `pst`'s flags, `train.py`'s and a sweep
spec's keys all read their seeds, name lists and λ lists here.

Each parser takes the text as typed and returns the value, or raises `BadValue`: argparse shows
its message against the flag (`--seeds: expected ...`), and a sweep spec's reader, which takes
it as the ValueError it also is, prefixes the key.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from pst.run.config import SEED_LIMIT, SPACES
from pst.transforms.locality import AUTO_LAM


class BadValue(argparse.ArgumentTypeError, ValueError):
    """An argument's value that does not parse; the message says what was expected."""


MAX_VALUES = 10_000
"""The most values one list of seeds may hold: more is a typo (`0-100000000` took minutes to
expand into a grid, or ran out of memory), and is refused before anything runs."""


def seed_value(text: str) -> int:
    """One seed: an integer in [0, 2**32) (`pst.run.config.SEED_LIMIT`)."""
    try:
        value = int(text)
    except ValueError:
        raise BadValue(f"expected an integer, got {text!r}") from None
    if not 0 <= value < SEED_LIMIT:
        raise BadValue(f"expected an integer in [0, 2**32), got {text}")
    return value


def integers(text: str) -> tuple[int, ...]:
    """`3,5,9`, `0-7` (both ends included) or a mix: distinct seeds (integers in [0, 2**32)),
    at most `MAX_VALUES` of them."""
    values: list[int] = []
    for part in (x.strip() for x in text.split(",") if x.strip()):
        low, sep, high = part.partition("-")
        try:
            bounds = (int(low), int(high)) if sep else (int(part), int(part))
        except ValueError:
            raise BadValue(f"expected integers or ranges like 0-7, got {text!r}") from None
        if not 0 <= bounds[0] <= bounds[1] < SEED_LIMIT:
            raise BadValue(f"expected integers in [0, 2**32) and ranges low-high, got {text!r}")
        if bounds[1] - bounds[0] + 1 > MAX_VALUES - len(values):
            raise BadValue(f"expected at most {MAX_VALUES} values, got {text!r}")
        values += range(bounds[0], bounds[1] + 1)
    if not values or len(set(values)) != len(values):
        raise BadValue(f"expected distinct non-negative integers, got {text!r}")
    return tuple(values)


def seeds(text: str) -> tuple[int, ...]:
    """Training seeds: a count N (seeds 0..N-1, N at most `MAX_VALUES`), else a list or ranges
    (`integers`)."""
    if text.strip().isdigit():
        count = int(text)
        if not 1 <= count <= MAX_VALUES:
            raise BadValue(f"expected a seed count in [1, {MAX_VALUES}], a list or a range, got {text!r}")
        return tuple(range(count))
    return integers(text)


def positive(text: str) -> int:
    """An integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise BadValue(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise BadValue(f"expected a positive integer, got {text!r}")
    return value


def names(choices: tuple[str, ...]) -> Callable[[str], tuple[str, ...]]:
    """A parser of comma-separated distinct names from `choices`."""

    def parse(text: str) -> tuple[str, ...]:
        found = tuple(x.strip() for x in text.split(",") if x.strip())
        bad = [n for n in found if n not in choices]
        if not found or bad or len(set(found)) != len(found):
            raise BadValue(f"expected distinct names from {', '.join(choices)}, got {text!r}")
        return found

    return parse


def one_of(choices: tuple[str, ...]) -> Callable[[str], str]:
    """A parser of one name from `choices`."""

    def parse(text: str) -> str:
        if text not in choices:
            raise BadValue(f"expected one of {', '.join(choices)}, got {text!r}")
        return text

    return parse


space_names = names(SPACES)
"""`--spaces`: distinct problem-space kinds, comma-separated."""


def radii(text: str) -> tuple[float, ...]:
    """Comma-separated positive, finite radii (in the task's length unit)."""
    try:
        values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise BadValue(f"expected comma-separated radii, got {text!r}") from None
    if not values or any(not np.isfinite(v) or v <= 0 for v in values):
        raise BadValue(f"expected positive radii, got {text!r}")
    return values


def lam_values(text: str) -> tuple[float | str, ...]:
    """`--lam`: comma-separated positive radii, and `auto` (the demonstrations' λ, `pst lambda`)
    at most once among them."""
    parts = [x.strip() for x in text.split(",") if x.strip()]
    if not parts or parts.count(AUTO_LAM) > 1:
        raise BadValue(f"expected comma-separated positive radii and at most one 'auto', got {text!r}")
    return tuple(x if x == AUTO_LAM else radii(x)[0] for x in parts)


def quantile(text: str) -> float:
    """A quantile in (0, 1]."""
    try:
        value = float(text)
    except ValueError:
        raise BadValue(f"expected a number in (0, 1], got {text!r}") from None
    if not 0 < value <= 1:
        raise BadValue(f"expected a number in (0, 1], got {text!r}")
    return value


def writable(path: Path) -> None:
    """Fail now, not after the work, when `path` cannot be written: create its directory and a
    probe file in it (permissions alone do not tell, e.g. for root or a read-only mount)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    probe = path.parent / f".{path.name}.{os.getpid()}.probe"
    try:
        probe.open("xb").close()
    except OSError as err:
        raise type(err)(err.errno, err.strerror, str(path)) from None
    probe.unlink()
