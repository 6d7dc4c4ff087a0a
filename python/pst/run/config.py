"""A run's configuration: `RunConfig`, resolved from a profile and explicit overrides by
`make_run_config`; the (space, λ) variants it trains and the one rule naming their directories.

A variant's directory is its space, with T2's λ in the name where a collection of runs ablates
λ (`tag`): `T2-lam150` in a run with several λ, and always in a sweep, whose grid can grow by
more λ into the same directory (`T2-lamauto`: T2 at the λ of its demonstrations). Run
directories made before this module keep these names, so they resume and re-report as they are.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, TypeVar, get_args

from pst.eval.sets import EVAL_SEED
from pst.policies.config import POLICIES, PolicyType
from pst.train.config import Profile, TrainConfig, recipe
from pst.transforms.locality import AUTO_LAM
from pst.transforms.point_clouds import BallMode, PushTSensor
from pst.transforms.problem_space import Kind, ProblemSpace

if TYPE_CHECKING:
    from pst.tasks.base import Task

Device = Literal["auto", "cpu", "cuda"]
Obs = Literal["state", "points"]
"""What the policy observes: the objects' poses (`state`), or the sensor's point cloud (`points`,
`pst.transforms.point_clouds`), the EE's pose staying proprioception either way."""
OBS: tuple[Obs, ...] = get_args(Obs)
SPACES: tuple[Kind, ...] = get_args(Kind)
Lam = TypeVar("Lam", bound=float | str)
DEVICES: tuple[Device, ...] = get_args(Device)
SEED_LIMIT = 2**32
"""Every seed of a run (training, demonstrations, evaluation starts) is an integer in [0, 2**32):
a training seed seeds NumPy's global generator, which takes no more."""


@dataclass(frozen=True)
class RunConfig:
    """Everything one run of the main job depends on; stored as run_config.json in the run directory.

    Attributes:
        env: the task (`pst.tasks.TASK_NAMES`).
        policy: the policy class trained in every space.
        profile: where the defaults of the other fields came from.
        spaces: problem spaces to train and compare.
        lams: T2's λ values (task units); several make a λ ablation. `auto` (`AUTO_LAM`) stands
            for the λ of the demonstrations until `resolve_lam` replaces it.
        seeds: training seeds, the same for every space.
        train: the training configuration shared by every space and seed.
        demos: expert demonstrations collected (seeded by `demo_seed`).
        eval_id, eval_ood: sizes of the fixed evaluation sets (seeded by `eval_seed`).
        n_ood_bins: equal-width OOD distance bins of the binned figure.
        device: torch device for training and evaluation (`auto`: CUDA when available).
        data_dir: where demonstration datasets are cached, shared across runs.
        workers: trainings run at once on a CPU (one process each); 1 on CUDA.
        auto_lam: the λ that `auto` resolved to; None when no λ was `auto`.
        data: a pst dataset trained on in place of the task's expert demonstrations
            (`train.py --data`), every episode of it; None: the demonstrations are collected.
        obs: `state` (poses) or `points` (the task's sensor cloud; `Task.point_cloud_space`).
        cloud: the sensor of a `points` run; None for `state`.
        ball: T2's way to the λ-ball on clouds, `project` or `crop` (a `points` run only).
    """

    env: str
    policy: PolicyType
    profile: Profile
    spaces: tuple[Kind, ...]
    lams: tuple[float | str, ...]
    seeds: tuple[int, ...]
    train: TrainConfig
    demos: int
    eval_id: int
    eval_ood: int
    demo_seed: int = 0
    eval_seed: int = EVAL_SEED
    n_ood_bins: int = 5
    device: Device = "auto"
    data_dir: str = "data"
    workers: int = 1
    auto_lam: float | None = None
    data: str | None = None
    obs: Obs = "state"
    cloud: PushTSensor | None = None
    ball: BallMode = "project"

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["train"] = self.train.to_dict()
        if self.obs == "state":
            # A state run's configuration reads as it did before clouds (its run directories resume).
            for name in ("obs", "cloud", "ball"):
                del d[name]
        return d

    def space(self, task: Task, kind: Kind, lam: float | None) -> ProblemSpace:
        """The problem space `kind` of this run on `task`: the task's, seen through the run's
        sensor when it observes points."""
        space = task.problem_space(kind, lam, self.train.policy.history, self.train.policy.chunk)
        if self.obs == "state":
            return space
        assert self.cloud is not None  # make_run_config gives a points run its sensor
        return task.point_cloud_space(space, self.cloud, self.ball)

    def sensor_space(self, task: Task) -> ProblemSpace:
        """The run's sensor on `task` with one-step histories: each step's cloud on its own, what
        λ on clouds is measured with (`pst.transforms.point_clouds.cloud_distances`), whatever
        the policy's history."""
        assert self.cloud is not None, "sensor_space: a state run has no sensor"
        return sensor_space(task, self.cloud, self.ball)

    def jobs(self) -> list[tuple[Kind, float | None, int]]:
        """`(space, lam, seed)` of every training, λ None outside T2."""
        if AUTO_LAM in self.lams:
            raise ValueError("lams: 'auto' is not resolved yet; resolve_lam replaces it with the demonstrations' λ")
        resolved = tuple(float(lam) for lam in self.lams)
        return [(s, lam, seed) for s, lam in variants(self.spaces, resolved) for seed in self.seeds]

    def tag(self, space: Kind, lam: float | None) -> str:
        """Directory name of a variant of this run: `T2-lam150` when the run ablates λ, else the space."""
        return tag(space, lam, name_lam=len(self.lams) > 1)


def variants(spaces: tuple[Kind, ...], lams: tuple[Lam, ...]) -> list[tuple[Kind, Lam | None]]:
    """The `(space, lam)` pairs of `spaces`, T2 once per λ of `lams`, λ None outside T2."""
    return [(s, lam) for s in spaces for lam in (lams if s == "T2" else (None,))]


def resolve_auto(lams: tuple[float | str, ...], auto: float) -> tuple[float, ...]:
    """`lams` with `auto` (`AUTO_LAM`) replaced by the demonstrations' λ `auto`, each λ once, in order."""
    return tuple(dict.fromkeys(auto if x == AUTO_LAM else float(x) for x in lams))


def tag(space: Kind, lam: float | str | None, *, name_lam: bool) -> str:
    """A variant's directory name: `space`, or with `name_lam` T2's λ too (`T2-lam150`,
    `T2-lamauto`). `name_lam` where λ tells runs of one collection apart (module docstring)."""
    if lam is None or not name_lam:
        return space
    return f"{space}-lam{lam if lam == AUTO_LAM else format(lam, 'g')}"


def sensor_space(task: Task, cloud: PushTSensor, ball: BallMode) -> ProblemSpace:
    """`cloud` on `task` with one-step histories (T1's frame; the sensor is the same in every
    space): each step's cloud on its own, what λ on clouds is measured with."""
    return task.point_cloud_space(task.problem_space("T1", None, 1, 1), cloud, ball)


def make_run_config(
    env: str = "rust-pusht",
    policy: PolicyType = "mlp",
    profile: Profile = "default",
    *,
    spaces: tuple[str, ...] = SPACES,
    lams: tuple[float | str, ...] | None = None,
    seeds: tuple[int, ...] | None = None,
    epochs: int | None = None,
    demos: int | None = None,
    eval_id: int | None = None,
    eval_ood: int | None = None,
    demo_seed: int = 0,
    eval_seed: int = EVAL_SEED,
    device: Device = "auto",
    data_dir: str = "data",
    workers: int | None = None,
    task: Task | None = None,
    base: TrainConfig | None = None,
    data: str | None = None,
    obs: Obs = "state",
    points: int | None = None,
    noise: float | None = None,
    dropout: float | None = None,
    ball: BallMode = "project",
) -> RunConfig:
    """Resolve a run from a profile and explicit overrides (None: the profile's value).

    `base` is the training configuration the profile starts from: by default the paper's for
    `policy` on the task (`pst.train.paper_config`); `task` defaults to `pst.tasks.get_task(env)`.
    The `paper` profile takes the seeds and sizes of the task's paper recipe and spec; `default`
    the task's own quick profile of `policy` (`TaskSpec.quick`), else the policy's (`QUICK`).
    `demo_seed` seeds the collected demonstrations, `eval_seed` the fixed evaluation starts
    (and, plus the training seed, the policy's sampling noise at evaluation).

    `data` trains on that dataset: its task (`pst.tasks.recorded.dataset_task`) replaces `env`
    and `task`, and every episode of it is a demonstration. A dataset of a task pst does not
    simulate (a `RecordedTask`) takes the policy config's defaults and the default profile; the
    paper has no recipe for it.

    `obs="points"` observes the task's sensor cloud (`Task.point_cloud_space`) of `points` slots,
    with `noise` (px) and `dropout` (None: the sensor's defaults, `PushTSensor`); the policy gets
    the PointNet encoder for it. `ball`: how T2 brings clouds to the λ-ball.
    """
    from pst.tasks import get_task
    from pst.tasks.recorded import dataset_task

    n_data = None
    if data is not None:
        if demos is not None:
            raise ValueError("demos: a --data run trains on every episode of its dataset")
        task, dataset = dataset_task(data)
        env, n_data = task.name, len(dataset.episodes)

    if policy not in POLICIES:
        raise ValueError(f"policy: expected one of {', '.join(POLICIES)}, got {policy!r}")
    if device not in DEVICES:
        raise ValueError(f"device: expected one of {', '.join(DEVICES)}, got {device!r}")
    bad = [s for s in spaces if s not in SPACES]
    if bad or not spaces or len(set(spaces)) != len(spaces):
        raise ValueError(f"spaces: expected distinct names from {', '.join(SPACES)}, got {', '.join(spaces) or 'none'}")
    task = task if task is not None else get_task(env)
    if task.name != env:
        raise ValueError(f"task: named {task.name!r}, but env is {env!r}")
    spec = task.spec
    if not lams:
        # The default profile chooses T2's λ from the demonstrations (`choose_lam`); the paper's
        # profile keeps the paper's λ, the task's own.
        lams = (AUTO_LAM,) if profile == "default" and "T2" in spaces else (spec.default_lam,)
    lams = tuple(x if x == AUTO_LAM else float(x) for x in lams)
    if len(set(lams)) != len(lams):
        raise ValueError(f"lam: expected distinct values, got {lams}")
    if len(lams) > 1 and "T2" not in spaces:
        raise ValueError("lam: several λ values only make sense with T2 in --spaces")

    made = recipe(policy, task, profile, base)
    train = made.train
    if obs not in OBS:
        raise ValueError(f"obs: expected one of {', '.join(OBS)}, got {obs!r}")
    cloud = None
    if obs == "points":
        defaults = PushTSensor()
        cloud = PushTSensor(
            n_points=defaults.n_points if points is None else points,
            noise=defaults.noise if noise is None else noise,
            dropout=defaults.dropout if dropout is None else dropout,
        )
        # The task's own check that it has a sensor, before any work is done.
        try:
            sensor_space(task, cloud, ball)
        except NotImplementedError as err:
            raise ValueError(f"obs: {err}") from None
        train = dataclasses.replace(train, policy=dataclasses.replace(train.policy, cloud_points=cloud.n_points))
    elif points is not None or noise is not None or dropout is not None or ball != "project":
        raise ValueError("points: --points, --noise, --dropout and --ball describe a point-cloud run (--obs points)")
    # T2 with each λ, built now: the problem space's own check of λ, before any work is done.
    for lam in lams:
        if not isinstance(lam, str):  # `auto` is checked once resolved
            task.problem_space("T2", lam, train.policy.history, train.policy.chunk)
    if epochs is not None:
        train = dataclasses.replace(train, epochs=epochs, checkpoint_every=min(train.checkpoint_every, epochs))
    seeds = tuple(int(s) for s in seeds) if seeds is not None else tuple(range(made.seeds))
    if not seeds or len(set(seeds)) != len(seeds) or not 0 <= min(seeds) <= max(seeds) < SEED_LIMIT:
        raise ValueError(f"seeds: expected distinct integers in [0, 2**32), got {seeds}")
    for name, value in (("demo_seed", demo_seed), ("eval_seed", eval_seed)):
        if not 0 <= value < SEED_LIMIT:
            raise ValueError(f"{name}: expected an integer in [0, 2**32), got {value}")
    if data is not None and demo_seed != 0:
        raise ValueError("demo_seed: a --data run trains on its dataset; no demonstrations are collected")
    cfg = RunConfig(
        env=env,
        policy=policy,
        profile=profile,
        spaces=tuple(spaces),  # type: ignore[arg-type]
        lams=lams,
        seeds=seeds,
        train=train,
        demos=n_data if n_data is not None else demos if demos is not None else made.demos,
        eval_id=eval_id if eval_id is not None else made.eval_id,
        eval_ood=eval_ood if eval_ood is not None else made.eval_ood,
        demo_seed=demo_seed,
        eval_seed=eval_seed,
        device=device,
        data_dir=data_dir,
        workers=workers if workers is not None else made.workers,
        data=data,
        obs=obs,
        cloud=cloud,
        ball=ball,
    )
    for name in ("demos", "eval_id", "eval_ood", "workers"):
        if getattr(cfg, name) < 1:
            raise ValueError(f"{name}: expected >= 1, got {getattr(cfg, name)}")
    return cfg
