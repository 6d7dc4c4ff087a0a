"""Runs grouped into experiments: the results.json files of `pst report`, read, checked and
grouped by what their runs share (task, data, starts, recipe), one run counted once."""

from __future__ import annotations

import dataclasses
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pst.eval.binning import assign_bins, binned_stats, ood_bin_edges
from pst.eval.records import POLICY_NAMES, REQUIRED_KEYS, per_seed_means, select, variants
from pst.eval.sets import EVAL_SEED
from pst.tasks.base import Task

CONFIG_KEYS = ("env", "policy", "profile", "epochs", "demos", "eval_id", "eval_ood", "train")
"""What a results.json's `config` must hold for its runs to be grouped."""


@dataclass(frozen=True)
class Experiment:
    """The runs of one policy class on one task, dataset and set of starts at one training recipe:
    they differ only in problem space, λ and training seed, so their records are compared.

    Attributes:
        env, policy, profile, epochs, demos, demo_seed, eval_seed, n_id, n_ood, n_ood_bins: as in
            the runs' configuration.
        records: every episode record of the runs (`pst.eval.records.EPISODE_KEYS`).
        main_lam: T2's λ of the main comparison (the statistics figure's T2 line, the claims):
            the `auto` λ where a run chose it, else the λ nearest the task's own; None without T2.
        sources: the results.json files read.
        task: the task (heat maps, the claims' margin), None where pst has no such task any more.
        duplicates: runs left out because an earlier source held the same space, λ and seed with
            the same results.
        in_figure: whether the statistics figure shows it (one experiment per policy and data,
            of state runs: the paper's grid).
        observation: what the policies observed: `state`, or `points` with the sensor and T2's
            ball (`train.py --obs points`, docs/POINT_CLOUDS.md), e.g. `points (64 slots, noise 2
            px, dropout 0.05, project)`.
    """

    env: str
    policy: str
    profile: str
    epochs: int
    demos: int
    demo_seed: int
    eval_seed: int
    n_id: int
    n_ood: int
    n_ood_bins: int
    records: list[dict] = field(repr=False)
    main_lam: float | None
    sources: tuple[str, ...]
    task: Task | None = field(repr=False)
    duplicates: tuple[str, ...] = ()
    in_figure: bool = True
    observation: str = "state"

    @property
    def data_key(self) -> tuple:
        """What two policy classes must share to be compared: task, data and starts."""
        return (self.env, self.demos, self.demo_seed, self.eval_seed, self.n_id, self.n_ood)

    @property
    def draw_key(self) -> tuple:
        """`data_key` without the evaluation seed: what two draws of starts of one task share."""
        return (self.env, self.demos, self.demo_seed, self.n_id, self.n_ood)

    @property
    def recipe_key(self) -> tuple:
        """What another draw of starts of this experiment shares with it: task, data, recipe and
        observation (`second_draw`)."""
        return (self.policy, self.profile, self.epochs, self.n_ood_bins, self.observation, self.draw_key)

    @property
    def data_label(self) -> str:
        """`rust-pusht`, with the demonstration and evaluation seeds where not the defaults."""
        extra = [f"demo seed {self.demo_seed}"] * (self.demo_seed != 0)
        extra += [f"eval seed {self.eval_seed}"] * (self.eval_seed != EVAL_SEED)
        return self.env + (f" ({', '.join(extra)})" if extra else "")

    @property
    def label(self) -> str:
        seen = "" if self.observation == "state" else f" · {self.observation}"
        return f"{self.data_label} · {POLICY_NAMES.get(self.policy, self.policy)}{seen}"

    @property
    def slug(self) -> str:
        """A file-name prefix naming the experiment."""
        seen = "" if self.observation == "state" else "-" + re.sub(r"[^a-z0-9.]+", "-", self.observation).strip("-")
        return (
            f"{self.env}-{self.policy}-{self.profile}-{self.epochs}ep-demo{self.demo_seed}-eval{self.eval_seed}{seen}"
        )

    @property
    def n_runs(self) -> int:
        """Trainings in the experiment: distinct (space, λ, seed)."""
        return len({(r["space"], r["lam"], r["seed"]) for r in self.records})

    @property
    def seeds(self) -> list[int]:
        return sorted({r["seed"] for r in self.records})

    @property
    def lams(self) -> list[float]:
        """T2's λ values run, increasing."""
        return sorted({r["lam"] for r in self.records if r["space"] == "T2"})

    def per_seed(self, space: str, lam: float | None, split: str, metric: str = "final_reward") -> np.ndarray | None:
        """Each seed's mean `metric` on `split`; None where the variant was not run."""
        rows = select(self.records, space, lam, split)
        return per_seed_means(rows, metric) if rows else None

    def per_seed_bin(self, space: str, lam: float | None, index: int) -> np.ndarray | None:
        """Each seed's mean final reward in OOD bin `index` (-1: the farthest) of the binned figure."""
        rows = select(self.records, space, lam)
        if not rows:
            return None
        starts = {r["start"]: r["ood_distance"] for r in self.records}
        edges = ood_bin_edges(np.array(list(starts.values())), self.n_ood_bins)
        d = np.array([r["ood_distance"] for r in rows])
        stats = binned_stats(
            np.array([r["final_reward"] for r in rows]),
            assign_bins(d, edges),
            np.array([r["seed"] for r in rows]),
            self.n_ood_bins + 1,
        )
        column = stats.per_seed[:, index]
        return None if np.isnan(column).any() else column

    def main_variants(self) -> list[tuple[str, float | None]]:
        """P, T1 and T2 at the main λ, where run."""
        return [(s, lam) for s, lam in variants(self.records) if lam is None or lam == self.main_lam]


def find_results(paths: list[str | os.PathLike]) -> list[Path]:
    """The results.json files of `paths`: a file itself, a run directory's, or every one below a
    directory (a sweep's runs)."""
    found: list[Path] = []
    for p in map(Path, paths):
        if p.is_file():
            found.append(p)
        elif (p / "results.json").is_file():
            found.append(p / "results.json")
        elif p.is_dir():
            found += sorted(p.rglob("results.json"))
        else:
            raise ValueError(f"runs: {p} does not exist; give run directories, sweep directories or results.json files")
    if not found:
        raise ValueError(f"runs: no results.json under {', '.join(map(str, paths))}")
    return list(dict.fromkeys(found))


def load_experiments(paths: list[str | os.PathLike], tasks: dict[str, Task] | None = None) -> list[Experiment]:
    """Every evaluated run under `paths` (`find_results`), grouped into experiments
    (`group_experiments`)."""
    from pst.fileio import read_json

    hint = "re-run the run that wrote it, or leave it out of the report"
    return group_experiments(
        [(str(p), read_json(p, "run results", expect=dict, hint=hint)) for p in find_results(paths)], tasks
    )


def check_results(source: str, results: dict[str, Any]) -> bool:
    """Whether `results` (a results.json payload read from `source`) holds an evaluation; one that
    holds neither its episodes nor the reason it has none (a dataset pst does not simulate), or
    whose config or episodes lack what the report reads, raises ValueError naming `source`."""
    damaged = f"{source}: damaged or not a pst results.json"
    if "episodes" not in results:
        if "evaluation" not in results:
            raise ValueError(f"{damaged}: it has neither `episodes` nor the reason it was not evaluated")
        return False
    cfg = results.get("config")
    if not isinstance(cfg, dict) or any(k not in cfg for k in CONFIG_KEYS):
        missing = [k for k in CONFIG_KEYS if not isinstance(cfg, dict) or k not in cfg]
        raise ValueError(f"{damaged}: its `config` lacks {', '.join(missing)}")
    episodes = results["episodes"]
    if not isinstance(episodes, list) or not episodes:
        raise ValueError(f"{damaged}: `episodes` is not a non-empty list of records")
    for i, r in enumerate(episodes):
        if not isinstance(r, dict) or any(k not in r for k in REQUIRED_KEYS):
            lacks = [k for k in REQUIRED_KEYS if not isinstance(r, dict) or k not in r]
            raise ValueError(f"{damaged}: episode record {i} lacks {', '.join(lacks)}")
    return True


def _run_label(run: tuple[str, float | None, int]) -> str:
    space, lam, seed = run
    return (space if lam is None else f"{space} λ={lam:g}") + f" seed {seed}"


def _fingerprint(rows: list[dict]) -> list[tuple]:
    """What must agree for two sources' copies of one run to count as the same results."""
    return sorted((r["split"], r["start"], r["final_reward"], r["final_distance"], r["success"]) for r in rows)


def _id_mean(rows: list[dict]) -> float:
    return float(np.mean([r["final_reward"] for r in rows if r["split"] == "id"] or [np.nan]))


def group_experiments(runs: list[tuple[str, dict[str, Any]]], tasks: dict[str, Task] | None = None) -> list[Experiment]:
    """Runs (`(source, results.json payload)`) grouped into experiments; runs without evaluation
    (of a dataset pst does not simulate) are left out, damaged payloads raise ValueError
    (`check_results`). A space, λ and seed of an experiment that an earlier source gave already
    is counted once: with the same results it is left out and named in `Experiment.duplicates`
    (e.g. a λ ablation reported with a grid, both holding P); with other results it raises
    ValueError naming both files, as do other starts under the same evaluation seed. `tasks`
    stands in for `pst.tasks.get_task`."""
    from pst.tasks import TASK_NAMES, get_task

    groups: dict[tuple, dict[str, Any]] = {}
    for source, results in runs:
        if not check_results(source, results):
            continue
        cfg = results["config"]
        key = (
            cfg["env"],
            cfg["policy"],
            cfg["profile"],
            cfg["epochs"],
            cfg["demos"],
            cfg.get("demo_seed", 0),
            cfg.get("eval_seed", EVAL_SEED),
            cfg["eval_id"],
            cfg["eval_ood"],
            cfg.get("n_ood_bins", 5),
            json.dumps(cfg["train"], sort_keys=True),
            _observation(cfg),
        )
        group = groups.setdefault(
            key, {"records": [], "sources": [], "seen": {}, "inits": {}, "auto": None, "duplicates": {}}
        )
        by_run: dict[tuple, list[dict]] = {}
        for r in results["episodes"]:
            by_run.setdefault((r["space"], r["lam"], r["seed"]), []).append(r)
        for run, rows in by_run.items():
            if run in group["seen"]:
                earlier, earlier_rows = group["seen"][run]
                if _fingerprint(rows) != _fingerprint(earlier_rows):
                    raise ValueError(
                        f"runs: {source} and {earlier} hold different results for {_run_label(run)} of one "
                        f"experiment ({cfg['env']}, {cfg['policy']}, {cfg['epochs']} epochs; ID mean final reward "
                        f"{_id_mean(rows):.4g} against {_id_mean(earlier_rows):.4g}); a run counts once: report "
                        "one of the two files, or give the other run another --out"
                    )
                group["duplicates"].setdefault((source, earlier), []).append(_run_label(run))
                continue
            group["seen"][run] = (source, rows)
            for r in rows:
                if group["inits"].setdefault(r["start"], r["init"]) != r["init"]:
                    raise ValueError(f"runs: {source} was evaluated on other starts than {group['sources'][0]}")
            group["records"] += rows
        group["sources"].append(source)
        # The λ chosen from the demonstrations: train.py's `lam_choice`, or a sweep run's
        # `auto_lam` (a sweep resolves `auto` itself and runs T2 at that number).
        if results.get("lam_choice"):
            group["auto"] = results["lam_choice"]["lam"]
        elif cfg.get("auto_lam") is not None:
            group["auto"] = cfg["auto_lam"]
    tasks = tasks or {}
    experiments = []
    for key, group in groups.items():
        duplicates = tuple(
            f"{src}: {', '.join(left)} (as in {first})" for (src, first), left in group["duplicates"].items()
        )
        env, policy, profile, epochs, demos, demo_seed, eval_seed, n_id, n_ood, n_bins, _, observation = key
        task = tasks.get(env) or (get_task(env) if env in TASK_NAMES else None)
        lams = sorted({r["lam"] for r in group["records"] if r["space"] == "T2"})
        main = group["auto"] if group["auto"] in lams else None
        if main is None and lams:
            reference = task.spec.default_lam if task is not None else lams[len(lams) // 2]
            main = min(lams, key=lambda lam: (abs(lam - reference), lam))
        experiments.append(
            Experiment(
                env, policy, profile, epochs, demos, demo_seed, eval_seed, n_id, n_ood, n_bins,
                group["records"], main, tuple(group["sources"]), task, duplicates, observation=observation,
            )
        )  # fmt: skip
    return _choose_shown(sorted(experiments, key=_order))


def _observation(cfg: dict[str, Any]) -> str:
    """What a run's policies observed (`Experiment.observation`): `state`, or its sensor's cloud."""
    if cfg.get("obs", "state") == "state":
        return "state"
    c = cfg.get("cloud") or {}
    return (
        f"points ({c.get('n_points')} slots, noise {c.get('noise'):g} px, dropout {c.get('dropout'):g}, "
        f"{cfg.get('ball', 'project')})"
    )


def _order(e: Experiment) -> tuple:
    from pst.tasks import TASK_NAMES

    env = TASK_NAMES.index(e.env) if e.env in TASK_NAMES else len(TASK_NAMES)
    policy = list(POLICY_NAMES).index(e.policy) if e.policy in POLICY_NAMES else len(POLICY_NAMES)
    return (env, e.env, e.demo_seed, e.eval_seed, policy, e.profile, e.epochs, e.observation)


def _choose_shown(experiments: list[Experiment]) -> list[Experiment]:
    """One experiment per policy and data in the statistics figure and the claims: the one on the
    default evaluation starts (`EVAL_SEED`; another draw of starts is a second draw of the same
    experiment, `second_draw`), then with the most runs, then the most epochs; the others are
    reported on their own."""
    best: dict[tuple, Experiment] = {}

    def rank(e: Experiment) -> tuple:
        return (e.eval_seed == EVAL_SEED, e.n_runs, e.epochs)

    for e in experiments:
        if e.observation != "state":
            continue  # the paper's grid is of state runs; point clouds are reported on their own
        key = (e.policy, e.draw_key)
        if key not in best or rank(e) > rank(best[key]):
            best[key] = e
    chosen = {id(e) for e in best.values()}
    return [dataclasses.replace(e, in_figure=id(e) in chosen) for e in experiments]


def second_draw(e: Experiment, experiments: list[Experiment]) -> Experiment | None:
    """The experiment of `experiments` that is `e` scored on another draw of evaluation starts
    (`pst rescore`, or a sweep's `--eval-seed`): the same recipe on other starts, with the most
    runs; None where there is none."""
    others = [x for x in experiments if x.recipe_key == e.recipe_key and x.eval_seed != e.eval_seed]
    return max(others, key=lambda x: (x.n_runs, -x.eval_seed)) if others else None
