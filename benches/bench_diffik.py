"""Solve time of the differential-IK QP (`pst._native.DiffIk`, Clarabel in Rust) against a
damped-least-squares step in numpy, in one process and run, on the ALOHA arm's Jacobians.

The problems are of the kind `pst/AlohaPushT-v0` solves: the vx300s's 6 arm joints at
configurations around its home posture (Gaussian, 0.2 rad per joint), a target 1 cm and
0.05 rad away. DLS, `dq = Jᵀ(JJᵀ + λ²I)⁻¹ We`,
has no joint limits (the QP enforces the joint range and speed); it is the cheapest usual step.
Timed: one problem per call (as the env calls it), and a batch of N per call (rayon).

    python benches/bench_diffik.py [--calls 2000] [--batch 64]
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
from pst.envs.aloha_pusht import AlohaPushTEnv
from pst.transforms.rotations import canonical_quat, quat_conj, quat_mul


def _problems(env: AlohaPushTEnv, n: int, rng: np.random.Generator):
    jac, site, target, q = [], [], [], []
    env.reset(seed=0)
    for _ in range(n):
        qi = env.q_home + rng.normal(0.0, 0.2, 6)
        env._set_arm(qi, 0.0)
        mujoco.mj_forward(env.model, env.data)
        mujoco.mj_jacSite(env.model, env.data, env._jacp, env._jacr, env._site)
        jac.append(np.concatenate((env._jacp[:, env._arm_dof], env._jacr[:, env._arm_dof])))
        s = env.ee_pose()
        t = s.copy()
        t[:3] += rng.normal(0.0, 0.01 / np.sqrt(3), 3)
        half = rng.normal(0.0, 0.05 / np.sqrt(3), 3) / 2
        small = np.concatenate(([1.0], half)) / np.sqrt(1.0 + half @ half)
        t[3:] = canonical_quat(quat_mul(small, s[3:]))
        site.append(s)
        target.append(t)
        q.append(env.arm_q())
    return np.array(jac), np.array(site), np.array(target), np.array(q)


def _dls(jac: np.ndarray, err: np.ndarray, w: np.ndarray, lam: float) -> np.ndarray:
    return jac.T @ np.linalg.solve(jac @ jac.T + lam**2 * np.eye(6), w * err)


def _pose_error(site: np.ndarray, target: np.ndarray) -> np.ndarray:
    # Rotation vector of target ⊗ site⁻¹; the angles here are small: twice its vector part.
    rot = quat_mul(target[3:], quat_conj(site[3:]))
    return np.concatenate((target[:3] - site[:3], 2.0 * np.sign(rot[0]) * rot[1:]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--batch", type=int, default=64)
    args = parser.parse_args()
    env = AlohaPushTEnv()
    rng = np.random.default_rng(0)
    jac, site, target, q = _problems(env, args.calls, rng)
    posture = env.q_home
    w = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])

    t0 = time.perf_counter()
    for i in range(args.calls):
        env.ik.solve(jac[i : i + 1], site[i : i + 1], target[i : i + 1], q[i : i + 1], posture)
    qp = (time.perf_counter() - t0) / args.calls

    errs = [_pose_error(site[i], target[i]) for i in range(args.calls)]
    t0 = time.perf_counter()
    for i in range(args.calls):
        _dls(jac[i], errs[i], w, 0.01)
    dls = (time.perf_counter() - t0) / args.calls

    b = args.batch
    reps = max(args.calls // b, 1)
    t0 = time.perf_counter()
    for r in range(reps):
        sl = slice((r * b) % (args.calls - b + 1), (r * b) % (args.calls - b + 1) + b)
        env.ik.solve(jac[sl], site[sl], target[sl], q[sl], posture)
    batch = (time.perf_counter() - t0) / (reps * b)

    print(f"QP (Clarabel, Rust), one problem per call: {qp * 1e6:8.1f} us per solve")
    print(f"DLS (numpy), one problem per call:         {dls * 1e6:8.1f} us per solve")
    print(f"QP, batches of {b} (rayon):                 {batch * 1e6:8.1f} us per solve")
    print(f"QP / DLS: {qp / dls:.2f}x")


if __name__ == "__main__":
    main()
