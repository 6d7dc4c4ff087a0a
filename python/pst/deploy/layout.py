"""A robot's observation checked against a checkpoint's layout (`Layout`, `check_observation`):
the one check `PolicyRunner`, the server and `RemotePolicy` share."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pst.transforms.observation import Observation
from pst.transforms.problem_space import ProblemSpace
from pst.transforms.rotations import QUAT_TOL


@dataclass(frozen=True)
class Layout:
    """What one observation holds, as a checkpoint expects it (`ProblemSpace`'s names, or a
    server's `info`).

    Attributes:
        dim: 2 (SE(2) poses `x, y, theta`, points `x, y`) or 3 (SE(3) poses `x, y, z, qw, qx,
            qy, qz`, points `x, y, z`).
        entities, targets, extras: the names, in the order of `Observation`'s rows.
    """

    dim: int
    entities: tuple[str, ...] = ()
    targets: tuple[str, ...] = ()
    extras: tuple[str, ...] = ()

    @property
    def pose_dim(self) -> int:
        return 3 if self.dim == 2 else 7

    @classmethod
    def of(cls, space: ProblemSpace | Layout) -> Layout:
        if isinstance(space, Layout):
            return space
        return cls(space.dim, space.entity_names, space.target_names, space.extra_names)

    def names(self) -> dict[str, tuple[str, ...]]:
        return {"entities": self.entities, "targets": self.targets, "extras": self.extras}


def _shown(value: Any, limit: int = 80) -> str:
    """`repr(value)` cut to `limit` characters: a message quotes its input, never all of it."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 3]}..."


def _shown_names(names: set[Any]) -> str:
    """Up to 5 of `names`, each cut short: an unknown name may be as long as the request."""
    shown = sorted(_shown(n, 40) for n in names)
    more = f" and {len(shown) - 5} more" if len(shown) > 5 else ""
    return f"[{', '.join(shown[:5])}]{more}"


def _checked_field(name: str, value: Any, shape: tuple[int, ...], meaning: str) -> np.ndarray:
    """`value` as float64 of `shape`. Only numbers are taken: a string or a bool is not one
    (numpy would read "1.5" as 1.5 and True as 1)."""
    expected = f"expected numbers of shape {shape} ({meaning})"
    if isinstance(value, np.ndarray) and value.dtype.kind in "iuf":
        items = value
    elif type(value) is list and all(type(v) is float for v in value):
        items = np.array(value, dtype=np.float64)  # the wire's form, the common case: no check per item
    else:
        try:
            items = np.array(value, dtype=object)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: {expected}, got {_shown(value)}") from None
        for item in items.flat:
            if isinstance(item, (bool, np.bool_)) or not isinstance(item, (int, float, np.integer, np.floating)):
                raise ValueError(f"{name}: {expected}, got {_shown(item)} in {_shown(value)}")
    if items.shape != shape:
        raise ValueError(f"{name}: expected shape {shape} ({meaning}), got {items.shape}")
    try:
        array = np.asarray(items, dtype=np.float64)
    except OverflowError:
        raise ValueError(f"{name}: an integer beyond float64's range in {_shown(value)}") from None
    bad = ~np.isfinite(array)
    if bad.any():
        raise ValueError(f"{name}: non-finite value at index {tuple(int(i) for i in np.argwhere(bad)[0])}")
    return array


def check_observation(observation: Observation | Mapping[str, Any], space: ProblemSpace | Layout) -> Observation:
    """One robot's world-frame observation, checked against the layout of `space`.

    `observation` is an `Observation` without batch or time axes (`ee (P,)`, `entities (K, P)`,
    `targets (F, Q)`, `extras (E,)`) or a dataset step's named form: ``{"ee": [...],
    "entities": {name: pose}, "targets": {name: point}, "extras": {name: value}}`` (the last
    three may be left out when the layout has no such names). Numbers are Python or numpy
    ints and floats, in lists or numpy arrays; strings and bools are not numbers.

    Raises:
        ValueError: naming the field: a missing or unknown name, a wrong number of entities,
            targets or extras, a pose or point of the wrong size, something not a number, an
            integer beyond float64, a non-finite value, or (SE(3)) a quaternion whose norm is
            off 1 by more than the problem space's tolerance.
    """
    layout = Layout.of(space)
    pose = "x, y, theta" if layout.dim == 2 else "x, y, z, qw, qx, qy, qz"
    point = "x, y" if layout.dim == 2 else "x, y, z"
    names = layout.names()
    # Per named group: the shape of one member and what its numbers are.
    members = {"entities": ((layout.pose_dim,), pose), "targets": ((layout.dim,), point), "extras": ((), "a scalar")}
    if isinstance(observation, Observation):
        groups = {}
        for group, (shape, meaning) in members.items():
            count = len(names[group])
            groups[group] = _checked_field(
                f"observation.{group}",
                getattr(observation, group),
                (count, *shape),
                f"{count} {group} {list(names[group])}" + (f" of {meaning}" if shape else ""),
            )
        ee = observation.ee
    elif isinstance(observation, Mapping):
        unknown = set(observation) - {"ee", *names}
        if unknown:
            raise ValueError(
                f"observation: unknown fields {_shown_names(unknown)}; expected ee, entities, targets, extras"
            )
        if "ee" not in observation:
            raise ValueError(f"observation.ee: missing; expected the end-effector pose ({pose})")
        groups = {}
        for group, (shape, meaning) in members.items():
            given = observation.get(group, {})
            if not isinstance(given, Mapping):
                raise ValueError(f"observation.{group}: expected an object of names, got {type(given).__name__}")
            missing, extra = set(names[group]) - set(given), set(given) - set(names[group])
            if missing or extra:
                raise ValueError(
                    f"observation.{group}: expected the checkpoint's names {list(names[group])}"
                    + (f"; missing {sorted(missing)}" if missing else "")
                    + (f"; unknown {_shown_names(extra)}" if extra else "")
                )
            values = [_checked_field(f"observation.{group}[{n!r}]", given[n], shape, meaning) for n in names[group]]
            groups[group] = np.array(values, dtype=np.float64).reshape(len(values), *shape)
        ee = observation["ee"]
    else:
        raise ValueError(
            f"observation: expected a pst.transforms.Observation or a mapping, got {type(observation).__name__}"
        )
    obs = Observation(ee=_checked_field("observation.ee", ee, (layout.pose_dim,), pose), **groups)
    if layout.dim == 3:
        quats = [("observation.ee", obs.ee[3:])]
        quats += [(f"observation.entities[{n!r}]", p[3:]) for n, p in zip(layout.entities, obs.entities)]
        for name, q in quats:
            norm = float(np.linalg.norm(q))
            if abs(norm - 1.0) > QUAT_TOL:
                raise ValueError(f"{name}: quaternion (qw, qx, qy, qz) has norm {norm:.6g}, expected 1")
    return obs


def _dummy_observation(space: ProblemSpace) -> Observation:
    """A valid observation of `space`'s layout: everything at the origin, unit quaternions."""
    pose = np.zeros(space.pose_dim)
    if space.dim == 3:
        pose[3] = 1.0
    return Observation(
        ee=pose,
        entities=np.tile(pose, (len(space.entity_names), 1)),
        targets=np.zeros((len(space.target_names), space.dim)),
        extras=np.zeros(len(space.extra_names)),
    )
