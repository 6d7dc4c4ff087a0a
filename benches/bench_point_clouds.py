"""Benchmark of the point-cloud path (docs/POINT_CLOUDS.md): the Rust cloud transforms against
a vectorised numpy implementation of the same maths (tests/reference_numpy.py), the sensor's
clouds, and the training step of the MLP with the PointNet encoder against the state MLP's.

Part 1 maps a dataset-sized batch of sensor clouds (B clouds of N slots) into T1, T2 project and
T2 crop, Rust and numpy interleaved in this one process on the same arrays (load from other
processes hits both alike), each timing the median of `--repeats` rounds; the outputs are
checked equal first. Part 2 times the sensor (Rust) drawing those clouds. Part 3 times one
optimiser step (forward, backward, Adam) of the default profile's MLP (batch 256) on one torch
thread, for each N of `--points` and for the state input, interleaved the same way.

    python benches/bench_point_clouds.py                     # B = 11408 (the demonstrations), N = 64
    python benches/bench_point_clouds.py --points 32,64,128  # the encoder's cost per N
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import reference_numpy as R  # noqa: E402  (the tests' numpy implementation, not a package)
from bench_transforms import median_seconds  # noqa: E402  (this folder, as a script's sys.path[0])


def scenes(b: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`b` PushT scenes: EE, T keypoint poses and targets, spread over the world as the starts are."""
    ee = np.concatenate([rng.uniform(100, 1400, (b, 2)), np.zeros((b, 1))], axis=1)
    blocks = np.concatenate([rng.uniform(200, 1300, (b, 2)), rng.uniform(-np.pi, np.pi, (b, 1))], axis=1)
    targets = np.broadcast_to(np.array([750.0, 750.0]), (b, 2)).copy()
    return ee, blocks, targets


def bench_transforms(b: int, n: int, lam: float, repeats: int) -> None:
    from pst.transforms.point_clouds import PushTSensor, cloud_to_space

    rng = np.random.default_rng(0)
    ee, blocks, targets = scenes(b, rng)
    sensor = PushTSensor(n_points=n)
    clouds = sensor.clouds(ee, blocks, targets)
    frame = ee.copy()
    print(f"\n1. cloud transforms: B = {b} clouds of N = {n} slots (x, y, class, mask), λ = {lam:g} px")
    print(f"{'space':<14}{'Rust (ms)':>11}{'numpy (ms)':>12}{'numpy / Rust':>14}")
    for name, lam_, mode in (("T1", None, "project"), ("T2 project", lam, "project"), ("T2 crop", lam, "crop")):
        rust = lambda: cloud_to_space(clouds, frame, lam_, mode)  # noqa: E731
        ref = lambda: R.cloud_to_space(clouds, frame, lam_, mode)  # noqa: E731
        np.testing.assert_allclose(rust(), ref(), rtol=0, atol=1e-9)
        t_rust, t_ref = median_seconds([rust, ref], repeats)
        print(f"{name:<14}{t_rust * 1e3:>11.2f}{t_ref * 1e3:>12.2f}{t_ref / t_rust:>14.1f}")
    (t_sensor,) = median_seconds([lambda: sensor.clouds(ee, blocks, targets)], repeats)
    print(
        f"\n2. the sensor (Rust): {b} clouds of {n} slots in {t_sensor * 1e3:.2f} ms ({t_sensor / b * 1e6:.2f} µs a cloud)"
    )


def bench_training_step(points: list[int], batch: int, repeats: int) -> None:
    import torch
    from pst.policies import MLPConfig, make_policy

    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    torch.manual_seed(0)
    d_out = 2
    configs: list[tuple[str, MLPConfig, int]] = [("state (5 inputs)", MLPConfig(), 5)]
    for n in points:
        # The default cloud space: T1/T2 with one step give no proprioception, only the cloud.
        configs.append((f"cloud N = {n}", MLPConfig(cloud_points=n), n * 4))
    # DP3's widths (its encoder's first two layers and a 128 feature), for the sizing choice.
    wide = MLPConfig(cloud_points=64, encoder_widths=(64, 128), encoder_dim=128)
    configs.append(("N = 64, (64, 128)", wide, 64 * 4))
    steps = []
    for _, cfg, d_in in configs:
        policy = make_policy(cfg, d_in, d_out)
        opt = policy.make_optimizer()
        x = torch.randn(batch, d_in)
        if cfg.cloud_points:
            x.view(batch, cfg.cloud_points, 4)[..., 3] = (torch.rand(batch, cfg.cloud_points) > 0.1).float()
        y = torch.randn(batch, 1, d_out)

        def step(policy=policy, opt=opt, x=x, y=y) -> None:
            loss, _ = policy({"x": x, "y": y})
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

        for _ in range(3):
            step()
        steps.append(step)
    times = median_seconds(steps, repeats)
    base = times[0]
    print(f"\n3. training step of the MLP (5 x 512), batch {batch}, one torch thread")
    print(f"{'input':<19}{'ms / step':>10}{'vs state':>10}{'s / 90 epochs*':>16}")
    for (name, _, _), t in zip(configs, times):
        print(f"{name:<19}{t * 1e3:>10.1f}{t / base:>10.2f}{t * 4050:>16.0f}")
    print("* the default profile's 4050 steps: 90 epochs of 45 (11,408 windows, batch 256); encoder (32, 64) -> 64")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--batch", type=int, default=11408, help="clouds per transform call (default: the demonstrations' windows)"
    )
    p.add_argument("--n", type=int, default=64, help="slots per cloud of part 1 (default: %(default)s)")
    p.add_argument("--lam", type=float, default=248.0, help="T2's λ, px (default: the auto λ of the state run)")
    p.add_argument("--points", default="32,64,128", help="N of the training-step table (default: %(default)s)")
    p.add_argument("--repeats", type=int, default=7)
    args = p.parse_args()
    from pst.device import cpu_summary

    print(f"CPU: {cpu_summary()}; python {platform.python_version()}")
    bench_transforms(args.batch, args.n, args.lam, args.repeats)
    bench_training_step([int(v) for v in args.points.split(",")], 256, args.repeats)


if __name__ == "__main__":
    main()
