"""Benchmark: how fast `mujoco.rollout` steps the humanoid in the states the sampling corrector visits.

The corrector tracks one HDM05 kick (``--clip``, defaults, planner seed 0); its simulated states and executed
servo goals are then rolled out again, 8 physics steps (one control step at 240 Hz) from each state, as the
planner does, and the best of ``--reps`` timings is kept. Prints ``name: value`` lines:

  states                      control frames rolled out from
  contacts_mean               floor contacts per state (MuJoCo ncon after mj_forward)
  steps_per_s_1thread         physics steps per second, one rollout thread
  steps_per_s_2threads        ... two threads (the corrector's default)
  thread_scaling              2 threads / 1 thread
  steps_per_s_1thread_<opt>   one thread with one MuJoCo option changed (solver PGS or CG, sparse Jacobian,
                              10 solver iterations, no warm start), and ``<opt>_vs_default``: its rate over the
                              default's, measured back to back (this host's rate drifts within minutes)
                              (also two of them together: sparse_nowarmstart, pgs_sparse)
  max_qpos_dev_<opt>          the largest qpos difference after 8 steps against the default options
Usage: python benchmarks/rollout_rate.py [--clip 2] [--reps 5] [--tile 8]
"""
from __future__ import annotations

import argparse
import glob
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
from physaug.io.datasets import shared_data_dir  # noqa: E402

DATA = shared_data_dir()  # $PHYSAUG_SHARED, else ../shared/data beside the repository
SAMPLE = ROOT / "data/sample/hdm05/HDM_bd_kickLFront1Reps_001_120.amc"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clip", type=int, default=2, help="index into the sorted HDM05 kick takes (default 2)")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--tile", type=int, default=8, help="times each state is rolled out per timing (default 8)")
    args = ap.parse_args(argv)
    import mujoco
    from mujoco import rollout

    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.correction import MPCConfig
    from physaug.physics.mpc import MPCTracker
    from physaug.correction.runner import load_input

    kicks = sorted(glob.glob(str(DATA / "hdm05/cut/kickLFront1Reps/*.amc"))) or [str(SAMPLE)]
    path = kicks[min(args.clip, len(kicks) - 1)]
    m = load_input(path)
    hum = build_humanoid(m.skeleton)
    ref = Retargeter(hum, m.skeleton).to_reference(m, fps=30.0, feet="contact")
    tr = MPCTracker(hum, MPCConfig())
    res = tr.track(ref, seed=0)
    tr.close()
    S0 = np.stack([tr._state(q, v) for q, v in zip(res.qpos[:-1], res.qvel[:-1])])
    # each state several times over (``--tile``), so that one timing is long enough to measure
    S = np.ascontiguousarray(np.tile(S0, (args.tile, 1)))
    C = np.ascontiguousarray(np.tile(res.ctrl[:, None, :], (args.tile, 1, 1)))
    K, nstep = len(S), tr.nsub
    d = mujoco.MjData(tr.m)
    ncon = []
    for s in S0:
        mujoco.mj_setState(tr.m, d, s, tr._spec)
        mujoco.mj_forward(tr.m, d)
        ncon.append(d.ncon)
    print(f"clip: {Path(path).name}")
    print(f"states: {len(S0)} (each rolled out {args.tile} times per timing)")
    print(f"contacts_mean: {np.mean(ncon):.2f}")

    def rate(model, nthread):
        out = np.empty((K, nstep, tr.nstate))
        with rollout.Rollout(nthread=nthread) as pool:
            datas = [mujoco.MjData(model) for _ in range(nthread)]
            best = 0.0
            for _ in range(args.reps):
                t = time.perf_counter()
                pool.rollout([model] * K, datas, S, C, nstep=nstep, state=out)
                best = max(best, K * nstep / (time.perf_counter() - t))
        return best, out

    r1, base = rate(tr.m, 1)
    r2, _ = rate(tr.m, 2)
    print(f"steps_per_s_1thread: {r1:.0f}")
    print(f"steps_per_s_2threads: {r2:.0f}")
    print(f"thread_scaling: {r2 / r1:.2f}")
    opts = {
        "pgs": lambda o: setattr(o, "solver", mujoco.mjtSolver.mjSOL_PGS),
        "cg": lambda o: setattr(o, "solver", mujoco.mjtSolver.mjSOL_CG),
        "sparse": lambda o: setattr(o, "jacobian", mujoco.mjtJacobian.mjJAC_SPARSE),
        "iter10": lambda o: setattr(o, "iterations", 10),
        "nowarmstart": lambda o: setattr(o, "disableflags", o.disableflags | mujoco.mjtDisableBit.mjDSBL_WARMSTART),
        "sparse_nowarmstart": lambda o: (opts["sparse"](o), opts["nowarmstart"](o)),
        "pgs_sparse": lambda o: (opts["pgs"](o), opts["sparse"](o)),
    }
    for name, change in opts.items():
        alt = MPCTracker(hum, MPCConfig())
        alt.close()
        change(alt.m.opt)
        ra, out = rate(alt.m, 1)
        rb, _ = rate(tr.m, 1)  # back to back
        print(f"steps_per_s_1thread_{name}: {ra:.0f}")
        print(f"{name}_vs_default: {ra / rb:.3f}")
        print(f"max_qpos_dev_{name}: {np.abs(out[:, -1, 1:68] - base[:, -1, 1:68]).max():.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
