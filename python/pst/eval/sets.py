"""Fixed evaluation sets: one set of ID and OOD initial states per run, shared by every
problem space and every training seed, so that differences between spaces are never
differences between the starts they were scored on.

Two kinds of starts, from the same samplers: the **evaluation** starts (`EVAL_SEED`), on which
every published number is measured, and the **validation** starts (`VALIDATION_SEED`), on which
recipes, samplers, epoch budgets and λ rules are chosen. A choice made on the evaluation starts
would overstate what it reaches there, so the tuning tools call `make_validation_sets`, which
refuses the evaluation seed."""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pst.fileio import write_atomic
from pst.tasks.base import Task

EVAL_SEED = 1000
"""Seed of the evaluation starts: every committed run's and every published number's."""
VALIDATION_SEED = 2000
"""Seed of the validation starts: the only starts a recipe, sampler, epoch budget or λ rule is
chosen on. Its sets share no start with `EVAL_SEED`'s (independent child seeds of the same
samplers; tests/eval/test_sets.py checks every task)."""


@dataclass(frozen=True)
class EvalSets:
    """The initial states one run evaluates on.

    Attributes:
        task: the task's `--env` name.
        seed: the seed the sets were sampled from.
        id: `(n_id, D_init)` in-distribution initial object poses.
        ood: `(n_ood, D_init)` out-of-distribution initial object poses.
    """

    task: str
    seed: int
    id: np.ndarray
    ood: np.ndarray

    @property
    def inits(self) -> np.ndarray:
        """`(n_id + n_ood, D_init)`: the ID starts, then the OOD starts."""
        return np.concatenate([self.id, self.ood], axis=0)

    @property
    def splits(self) -> np.ndarray:
        """`(n_id + n_ood,)` the split (`"id"` or `"ood"`) of each row of `inits`."""
        return np.array(["id"] * len(self.id) + ["ood"] * len(self.ood))

    def save(self, path: str | os.PathLike) -> Path:
        """Write the sets as `.npz` (arrays plus a JSON header), atomically."""
        header = json.dumps({"task": self.task, "seed": self.seed})

        def write(f):
            buf = io.BytesIO()
            np.savez(buf, id=self.id, ood=self.ood, header=np.array(header))
            f.write(buf.getvalue())

        return write_atomic(path, write)

    @staticmethod
    def load(path: str | os.PathLike) -> EvalSets:
        """Read sets written by `save`; a file that is not one raises ValueError naming it."""
        try:
            with np.load(path, allow_pickle=False) as z:
                header = json.loads(str(z["header"]))
                return EvalSets(header["task"], int(header["seed"]), z["id"], z["ood"])
        except (OSError, KeyError, ValueError) as e:
            raise ValueError(f"path: {path} is not an evaluation-set file ({e})") from e


def make_eval_sets(task: Task, n_id: int, n_ood: int, seed: int) -> EvalSets:
    """Sample `n_id` ID and `n_ood` OOD starts from `task`, reproducibly from `seed`.

    The two splits get independent child seeds so that, say, the angles of the ID starts are
    not repeated by the OOD starts.
    """
    if n_id < 1 or n_ood < 1:
        raise ValueError(f"n_id, n_ood: need at least one start in each split; got {n_id}, {n_ood}")
    id_seed, ood_seed = (int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(2))
    id_inits = np.asarray(task.sample_initial_states("id", n_id, id_seed), dtype=np.float64)
    ood_inits = np.asarray(task.sample_initial_states("ood", n_ood, ood_seed), dtype=np.float64)
    return EvalSets(task.name, seed, id_inits, ood_inits)


def check_not_eval_seed(seed: int, name: str = "seed") -> int:
    """`seed`, or ValueError naming `name` if it is the evaluation seed: tuning on the starts
    whose numbers are published is tuning on the test set."""
    if seed == EVAL_SEED:
        raise ValueError(
            f"{name}: {seed} is the evaluation seed (EVAL_SEED); choices are made on validation starts "
            f"(VALIDATION_SEED = {VALIDATION_SEED}, or any other seed)"
        )
    return seed


def make_validation_sets(task: Task, n_id: int, n_ood: int, seed: int = VALIDATION_SEED) -> EvalSets:
    """`n_id` ID and `n_ood` OOD validation starts of `task` (`make_eval_sets` at `seed`, which
    must not be `EVAL_SEED`)."""
    return make_eval_sets(task, n_id, n_ood, check_not_eval_seed(seed))


def load_or_make_eval_sets(path: str | os.PathLike, task: Task, n_id: int, n_ood: int, seed: int) -> EvalSets:
    """The sets stored at `path`, or new ones sampled and saved there.

    Stored sets must match the request (task, seed, sizes): a run directory never mixes sets.
    """
    path = Path(path)
    if path.exists():
        sets = EvalSets.load(path)
        found = (sets.task, sets.seed, len(sets.id), len(sets.ood))
        if found != (task.name, seed, n_id, n_ood):
            raise ValueError(
                f"path: {path} holds evaluation sets (task, seed, n_id, n_ood) = {found}, "
                f"but this run asks for {(task.name, seed, n_id, n_ood)}; use another --out"
            )
        return sets
    sets = make_eval_sets(task, n_id, n_ood, seed)
    sets.save(path)
    return sets
