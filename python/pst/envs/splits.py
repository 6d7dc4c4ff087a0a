"""The two regions every task draws its initial states from."""

from typing import Literal, get_args

Split = Literal["id", "ood"]
"""`id`: the in-distribution region, where the demonstrations start; `ood`: the
out-of-distribution region around it (each task's module says where they lie)."""


def check_split(split: object) -> Split:
    """`split` if it names a `Split`; ValueError naming the argument otherwise."""
    if split not in get_args(Split):
        raise ValueError(f"split: expected {' or '.join(map(repr, get_args(Split)))}, got {split!r}")
    return split  # type: ignore[return-value]
