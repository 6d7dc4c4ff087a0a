"""Time to a trained policy on this CPU, in one run: the machine's matrix-multiply rate, each
default profile's training step against it, and the main job's nine PushT trainings scheduled
the old way (one training at a time, every core's threads in it) and the new default (one
training per core, one thread each, `QuickProfile.workers`), on an idle machine and beside a
second job of the same kind.

- **Matrix products**: torch's GFLOP/s for fp32 (and bf16 where the CPU computes it natively) at
  the MLP's layer shape (256 x 512 @ 512 x 512) and a large one, with one thread and with all.
- **Training steps**: FLOPs per step of the default MLP (5 x 512, batch 256) and DP (4 x 64
  transformer, batch 128) counted by torch's `FlopCounterMode`; CPU ms per step with one thread;
  their share of the one-thread matrix-product rate (how far from the machine's limit a step is);
  then the levers measured on the same step: torch's fused optimiser, three seeds' networks as one
  `vmap`ped ensemble (per network-step), twice the batch (per sample), all cores' threads in one
  step (wall time), and with `--compile` the step through `torch.compile`.
- **The main job's trainings**: `pst.run.schedule.train_all` on PushT's 200 expert
  demonstrations, P / T1 / T2 x 3 seeds, at `--epochs` and twice that each (the profile's 90
  would take the whole job's time): the difference is the per-epoch cost without the fixed costs
  both pay, and the projection to the profile's epochs is fixed + epochs x per-epoch, old vs new;
  then both again while a second process runs the new default's trainings (what a second main
  job, or a test run, does to the first). The ratio busy / idle is what a shared machine costs
  each schedule. The load average at the start and the end says how idle "idle" was.

Run: `python benches/bench_time_to_quality.py [--epochs 2] [--steps 30] [--compile]
[--no-trainings]` (about 3 minutes on 2 idle cores; `--compile` adds each step through
`torch.compile`, a lever measured; `--no-trainings` stops after the steps).
The CPU's model and ISA head the output: a time means nothing without them.
"""

from __future__ import annotations

import argparse
import copy
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# The demonstrations' collection bar: tqdm reads its TQDM_* overrides when it is imported, which
# torch may do, so this comes first.
os.environ.setdefault("TQDM_DISABLE", "1")
import torch  # noqa: E402
from pst.device import bf16_native, cpu_info
from pst.run.config import make_run_config
from pst.run.schedule import TrainJob, train_all
from pst.tasks import get_task
from pst.train.ema import EMA
from pst.transforms.locality import choose_lam, episode_distances


def gemm_rate(m: int, k: int, n: int, dtype: torch.dtype, threads: int, seconds: float = 0.5) -> float:
    """GFLOP/s of `(m, k) @ (k, n)` in `dtype` with `threads` torch threads: per second of this
    process's CPU time with one thread (what a core does, whatever else runs), of wall time with
    several (what they do together)."""
    torch.set_num_threads(threads)
    clock = time.process_time if threads == 1 else time.perf_counter
    a, b = torch.randn(m, k, dtype=dtype), torch.randn(k, n, dtype=dtype)
    for _ in range(3):
        a @ b
    reps, t0 = 0, clock()
    while clock() - t0 < seconds:
        a @ b
        reps += 1
    return 2 * m * k * n * reps / (clock() - t0) / 1e9


def step_cost(
    policy_type: str,
    steps: int,
    compiled: bool = False,
    fused: bool = False,
    ensemble: int = 1,
    batch_scale: int = 1,
    threads: int = 1,
) -> tuple[float, float]:
    """FLOPs of one training step of the default profile of `policy_type` on PushT, and its CPU
    seconds with one thread (median over `steps`; forward, backward, optimiser step and the EMA's
    update where the profile keeps one, as `pst.train.train` does); `batch_scale=k`: a batch k
    times the profile's (an epoch in 1/k the steps), a lever measured; `threads > 1`: wall
    seconds with that many torch threads (CPU seconds would count every thread); `compiled`:
    the network through `torch.compile` (its compilation not timed, its FLOPs not counted: 0);
    `fused=True`: the policy's optimiser rebuilt with torch's fused kernel (one kernel over all
    parameters, where the CPU's default is a Python loop over them), a lever measured;
    `ensemble=k`: k seeds' networks stacked (`torch.func.stack_module_state`) and stepped as one
    through `vmap` (one batched product per layer, one optimiser and EMA over the stacked
    tensors), its seconds divided by k: the batched-ensemble lever, measured (FLOPs: 0)."""
    from pst.policies import make_policy
    from torch import nn
    from torch.func import functional_call, stack_module_state, vmap
    from torch.utils.flop_counter import FlopCounterMode

    torch.set_num_threads(threads)
    clock = time.process_time if threads == 1 else time.perf_counter
    task = get_task("rust-pusht")
    cfg = make_run_config("rust-pusht", policy_type, device="cpu").train
    batch_size = cfg.batch_size * batch_scale
    space = task.problem_space("T1", None, cfg.policy.history, cfg.policy.chunk)
    torch.manual_seed(0)
    policies = [make_policy(cfg.policy, space.input_dim, space.action_dim).train() for _ in range(ensemble)]
    policy = policies[0]
    opt = policy.make_optimizer()
    x = torch.randn(ensemble, batch_size, space.input_dim)
    y = torch.randn(ensemble, batch_size, space.chunk, space.action_dim)
    if ensemble > 1:
        params, buffers = stack_module_state(policies)
        stacked = nn.ParameterList(params.values())
        template = copy.deepcopy(policy).to("meta")

        def member_loss(
            tensors: list[torch.Tensor], member_buffers: dict, xb: torch.Tensor, yb: torch.Tensor
        ) -> torch.Tensor:
            return functional_call(template, (dict(zip(params, tensors)), member_buffers), ({"x": xb, "y": yb},))[0]

        ensemble_loss = vmap(member_loss, randomness="different")
        # The first parameter group's settings over all stacked tensors: the same work a step.
        policy, opt = stacked, type(opt)([{**opt.param_groups[0], "params": list(stacked.parameters())}])

        def loss_of_batch() -> torch.Tensor:
            return ensemble_loss(list(stacked), buffers, x, y).sum()
    else:

        def loss_of_batch() -> torch.Tensor:
            return policy({"x": x[0], "y": y[0]})[0]

    if fused:
        opt = type(opt)([{**g, "fused": True, "foreach": None} for g in opt.param_groups])
    ema = EMA(policy, cfg.policy.ema_power, cfg.policy.ema_max_decay) if cfg.policy.ema else None
    counter = FlopCounterMode(display=False)
    if compiled:
        net = "model" if policy_type == "diffusion" else "net"
        setattr(policy, net, torch.compile(getattr(policy, net)))

    def step() -> None:
        loss = loss_of_batch()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if ema is not None:
            ema.update(policy)

    if compiled or ensemble > 1:
        for _ in range(3):  # compiles, then warms up
            step()
    else:
        with counter:
            step()
    times = []
    for _ in range(steps):
        t0 = clock()
        step()
        times.append(clock() - t0)
    return counter.get_total_flops(), sorted(times)[len(times) // 2] / ensemble


def main_job_trainings(epochs: int, workers: int, data_dir: Path, out: Path) -> float:
    """Wall seconds of the main job's nine trainings (`epochs` each) on `workers` processes."""
    cfg = make_run_config("rust-pusht", "mlp", device="cpu", epochs=epochs, data_dir=str(data_dir))
    task = get_task("rust-pusht")
    path = data_dir / "rust-pusht-200-0.mcap"
    episodes = task.load_demos(200, 0, path) if path.exists() else task.record_demos(200, 0, path)
    lam = choose_lam(episode_distances(episodes, task.layout.entities, task.layout.targets)).lam
    jobs = [
        TrainJob(space, seed, cfg.space(task, space, lam if space == "T2" else None), out / f"{space}-{seed}")
        for space in ("P", "T1", "T2")
        for seed in cfg.seeds
    ]
    t0 = time.perf_counter()
    if workers == 1:
        torch.set_num_threads(os.cpu_count() or 1)
    train_all(cfg.train, episodes, jobs, device="cpu", workers=workers, log=lambda *_: None, progress=False)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--epochs", type=int, default=2, help="epochs per training timed, and twice that (default: %(default)s)"
    )
    ap.add_argument("--steps", type=int, default=30, help="training steps timed per policy (default: %(default)s)")
    ap.add_argument("--compile", action="store_true", help="also time each step through torch.compile")
    ap.add_argument(
        "--no-trainings",
        action="store_true",
        help="the matrix products and the steps only, not the main job's trainings",
    )
    ap.add_argument("--load", type=Path, help=argparse.SUPPRESS)  # the second job: train until killed
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        data.mkdir()
        if args.load:
            for i in range(10**6):
                main_job_trainings(
                    args.epochs, make_run_config("rust-pusht", "mlp").workers, args.load, Path(tmp) / str(i)
                )
        run(args, data, Path(tmp))


def run(args: argparse.Namespace, data: Path, tmp: Path) -> None:
    cpu = cpu_info()
    cores = int(cpu["cores"])
    print(f"load average at the start: {os.getloadavg()[0]:.1f}")
    print(
        f"CPU: {cpu['model']}, ISA {cpu['isa']} (flags {', '.join(cpu['flags']) or 'none'}), {cores} cores; torch {torch.__version__} ({cpu['torch_capability']} kernels)"
    )

    print("\nMatrix products (GFLOP/s; 1 thread: per CPU second, all threads: per wall second):")
    one_thread_rate = {}
    dtypes = [("fp32", torch.float32)] + ([("bf16", torch.bfloat16)] if bf16_native(torch.device("cpu")) else [])
    for name, dtype in dtypes:
        for shape in ((256, 512, 512), (1024, 1024, 1024)):
            r1, rn = gemm_rate(*shape, dtype, 1), gemm_rate(*shape, dtype, cores)
            one_thread_rate[(name, shape)] = r1
            print(
                f"  {name} {shape[0]}x{shape[1]} @ {shape[1]}x{shape[2]}: 1 thread {r1:7.1f}, {cores} threads {rn:7.1f} ({rn / r1:.2f}x)"
            )
    if len(dtypes) == 1:
        print("  bf16: not native on this CPU (no AVX-512 BF16 / AMX): the profiles train in fp32")

    print("\nTraining steps of the default profiles (PushT, 1 thread, CPU time):")
    peak = one_thread_rate[("fp32", (256, 512, 512))]
    for policy_type in ("mlp", "diffusion"):
        flops, cpu_s = step_cost(policy_type, args.steps)
        print(
            f"  {policy_type:9s} {flops / 1e9:5.2f} GFLOP/step, {1e3 * cpu_s:6.1f} ms/step = {flops / cpu_s / 1e9:5.1f} GFLOP/s, "
            f"{100 * flops / cpu_s / 1e9 / peak:3.0f}% of the 1-thread fp32 rate at the MLP's layer shape"
        )
        try:
            _, fused_s = step_cost(policy_type, args.steps, fused=True)
        except RuntimeError as err:  # torch < 2.4 has no fused Adam on the CPU
            print(f"  {'':9s} fused optimiser: not available ({err})")
        else:
            print(
                f"  {'':9s} fused optimiser:   {1e3 * fused_s:6.1f} ms/step = {100 * flops / fused_s / 1e9 / peak:3.0f}%"
                f" of the rate, {cpu_s / fused_s:.2f}x the default's speed"
            )
        _, ensemble_s = step_cost(policy_type, args.steps, ensemble=3)
        print(
            f"  {'':9s} vmap ensemble of 3 seeds: {1e3 * ensemble_s:6.1f} ms per network-step ="
            f" {cpu_s / ensemble_s:.2f}x the default's speed"
        )
        _, double_s = step_cost(policy_type, args.steps, batch_scale=2)
        print(
            f"  {'':9s} twice the batch:  {1e3 * double_s:6.1f} ms/step = {2 * cpu_s / double_s:.2f}x the default's"
            " speed per sample (an epoch in half the steps)"
        )
        if cores > 1:
            _, wall_s = step_cost(policy_type, args.steps, threads=cores)
            print(
                f"  {'':9s} {cores} threads:        {1e3 * wall_s:6.1f} ms/step of wall time = {cpu_s / wall_s:.2f}x one"
                " thread's (a training alone on the machine)"
            )
        if args.compile:
            _, compiled_s = step_cost(policy_type, args.steps, compiled=True)
            print(f"  {'':9s} torch.compile'd: {1e3 * compiled_s:6.1f} ms/step = {cpu_s / compiled_s:.2f}x eager")

    if args.no_trainings:
        print(f"\n  load average at the end: {os.getloadavg()[0]:.1f}")
        return
    new_workers = make_run_config("rust-pusht", "mlp").workers
    epochs = make_run_config("rust-pusht", "mlp").train.epochs
    e1, e2 = args.epochs, 2 * args.epochs
    print(
        f"\nThe main job's 9 MLP trainings at {e1} and {e2} epochs each (wall s): the difference is {e1} epochs"
        f" of all nine, without the fixed costs (processes, imports, data windows) that both pay;"
        f" projected to the profile's {epochs} epochs as fixed + {epochs} x per-epoch:"
    )
    schedules = {"old: 1 at a time x all threads": 1, f"new: {new_workers} at once x 1 thread": new_workers}
    idle = {}
    for name, w in schedules.items():
        t1 = main_job_trainings(e1, w, data, tmp / f"idle-{w}-{e1}")
        t2 = main_job_trainings(e2, w, data, tmp / f"idle-{w}-{e2}")
        per_epoch = (t2 - t1) / (e2 - e1)
        idle[name] = t2
        projected = t1 - e1 * per_epoch + epochs * per_epoch
        print(
            f"  idle   {name:34s} {t1:7.1f} s / {t2:7.1f} s: {per_epoch:6.1f} s per epoch of nine,"
            f" fixed {t1 - e1 * per_epoch:5.1f} s -> {projected / 60:5.1f} min of training"
        )
    old, new = idle.values()
    print(f"  ratio old / new (idle, {e2} epochs): {old / new:.2f}x")
    # A second job of the new default's kind beside each schedule in turn.
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    busy = {}
    for name, w in schedules.items():
        # Its own process group, so that its pool's workers die with it.
        other = subprocess.Popen(
            [sys.executable, __file__, "--epochs", str(e2), "--load", str(data)],
            env=env,
            start_new_session=True,
        )
        try:
            time.sleep(5)  # its workers started and training
            busy[name] = main_job_trainings(e2, w, data, tmp / f"busy-{w}")
        finally:
            os.killpg(other.pid, signal.SIGKILL)
            other.wait()
        print(f"  busy   {name:34s} {busy[name]:7.1f} s  = {busy[name] / idle[name]:.2f}x its idle time ({e2} epochs)")
    print(f"  load average at the end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
