"""Per-episode records, the summary table across seeds, the figures and report.md of a run."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pst.eval.binning import across_seeds, assign_bins, bin_centres, binned_stats, ood_bin_edges
from pst.eval.heatmap import mean_per_start, plot_heatmaps
from pst.eval.rollout import RolloutResult
from pst.eval.sets import EvalSets
from pst.fileio import save_figure, write_json_atomic, write_text_atomic
from pst.tasks.base import Task

SPACE_COLOURS = {"P": "tab:blue", "T1": "tab:orange", "T2": "tab:green"}
"""The paper's colours: baseline blue, T1 orange, T2 green."""

EPISODE_KEYS = (
    "space",
    "lam",
    "policy",
    "seed",
    "split",
    "start",
    "init",
    "ood_distance",
    "final_reward",
    "final_distance",
    "initial_distance",
    "success",
    "progress",
    "distance_moved",
    "relative_distance_moved",
)
"""The keys of every record in results.json's `episodes`. `distance_moved` is how much closer to
the goal the object ended than it started (`initial_distance - final_distance`, the task's length
unit) and `relative_distance_moved` that as a share of `initial_distance` (0 where that is 0):
the paper's real-world metrics, per episode."""

METRICS = ("final_reward", "success", "progress")
"""What the summary table reports, per split, as mean ± std across seeds."""


def episode_records(
    result: RolloutResult,
    sets: EvalSets,
    ood_distance: np.ndarray,
    *,
    space: str,
    lam: float | None,
    policy: str,
    seed: int,
) -> list[dict[str, Any]]:
    """One JSON-ready record per episode of a rollout over `sets.inits` (in that order).

    `ood_distance (n,)` is the task's normalised distance of each start from the ID manifold;
    `lam` is T2's λ, None for the other spaces.
    """
    inits, splits = sets.inits, sets.splits
    n = len(inits)
    if result.final_reward.shape != (n,) or np.shape(ood_distance) != (n,):
        raise ValueError(
            f"result, ood_distance: need ({n},) per-episode arrays for {n} starts, got "
            f"{result.final_reward.shape} and {np.shape(ood_distance)}"
        )
    return [
        {
            "space": space,
            "lam": None if lam is None else float(lam),
            "policy": policy,
            "seed": int(seed),
            "split": str(splits[i]),
            "start": i,
            "init": [float(v) for v in inits[i]],
            "ood_distance": float(ood_distance[i]),
            "final_reward": float(result.final_reward[i]),
            "final_distance": float(result.final_distance[i]),
            "initial_distance": float(result.initial_distance[i]),
            "success": bool(result.success[i]),
            "progress": float(result.progress[i]),
            "distance_moved": float(result.initial_distance[i] - result.final_distance[i]),
            "relative_distance_moved": _relative_moved(result.initial_distance[i], result.final_distance[i]),
        }
        for i in range(n)
    ]


def _relative_moved(initial: float, final: float) -> float:
    return float((initial - final) / initial) if initial > 0 else 0.0


REAL_WORLD_METRICS = (
    ("final_distance", "mean dist. at termination", lambda r: r["final_distance"]),
    ("distance_moved", "mean dist. moved towards goal", lambda r: r["initial_distance"] - r["final_distance"]),
    (
        "relative_distance_moved",
        "mean rel. dist. moved towards goal",
        lambda r: _relative_moved(r["initial_distance"], r["final_distance"]),
    ),
)
"""The paper's real-world table (its PushT-Real evaluation): record key, row label, and the value
from a record's distances (so results.json files written before the keys existed render too)."""


def real_world_markdown(records: list[dict]) -> str:
    """The paper's real-world metrics as its table lays them out: one column per space, one row
    per metric, each the mean over every seed's ID and OOD episodes together (the paper's 15 ID +
    15 OOD rollouts of one seed), then per split."""
    found = variants(records)
    header = "| metric | " + " | ".join(variant_label(s, lam, records) for s, lam in found) + " |"
    lines = [header, "|---" * (len(found) + 1) + "|"]
    for split in (None, "id", "ood"):
        for key, label, of in REAL_WORLD_METRICS:
            cells = []
            for space, lam in found:
                rows = _select(records, space, lam, split)
                value = float(np.mean([of(r) for r in rows])) if rows else float("nan")
                cells.append(f"{100 * value:.2f}%" if key.startswith("relative") else f"{value:.4f}")
            where = "" if split is None else f" ({split.upper()})"
            lines.append(f"| {label}{where} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _space_order(space: str) -> int:
    return list(SPACE_COLOURS).index(space) if space in SPACE_COLOURS else len(SPACE_COLOURS)


def variants(records: list[dict]) -> list[tuple[str, float | None]]:
    """The `(space, lam)` pairs present, in the paper's order (P, T1, T2 by increasing λ)."""
    found = {(r["space"], r["lam"]) for r in records}
    return sorted(found, key=lambda v: (_space_order(v[0]), v[0], -1.0 if v[1] is None else v[1]))


def variant_label(space: str, lam: float | None, records: list[dict]) -> str:
    """`T2` alone when the run has one λ for it, `T2 λ=150` when it ablates several."""
    lams = {r["lam"] for r in records if r["space"] == space}
    return f"{space} λ={lam:g}" if lam is not None and len(lams) > 1 else space


def _select(records: list[dict], space: str, lam: float | None, split: str | None = None) -> list[dict]:
    return [r for r in records if r["space"] == space and r["lam"] == lam and (split is None or r["split"] == split)]


def _per_seed_means(rows: list[dict], metric: str) -> np.ndarray:
    seeds = sorted({r["seed"] for r in rows})
    return np.array([np.mean([float(r[metric]) for r in rows if r["seed"] == s]) for s in seeds])


def _finite_or_none(x: float) -> float | None:
    # results.json stays strict JSON: an undefined statistic (one seed's std) is null, not NaN.
    return float(x) if np.isfinite(x) else None


def summary(records: list[dict]) -> list[dict[str, Any]]:
    """Per `(space, lam)`: for each split and metric, the mean over each seed's episodes, then
    the mean and sample std of those across seeds (None where undefined: std of one seed)."""
    out = []
    for space, lam in variants(records):
        rows = _select(records, space, lam)
        entry: dict[str, Any] = {
            "space": space,
            "lam": lam,
            "label": variant_label(space, lam, records),
            "seeds": sorted({r["seed"] for r in rows}),
        }
        for split in ("id", "ood"):
            split_rows = [r for r in rows if r["split"] == split]
            entry[split] = {"episodes_per_seed": len(split_rows) // max(len(entry["seeds"]), 1)}
            for metric in METRICS:
                mean, std = across_seeds(_per_seed_means(split_rows, metric)) if split_rows else (np.nan, np.nan)
                entry[split][metric] = {"mean": _finite_or_none(mean), "std": _finite_or_none(std)}
        out.append(entry)
    return out


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _colours(records: list[dict]) -> dict[tuple[str, float | None], str]:
    plt = _plt()
    colours = {}
    for space in {v[0] for v in variants(records)}:
        lams = [v[1] for v in variants(records) if v[0] == space]
        if len(lams) == 1:
            colours[(space, lams[0])] = SPACE_COLOURS.get(space, "tab:gray")
        else:
            shades = plt.get_cmap("Greens")(np.linspace(0.45, 0.95, len(lams)))
            colours.update({(space, lam): shades[i] for i, lam in enumerate(lams)})
    return colours


def _draw_binned(
    ax, records: list[dict], n_ood_bins: int, chosen: dict[tuple[str, float | None], tuple[str, Any]]
) -> None:
    """Final reward per OOD bin of each `(space, lam)` of `chosen` (to its label and colour): mean
    line, ±1 std band across seeds."""
    starts = {r["start"]: r["ood_distance"] for r in records}
    edges = ood_bin_edges(np.array(list(starts.values())), n_ood_bins)
    x = bin_centres(edges)
    for (space, lam), (label, colour) in chosen.items():
        rows = _select(records, space, lam)
        d = np.array([r["ood_distance"] for r in rows])
        stats = binned_stats(
            np.array([r["final_reward"] for r in rows]),
            assign_bins(d, edges),
            np.array([r["seed"] for r in rows]),
            len(x),
        )
        ax.plot(x, stats.mean, marker="o", color=colour, label=label)
        band = np.nan_to_num(stats.std)
        ax.fill_between(x, stats.mean - band, stats.mean + band, color=colour, alpha=0.2, linewidth=0)
    ax.axvline(0.0, color="0.6", linewidth=0.8, linestyle=":")
    ax.grid(alpha=0.3)


def plot_binned(records: list[dict], path: str | os.PathLike, n_ood_bins: int, title: str) -> Path:
    """The paper's main figure for one experiment: final reward vs normalised distance from the
    ID manifold, one line per space (and λ) with a ±1 std band across seeds."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 3.8), layout="constrained")
    colours = _colours(records)
    chosen = {v: (variant_label(*v, records), colours[v]) for v in variants(records)}
    _draw_binned(ax, records, n_ood_bins, chosen)
    ax.set_xlabel("normalised distance from the ID manifold (0 = ID)")
    ax.set_ylabel("final reward (mean ± std across seeds)")
    ax.set_title(title)
    ax.legend()
    return save_figure(fig, path)


def plot_heatmaps_for(records: list[dict], task: Task, path: str | os.PathLike, title: str) -> Path:
    """Heat maps of final reward (mean over seeds) per initial object position, one panel per
    `(space, lam)`, one colour scale; the starts are the records' `init`."""
    inits = {r["start"]: r["init"] for r in records}
    order = sorted(inits)
    positions = np.asarray(task.object_position(np.array([inits[i] for i in order])), dtype=np.float64)
    row = {start: i for i, start in enumerate(order)}
    panels = {}
    for space, lam in variants(records):
        rows = _select(records, space, lam)
        idx, means = mean_per_start(np.array([r["final_reward"] for r in rows]), np.array([r["start"] for r in rows]))
        panels[variant_label(space, lam, records)] = (positions[[row[int(i)] for i in idx]], means)
    return plot_heatmaps(task, panels, path, title)


@dataclass(frozen=True)
class Experiment:
    """The runs of one policy class on one task, dataset and set of starts at one training recipe:
    they differ only in problem space, λ and training seed, so their records are compared.

    Attributes:
        env, policy, profile, epochs, demos, demo_seed, eval_seed, n_id, n_ood, n_ood_bins: as in
            the runs' configuration.
        records: every episode record of the runs (`EPISODE_KEYS`).
        main_lam: T2's λ of the main comparison (the statistics figure's T2 line, the claims):
            the `auto` λ where a run chose it, else the λ nearest the task's own; None without T2.
        sources: the results.json files read.
        task: the task (heat maps), None where pst has no such task any more.
        duplicates: runs left out because an earlier source held the same space, λ and seed.
        in_figure: whether the statistics figure shows it (one experiment per policy and data).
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

    @property
    def data_key(self) -> tuple:
        """What two policy classes must share to be compared: task, data and starts."""
        return (self.env, self.demos, self.demo_seed, self.eval_seed, self.n_id, self.n_ood)

    @property
    def data_label(self) -> str:
        """`rust-pusht`, with the demonstration and evaluation seeds where not the defaults."""
        extra = [f"demo seed {self.demo_seed}"] * (self.demo_seed != 0)
        extra += [f"eval seed {self.eval_seed}"] * (self.eval_seed != 1000)
        return self.env + (f" ({', '.join(extra)})" if extra else "")

    @property
    def label(self) -> str:
        return f"{self.data_label} · {POLICY_NAMES.get(self.policy, self.policy)}"

    @property
    def slug(self) -> str:
        """A file-name prefix naming the experiment."""
        return f"{self.env}-{self.policy}-{self.profile}-{self.epochs}ep-demo{self.demo_seed}-eval{self.eval_seed}"

    @property
    def n_runs(self) -> int:
        """Trainings in the experiment: distinct (space, λ, seed)."""
        return len({(r["space"], r["lam"], r["seed"]) for r in self.records})

    @property
    def seeds(self) -> list[int]:
        return sorted({r["seed"] for r in self.records})

    def per_seed(self, space: str, lam: float | None, split: str) -> np.ndarray | None:
        """Each seed's mean final reward on `split`; None where the variant was not run."""
        rows = _select(self.records, space, lam, split)
        return _per_seed_means(rows, "final_reward") if rows else None

    def per_seed_bin(self, space: str, lam: float | None, index: int) -> np.ndarray | None:
        """Each seed's mean final reward in OOD bin `index` (-1: the farthest) of the binned figure."""
        rows = _select(self.records, space, lam)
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

    def margin(self, split: str) -> float:
        """δ of the claims (`pst.eval.claims`), in the reward's unit: a tenth of the mean initial
        distance of the split's starts where the reward is minus the distance to the goal, else a
        tenth of the task's `reward_span` (Assembly: 1 of Meta-World's 10)."""
        from pst.eval.claims import MARGIN

        if self.task is not None and self.task.spec.reward_span is not None:
            return MARGIN * self.task.spec.reward_span
        starts = {r["start"]: r["initial_distance"] for r in self.records if r["split"] == split}
        return MARGIN * float(np.mean(list(starts.values())))


POLICY_NAMES = {"mlp": "MLP", "diffusion": "DP"}
"""The paper's names of the policy classes (rows of the statistics figure)."""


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

    return group_experiments([(str(p), read_json(p, "run results", expect=dict)) for p in find_results(paths)], tasks)


def group_experiments(runs: list[tuple[str, dict[str, Any]]], tasks: dict[str, Task] | None = None) -> list[Experiment]:
    """Runs (`(source, results.json payload)`) grouped into experiments; runs without evaluation
    (of a dataset pst does not simulate) are left out. A space, λ and seed of an experiment that
    an earlier source gave already is left out too, and named in `Experiment.duplicates` (e.g. a
    λ ablation reported with a grid, both holding P); other starts under the same evaluation
    seed raise ValueError. `tasks` stands in for `pst.tasks.get_task`."""
    from pst.tasks import TASK_NAMES, get_task

    groups: dict[tuple, dict[str, Any]] = {}
    for source, results in runs:
        if "episodes" not in results:
            continue
        cfg = results["config"]
        key = (
            cfg["env"],
            cfg["policy"],
            cfg["profile"],
            cfg["epochs"],
            cfg["demos"],
            cfg.get("demo_seed", 0),
            cfg.get("eval_seed", 1000),
            cfg["eval_id"],
            cfg["eval_ood"],
            cfg.get("n_ood_bins", 5),
            json.dumps(cfg["train"], sort_keys=True),
        )
        group = groups.setdefault(
            key, {"records": [], "sources": [], "seen": {}, "inits": {}, "auto": None, "duplicates": {}}
        )
        kept = []
        for r in results["episodes"]:
            run = (r["space"], r["lam"], r["seed"])
            earlier = group["seen"].setdefault(run, source)
            if earlier != source:
                label = r["space"] if r["lam"] is None else f"{r['space']} λ={r['lam']:g}"
                same = group["duplicates"].setdefault((source, earlier), [])
                if f"{label} seed {r['seed']}" not in same:
                    same.append(f"{label} seed {r['seed']}")
                continue
            if group["inits"].setdefault(r["start"], r["init"]) != r["init"]:
                raise ValueError(f"runs: {source} was evaluated on other starts than {group['sources'][0]}")
            kept.append(r)
        group["records"] += kept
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
        env, policy, profile, epochs, demos, demo_seed, eval_seed, n_id, n_ood, n_bins, _ = key
        task = tasks.get(env) or (get_task(env) if env in TASK_NAMES else None)
        lams = sorted({r["lam"] for r in group["records"] if r["space"] == "T2"})
        main = group["auto"] if group["auto"] in lams else None
        if main is None and lams:
            reference = task.spec.default_lam if task is not None else lams[len(lams) // 2]
            main = min(lams, key=lambda lam: (abs(lam - reference), lam))
        experiments.append(
            Experiment(
                env, policy, profile, epochs, demos, demo_seed, eval_seed, n_id, n_ood, n_bins,
                group["records"], main, tuple(group["sources"]), task, duplicates,
            )
        )  # fmt: skip
    return _choose_shown(sorted(experiments, key=_order))


def _order(e: Experiment) -> tuple:
    from pst.tasks import TASK_NAMES

    env = TASK_NAMES.index(e.env) if e.env in TASK_NAMES else len(TASK_NAMES)
    policy = list(POLICY_NAMES).index(e.policy) if e.policy in POLICY_NAMES else len(POLICY_NAMES)
    return (env, e.env, e.demo_seed, e.eval_seed, policy, e.profile, e.epochs)


def _choose_shown(experiments: list[Experiment]) -> list[Experiment]:
    """One experiment per policy and data in the statistics figure and the claims: the one with
    the most runs, then the most epochs; the others are reported on their own."""
    best: dict[tuple, Experiment] = {}
    for e in experiments:
        key = (e.policy, e.data_key)
        if key not in best or (e.n_runs, e.epochs) > (best[key].n_runs, best[key].epochs):
            best[key] = e
    chosen = {id(e) for e in best.values()}
    return [dataclasses.replace(e, in_figure=id(e) in chosen) for e in experiments]


def _main_variants(e: Experiment) -> list[tuple[str, float | None]]:
    return [(s, lam) for s, lam in variants(e.records) if lam is None or lam == e.main_lam]


def plot_statistics(experiments: list[Experiment], path: str | os.PathLike) -> Path:
    """The paper's statistics figure: rows the policy classes, columns the tasks (and data), lines
    P, T1 and T2 (at each experiment's main λ): mean ± std of the final reward across seeds per
    OOD bin. Only experiments with `in_figure`; an empty panel says the runs are missing."""
    plt = _plt()
    shown = [e for e in experiments if e.in_figure]
    policies = [p for p in POLICY_NAMES if any(e.policy == p for e in shown)]
    policies += sorted({e.policy for e in shown} - set(policies))
    columns = list(dict.fromkeys(e.data_key for e in shown))
    fig, axes = plt.subplots(
        len(policies), len(columns), figsize=(4.0 * len(columns), 3.0 * len(policies)), squeeze=False,
        layout="constrained",
    )  # fmt: skip
    for i, policy in enumerate(policies):
        for j, column in enumerate(columns):
            ax = axes[i][j]
            match = [e for e in shown if e.policy == policy and e.data_key == column]
            if i == 0:
                label = next(e.data_label for e in shown if e.data_key == column)
                ax.set_title(label)
            if j == 0:
                ax.set_ylabel(f"{POLICY_NAMES.get(policy, policy)}\nfinal reward")
            if not match:
                ax.text(0.5, 0.5, "not run", ha="center", va="center", transform=ax.transAxes, color="0.5")
                ax.set_xticks([])
                ax.set_yticks([])
                continue
            e = match[0]
            chosen = {(sp, lam): (sp, SPACE_COLOURS.get(sp, "tab:gray")) for sp, lam in _main_variants(e)}
            _draw_binned(ax, e.records, e.n_ood_bins, chosen)
            ax.text(
                0.98, 0.96, f"{len(e.seeds)} seeds, {e.epochs} ep", ha="right", va="top", transform=ax.transAxes,
                fontsize=8, color="0.4",
            )  # fmt: skip
            if i == len(policies) - 1:
                ax.set_xlabel("normalised distance from the ID manifold")
            if i == 0 and j == 0:
                ax.legend(loc="lower left", fontsize=8)
    fig.suptitle("final reward per OOD bin, mean ± std across seeds", fontsize=10)
    return save_figure(fig, path)


def plot_lambda_ablations(experiments: list[Experiment], path: str | os.PathLike) -> Path | None:
    """T2's ID and OOD mean final reward (± std across seeds) against λ, one panel per experiment
    with T2 at two or more λ; T1's level (λ → ∞) as horizontal lines, the main λ dotted. None
    when no experiment ablates λ."""
    ablated = [e for e in experiments if len({r["lam"] for r in e.records if r["space"] == "T2"}) >= 2]
    if not ablated:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, len(ablated), figsize=(5.0 * len(ablated), 3.6), squeeze=False, layout="constrained")
    for ax, e in zip(axes[0], ablated):
        lams = sorted({r["lam"] for r in e.records if r["space"] == "T2"})
        for split, style in (("id", "-"), ("ood", "--")):
            stats = [
                across_seeds(_per_seed_means(_select(e.records, "T2", lam, split), "final_reward")) for lam in lams
            ]
            mean = np.array([m for m, _ in stats])
            std = np.nan_to_num(np.array([s for _, s in stats]))
            ax.plot(lams, mean, style, marker="o", color=SPACE_COLOURS["T2"], label=f"T2 {split.upper()}")
            ax.fill_between(lams, mean - std, mean + std, color=SPACE_COLOURS["T2"], alpha=0.15, linewidth=0)
            t1 = e.per_seed("T1", None, split)
            if t1 is not None:
                ax.axhline(
                    t1.mean(), color=SPACE_COLOURS["T1"], linestyle=style, linewidth=1, label=f"T1 {split.upper()}"
                )
        if e.main_lam is not None:
            ax.axvline(e.main_lam, color="0.4", linestyle=":", linewidth=1)
        ax.set_xlabel("λ")
        ax.set_ylabel("final reward (mean ± std across seeds)")
        ax.set_title(f"{e.label}, {len(e.seeds)} seeds")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    return save_figure(fig, path)


def _fmt(stat: dict[str, float | None], digits: int) -> str:
    mean, std = stat["mean"], stat["std"]
    if mean is None:
        return "n/a"
    return f"{mean:.{digits}f} ± {std:.{digits}f}" if std is not None else f"{mean:.{digits}f} (1 seed)"


def reward_digits(rows: list[dict[str, Any]]) -> int:
    """Decimals that show the summary's rewards to three significant digits of the largest
    (PickPlace's are metres: -0.0604, not -0.06), at least 2."""
    means = [row[split]["final_reward"]["mean"] for row in rows for split in ("id", "ood")]
    scale = max([abs(m) for m in means if m is not None and m != 0], default=1.0)
    return max(2, 2 - math.floor(math.log10(scale)))


def summary_markdown(rows: list[dict[str, Any]]) -> str:
    """The summary as a Markdown table: per space, ID and OOD final reward, success, progress."""
    lines = [
        "| space | seeds | ID final reward | OOD final reward | ID success | OOD success | ID progress "
        "| OOD progress |",
        "|---|---|---|---|---|---|---|---|",
    ]
    digits_of = {"final_reward": reward_digits(rows), "success": 2, "progress": 2}
    for row in rows:
        cells = [row["label"], str(len(row["seeds"]))]
        for metric, digits in digits_of.items():
            cells += [_fmt(row["id"][metric], digits), _fmt(row["ood"][metric], digits)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def lambda_paragraph(choice: dict[str, Any]) -> str:
    """What `--lam auto` chose (results.json's `lam_choice`), against the task's own λ."""

    def shares(clipped: dict[str, float]) -> str:
        return ", ".join(f"{name} in {100 * v:.1f}%" for name, v in clipped.items())

    text = (
        f"**λ.** T2's λ = {choice['lam']:g} was chosen from the demonstrations alone (`--lam auto`): "
        f"{choice['rule']}. It clips {shares(choice['clipped'])} of the demonstrated steps."
    )
    if choice["task_lam"] == choice["lam"]:
        return text + " It is the task's own λ."
    return text + (
        f" The task's own λ (the paper's) is {choice['task_lam']:g}, which clips "
        f"{shares(choice['clipped_at_task_lam'])}."
    )


def render_report(results: dict[str, Any], figures: dict[str, str], claims: list) -> str:
    """report.md of a run from its results.json payload, figure file names and the paper's claims
    checked on it (`pst.eval.claims.check_claims`)."""
    cfg = results["config"]
    rows = results["summary"]
    n_seeds = sorted({len(r["seeds"]) for r in rows})
    sets = results["eval_sets"]
    parts = [
        f"# pst: {cfg['policy']} on {cfg['env']}, problem spaces {', '.join(r['label'] for r in rows)}",
        "",
        "Command:",
        "",
        f"```\n{results['command']}\n```",
        "",
        f"Every number is a **mean over {' / '.join(map(str, n_seeds))} training seed(s)** (first the mean over a "
        "seed's episodes, then the mean and sample std across seeds), not a best case. Rewards are the reward "
        "of the last step of each episode, not the best over the episode. All spaces and seeds are evaluated "
        f"on the same fixed starts: {sets['n_id']} ID and {sets['n_ood']} OOD (seed {sets['seed']}, file "
        f"`{sets['file']}`). Profile `{cfg['profile']}`: {cfg['epochs']} epochs, {cfg['demos']} demonstrations.",
        "",
        summary_markdown(rows),
        "",
        "Success is the task's own criterion at the last step; progress is `1 - d_final / d_initial` "
        "(1: solved, 0: no progress, negative: the object ended farther from the goal).",
        "",
    ]
    if results.get("episodes"):
        parts += [
            "The paper's real-world metrics (distances in the task's length unit; the object's distance "
            "to the goal at the last step, and how much closer it ended than it started):",
            "",
            real_world_markdown(results["episodes"]),
            "",
        ]
    choice = results.get("lam_choice")
    if choice:
        parts += [lambda_paragraph(choice), ""]
    captions = {
        "binned": "Final reward by normalised distance of the start from the ID manifold (0: ID; then "
        "equal-width OOD shells outward); line: mean across seeds, band: ±1 std across seeds.",
        "heatmaps": "Final reward per initial object position (linear interpolation of the per-start "
        "mean over seeds; blank outside the sampled region); the ID region outlined in red.",
        "lambda_ablation": "T2's ID and OOD final reward against λ (mean ± std across seeds).",
    }
    for key, caption in captions.items():
        if key in figures:
            parts += [f"![{key}]({figures[key]})", "", caption, ""]
    parts += claims_section(claims)
    timings = results.get("timings", {})
    if timings:
        parts += ["Wall time per phase (s): " + ", ".join(f"{k} {v:.1f}" for k, v in timings.items()), ""]
    versions = results.get("versions", {})
    if versions:
        parts += ["Versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()), ""]
    return "\n".join(parts)


STATISTICS_CAPTION = (
    "Final reward by normalised distance of the start from the ID manifold (0: ID; then equal-width OOD "
    "shells outward), rows: policy classes, columns: tasks; line: mean across seeds, band: ±1 std across seeds; "
    "T2 at each experiment's main λ."
)


def claims_section(claims: list) -> list[str]:
    """report.md's reproduction table with how its verdicts are decided."""
    from pst.eval.claims import LEVEL, MARGIN, claims_markdown

    return [
        "## The paper's claims",
        "",
        f"Each comparison is a difference A − B of mean final rewards across training seeds (per seed: the mean "
        f"over its episodes), with its {LEVEL:.0%} Welch t interval (no pairing, unequal variances). δ is "
        f"{MARGIN:g} × the mean initial distance of the compared starts (the reward of {MARGIN:.0%} of the way to "
        "the goal). *at least* holds if the interval's low end is above −δ, *similar* if it lies within ±δ, "
        "*better* if it is above 0, *worse* if it is below 0; a comparison does not hold when its interval "
        "excludes the claim by more than δ, and is inconclusive otherwise. Missing runs are *not measured* "
        "(docs/SWEEPS.md, 'Statistics').",
        "",
        claims_markdown(claims),
        "",
    ]


def _experiment_figures(out: Path, e: Experiment, prefix: str) -> dict[str, str]:
    title = e.label
    figures = {"binned": plot_binned(e.records, out / f"{prefix}binned.png", e.n_ood_bins, title).name}
    if e.task is not None:
        figures["heatmaps"] = plot_heatmaps_for(e.records, e.task, out / f"{prefix}heatmaps.png", title).name
    return figures


def write_experiments_report(
    out: str | os.PathLike, experiments: list[Experiment], run: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The report of `experiments` into `out`: per experiment the binned figure and heat maps, the
    statistics figure (with two experiments or more), the λ ablation figure (where λ is ablated),
    claims.json and report.md with the reproduction table. `run`: the results.json payload of a
    single run (train.py), whose report.md says how it was made. Returns the file names: each
    experiment's figures by kind (`experiments`, in order), `statistics`, `lambda_ablation`."""
    from pst.eval.claims import check_claims, claims_json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if not experiments:
        raise ValueError("runs: none of them was evaluated; nothing to report")
    single = len(experiments) == 1
    names: dict[str, Any] = {
        "experiments": [_experiment_figures(out, e, "" if single else f"{e.slug}-") for e in experiments]
    }
    if not single:
        names["statistics"] = plot_statistics(experiments, out / "statistics.png").name
    ablation = plot_lambda_ablations(experiments, out / "lambda_ablation.png")
    if ablation is not None:
        names["lambda_ablation"] = ablation.name
    claims = check_claims(experiments)
    write_json_atomic(out / "claims.json", claims_json(claims))
    if run is not None:
        figures = {**names["experiments"][0], **({"lambda_ablation": ablation.name} if ablation else {})}
        text = render_report(run, figures, claims)
    else:
        text = render_experiments(experiments, names, claims)
    write_text_atomic(out / "report.md", text)
    return names


def report_runs(paths: list[str | os.PathLike], out: str | os.PathLike, tasks: dict[str, Task] | None = None):
    """`pst report`: the report of every evaluated run under `paths` into `out`; returns the paths
    written (`report`, `claims`, and the figures' names as `write_experiments_report`)."""
    experiments = load_experiments(paths, tasks)
    names = write_experiments_report(out, experiments)
    return {**names, "report": Path(out) / "report.md", "claims": Path(out) / "claims.json"}


def _describe(e: Experiment) -> str:
    lam = "" if e.main_lam is None else f"; T2's main λ {e.main_lam:g}"
    return (
        f"profile `{e.profile}`, {e.epochs} epochs, {e.demos} demonstrations (seed {e.demo_seed}), "
        f"{e.n_id} ID + {e.n_ood} OOD starts (seed {e.eval_seed}); training seeds "
        f"{', '.join(map(str, e.seeds))}{lam}; {e.n_runs} trainings from {len(e.sources)} results file(s)"
    )


def render_experiments(experiments: list[Experiment], names: dict[str, Any], claims: list) -> str:
    """report.md of several experiments (`pst report`)."""
    n_runs = sum(len(e.sources) for e in experiments)
    parts = [
        f"# pst report: {len(experiments)} experiment(s) from {n_runs} results file(s)",
        "",
        "Every number is a mean across training seeds of each seed's mean over its episodes, not a best case; "
        "rewards are those of the last step of each episode. Within an experiment every space and seed is "
        "evaluated on the same fixed starts.",
        "",
    ]
    if "statistics" in names:
        parts += [f"![statistics]({names['statistics']})", "", STATISTICS_CAPTION, ""]
        left_out = [e.label + f" ({e.profile}, {e.epochs} epochs)" for e in experiments if not e.in_figure]
        if left_out:
            parts += ["Not in the statistics figure or the claims (another experiment of the same policy and "
                      "data has more runs): " + "; ".join(left_out) + ".", ""]  # fmt: skip
    parts += claims_section(claims)
    if "lambda_ablation" in names:
        parts += [
            f"![lambda_ablation]({names['lambda_ablation']})",
            "",
            "T2's ID and OOD final reward against λ (mean ± std across seeds); T1's level as horizontal lines, "
            "the main λ dotted.",
            "",
        ]
    for e, figures in zip(experiments, names["experiments"]):
        parts += [
            f"## {e.label}, {e.epochs} epochs",
            "",
            _describe(e) + ".",
            "",
            summary_markdown(summary(e.records)),
            "",
        ]
        parts += [f"![{kind}]({name})" for kind, name in figures.items()] + [""]
        if e.duplicates:
            parts += ["Left out, given by an earlier source already: " + "; ".join(e.duplicates) + ".", ""]
    return "\n".join(parts)


def write_report(run_dir: str | os.PathLike, results: dict[str, Any], task: Task) -> dict[str, str]:
    """A single run's report (train.py) into `run_dir`: `write_experiments_report` of its one
    experiment; returns the figure file names by kind."""
    experiments = group_experiments([("results.json", results)], {task.name: task})
    names = write_experiments_report(run_dir, experiments, run=results)
    return {
        **names["experiments"][0],
        **({"lambda_ablation": names["lambda_ablation"]} if "lambda_ablation" in names else {}),
    }
