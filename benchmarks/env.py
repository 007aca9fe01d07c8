"""Benchmark: raw MuJoCo stepping of the humanoid vs the imitation environments.

Prints ``name: value`` lines:
  raw_physics_steps_per_s   mj_step on one MjData, one thread, PD servos on, feet in contact
  env_steps_per_s           ImitationEnv (one environment), control steps per second
  batched_env_steps_per_s   BatchedImitationEnv, all environments together, --threads threads
  substeps                  physics steps per control step
  batched_target            0.5 * raw_physics_steps_per_s / substeps (the issue's aim)
  batched_vs_target         batched_env_steps_per_s / batched_target
Usage: python benchmarks/env.py [--quick] [--threads 2] [--envs 32]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="short runs")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--envs", type=int, default=32)
    args = ap.parse_args()

    import mujoco

    from physaug import rotations as R
    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.io import load_motion
    from physaug.physics.env import BatchedImitationEnv, ImitationEnv

    motion = load_motion(ROOT / "data" / "sample" / "hdm05" / "HDM_bd_kickLFront1Reps_001_120.amc")
    hum = build_humanoid(motion.skeleton)
    ref = Retargeter(hum, motion.skeleton).to_reference(motion, fps=30.0)
    scale = 0.25 if args.quick else 1.0

    # raw physics: hold the standing pose with the servos (contacts active)
    m = hum.compile()
    d = mujoco.MjData(m)
    q0 = hum.standing_qpos()
    d.qpos[:] = q0
    d.ctrl[:] = R.to_rotvec(q0[7:].reshape(15, 4)).reshape(-1)
    mujoco.mj_step(m, d, 100)
    n = int(20000 * scale)
    best = 0.0
    for _ in range(3):
        d.qpos[:] = q0
        d.qvel[:] = 0
        t = time.perf_counter()
        mujoco.mj_step(m, d, n)
        best = max(best, n / (time.perf_counter() - t))
    raw = best

    rng = np.random.default_rng(0)
    env = ImitationEnv(hum, ref, max_episode_steps=None)
    env.reset(seed=0)
    steps = int(1500 * scale)
    acts = 0.05 * rng.normal(size=(steps, 45))
    t = time.perf_counter()
    for k in range(steps):
        _, _, term, trunc, _ = env.step(acts[k])
        if term or trunc:
            env.reset()
    single = steps / (time.perf_counter() - t)

    N = args.envs
    benv = BatchedImitationEnv(hum, ref, N, nthread=args.threads)
    benv.reset(seed=0)
    bsteps = max(10, int(150 * scale))
    bacts = 0.05 * rng.normal(size=(bsteps, N, 45))
    benv.step(bacts[0])
    t = time.perf_counter()
    for k in range(bsteps):
        benv.step(bacts[k])
    batched = bsteps * N / (time.perf_counter() - t)
    benv.close()

    nsub = env.core.nsub
    target = 0.5 * raw / nsub
    print(f"raw_physics_steps_per_s: {raw:.0f}")
    print(f"env_steps_per_s: {single:.0f}")
    print(f"batched_env_steps_per_s: {batched:.0f}")
    print(f"substeps: {nsub}")
    print(f"batched_envs: {N}")
    print(f"batched_threads: {args.threads}")
    print(f"batched_target: {target:.0f}")
    print(f"batched_vs_target: {batched / target:.2f}")


if __name__ == "__main__":
    main()
