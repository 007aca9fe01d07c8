"""Benchmark: is the imitation environment stable with MotionAug's PD root assist? (issue 42)

For each physics rate (``--rates``, default 120 and 240 Hz, the 30-Hz control of the PPO configs) and each assist
mode (none, pd), ``--envs`` environments of :class:`~physaug.physics.ppo.stream.StreamEnv` track the sample kick
(``data/sample/hdm05/HDM_bd_kickLFront1Reps_001_120.amc``) for ``--steps`` control steps under small random joint
actions (N(0, 0.1) rad offsets on the reference's PD targets, seed 0; an episode that ends restarts at frame 0).

Prints ``name: value`` lines per rate ``R`` and mode ``M``:
  sim_warnings_<R>hz_<M>      MuJoCo's unstable-simulation warnings (each one a reset of that humanoid's state)
  falls_<R>hz_<M>             episodes ended by a fall or drift
  assist_force_bw_max_<R>hz_<M>, assist_torque_bwh_max_<R>hz_<M>
                              the largest root assist of any step: |F| / (m g), |tau| / (m g h)
Usage: python benchmarks/assist_stability.py [--quick] [--rates 120,240] [--envs 32] [--steps 100]
"""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CLIP = ROOT / "data/sample/hdm05/HDM_bd_kickLFront1Reps_001_120.amc"


def run(rate: float, mode: str, envs: int, steps: int) -> dict:
    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.io import load_motion
    from physaug.physics.actuation import PPO_ACTUATION
    from physaug.physics.ppo.stream import EnvSettings, StreamEnv
    from physaug.physics.sim import MujocoWarnings

    hum = build_humanoid(None)
    m = load_motion(CLIP)
    ref = Retargeter(hum, m.skeleton).to_reference(m, fps=30.0)
    act = dataclasses.replace(PPO_ACTUATION, sim_hz=rate)
    env = StreamEnv(hum, ref, envs, settings=EnvSettings(actuation=act, residual=mode), nthread=2,
                    random_start=False)
    idx = np.arange(envs)
    env.load(idx, [ref] * envs)
    env.reset_idx(idx, np.zeros(envs, dtype=int))
    rng = np.random.default_rng(0)
    falls, f_max, t_max = 0, 0.0, 0.0
    with MujocoWarnings() as w:
        for _ in range(steps):
            _, term, trunc, _ = env.step(rng.normal(0.0, 0.1, (envs, env.act_dim)))
            f_max = max(f_max, float(env.last_assist[:, 0].max()))
            t_max = max(t_max, float(env.last_assist[:, 1].max()))
            falls += int(np.sum(term))
            done = np.flatnonzero(term | trunc)
            if len(done):
                env.reset_idx(done, np.zeros(len(done), dtype=int))
    env.close()
    return {"sim_warnings": w.count, "falls": falls, "assist_force_bw_max": f_max, "assist_torque_bwh_max": t_max}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="8 environments, 40 steps")
    ap.add_argument("--rates", default="120,240", help="physics rates (Hz), comma-separated")
    ap.add_argument("--envs", type=int, default=32)
    ap.add_argument("--steps", type=int, default=100)
    args = ap.parse_args()
    envs, steps = (8, 40) if args.quick else (args.envs, args.steps)
    for rate in [float(x) for x in args.rates.split(",")]:
        for mode in ("none", "pd"):
            r = run(rate, mode, envs, steps)
            for k, v in r.items():
                print(f"{k}_{rate:g}hz_{mode}: {v:.3f}" if isinstance(v, float) else f"{k}_{rate:g}hz_{mode}: {v}")


if __name__ == "__main__":
    main()
