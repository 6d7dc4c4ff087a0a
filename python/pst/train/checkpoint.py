"""Atomic, verified checkpoint files.

A checkpoint is a dict of plain types and tensors, loaded with `weights_only=True` (no
pickled code). It holds everything a run needs to resume and an agent needs to act:

    format: int                 CHECKPOINT_FORMAT
    train_config: dict          TrainConfig.to_dict()
    space: dict                 ProblemSpace.to_dict()
    dims: {"d_in", "d_out"}
    feature_names: list[str]
    normalizer: {"x": state dict, "y": state dict}
    model: state dict           the trained weights
    ema: {"model", "updates"} | None
    optimizer, lr_scheduler: state dicts
    rng: {"python", "numpy", "torch", "cuda", "shuffle"}
    epoch: int                  epochs completed
    losses: list[float]         mean training loss of each completed epoch
    seed: int
    dataset_sha256: str         fingerprint of the transformed dataset (x, y)
    versions: dict              `pst.provenance.versions` of the code that saved it
    sha256: str                 `state_digest` of everything above (format 2 on)

Integrity: torch's zip container checks nothing on load, so a flipped byte used to load as a
changed weight and a block of 0xFF as NaN weights. `save_checkpoint` stores the SHA-256 of
the state's contents (every tensor's dtype, shape and bytes, every key and value), and
`load_checkpoint` recomputes it: any damage (truncation, flipped bytes, overwritten blocks, a
text file, missing keys) raises one error, `CheckpointError`, naming the path.

A run directory keeps the previous checkpoint too (`save_checkpoint(..., previous=...)`
rotates `last.pt` to `prev.pt` once the new file is complete); `load_resumable` takes the
newest intact one of the two and says so when it had to fall back.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import struct
from pathlib import Path
from typing import Any

import torch

from pst.fileio import write_atomic

CHECKPOINT_FORMAT = 2
"""2: with the `sha256` digest. Format 1 (no digest) still loads, unverified, with a warning."""
PREVIOUS_NAME = "prev.pt"
"""The previous checkpoint of a run directory, kept next to `last.pt` as a fallback."""
REQUIRED_KEYS = (
    "format",
    "train_config",
    "space",
    "dims",
    "feature_names",
    "normalizer",
    "model",
    "ema",
    "optimizer",
    "lr_scheduler",
    "rng",
    "epoch",
    "losses",
    "seed",
    "dataset_sha256",
    "versions",
)

log = logging.getLogger("pst.train")


class CheckpointError(ValueError):
    """A file that is not a complete, intact pst checkpoint; the message names its path."""


def state_digest(state: Any) -> str:
    """SHA-256 of a checkpoint's contents: the structure (dict keys in order, list lengths),
    every scalar's type and exact value, every tensor's dtype, shape and bytes. The same state
    gives the same digest wherever its tensors live (CPU or CUDA)."""
    h = hashlib.sha256()
    _feed(h, state)
    return h.hexdigest()


def _feed(h: Any, obj: Any) -> None:
    def tag(kind: bytes, payload: bytes = b"") -> None:
        h.update(kind + struct.pack("<Q", len(payload)) + payload)

    if isinstance(obj, torch.Tensor):
        t = obj.detach().cpu().contiguous()
        tag(b"T", f"{t.dtype}{tuple(t.shape)}".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().data)
    elif isinstance(obj, dict):
        tag(b"D", str(len(obj)).encode())
        for key, value in obj.items():
            _feed(h, key)
            _feed(h, value)
    elif isinstance(obj, (list, tuple)):
        tag(b"L" if isinstance(obj, list) else b"U", str(len(obj)).encode())
        for value in obj:
            _feed(h, value)
    elif isinstance(obj, str):
        tag(b"S", obj.encode("utf-8", "surrogatepass"))
    elif isinstance(obj, bytes):
        tag(b"B", obj)
    elif obj is None or isinstance(obj, (bool, int, float)):
        # repr is exact for floats (it round-trips) and tells bool, int and float apart.
        tag(b"V", f"{type(obj).__name__}:{obj!r}".encode())
    else:
        tag(b"O", f"{type(obj).__module__}.{type(obj).__qualname__}:{obj!r}".encode())


def save_checkpoint(
    state: dict[str, Any], path: str | os.PathLike, *, previous: str | os.PathLike | None = None
) -> None:
    """`torch.save` `state` with its `sha256` digest to `path`, atomically.

    With `previous`, an existing `path` is renamed to `previous` once the new file is complete
    and synced, just before the new one takes its place: a crash at any moment leaves an
    intact checkpoint at `path` or at `previous` (which `load_resumable` looks for).
    """
    path = Path(path)
    payload = {k: v for k, v in state.items() if k != "sha256"}
    payload["sha256"] = state_digest(payload)

    def rotate() -> None:
        if previous is not None and path.exists():
            os.replace(path, previous)

    write_atomic(path, lambda f: torch.save(payload, f), before_replace=rotate)


def load_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """A checkpoint written by the training loop, verified against its digest.

    Raises:
        CheckpointError (a ValueError): no file at `path`, or one that is not a complete,
            intact pst checkpoint (unreadable, truncated, altered, missing keys).
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"path: no checkpoint at {path}")
    hint = "delete it, or train again into a new directory"
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # torch raises many types on a damaged file; the user needs one
        # torch's own message may advise weights_only=False, which would run pickled code from
        # a file that is already known to be bad: only the type is shown.
        raise CheckpointError(
            f"{path}: not a readable pst checkpoint ({type(err).__name__}: damaged, truncated or not a checkpoint); {hint}"
        ) from err
    if not isinstance(state, dict) or state.get("format") not in (1, CHECKPOINT_FORMAT):
        found = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise CheckpointError(f"{path}: not a pst checkpoint of format {CHECKPOINT_FORMAT} (found {found!r})")
    required = REQUIRED_KEYS + (("sha256",) if state["format"] == CHECKPOINT_FORMAT else ())
    missing = [k for k in required if k not in state]
    if missing:
        raise CheckpointError(f"{path}: an incomplete pst checkpoint, missing keys {missing}; {hint}")
    if state["format"] == 1:
        log.warning("%s: a format-1 checkpoint, written before integrity digests: loaded unverified", path)
        return state
    stored = state.pop("sha256")
    if stored != state_digest(state):
        raise CheckpointError(
            f"{path}: damaged (its contents do not match the SHA-256 stored when it was saved); {hint}"
        )
    return state


def load_resumable(
    path: str | os.PathLike, previous: str | os.PathLike, map_location: str | torch.device = "cpu"
) -> dict[str, Any] | None:
    """The newest intact checkpoint of a run directory: `path` (`last.pt`), else `previous`
    (`prev.pt`); None when there is none, and the run must start from scratch.

    A damaged file is moved aside to `<name>.damaged` (kept for inspection, out of the
    rotation) and every fallback is logged as a warning on `pst.train`. When the run goes on
    from `previous`, `path` is restored from it at once, so that the run's final checkpoint is
    intact even if no epoch is left to train.
    """
    path, previous = Path(path), Path(previous)
    damaged = []
    for candidate in (path, previous):
        if not candidate.exists():
            continue
        try:
            state = load_checkpoint(candidate, map_location=map_location)
        except CheckpointError as err:
            aside = candidate.with_name(candidate.name + ".damaged")
            os.replace(candidate, aside)
            log.warning("%s; moved it to %s", err, aside)
            damaged.append(candidate)
            continue
        if candidate != path:
            with open(candidate, "rb") as src:
                write_atomic(path, lambda f: shutil.copyfileobj(src, f))
            log.warning(
                "%s: resuming from the previous checkpoint %s (epoch %d)", path.parent, candidate.name, state["epoch"]
            )
        return state
    if damaged:
        log.warning("%s: no intact checkpoint left; training this run again from scratch", path.parent)
    return None
