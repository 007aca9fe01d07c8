"""Where the sampling corrector's time goes: MuJoCo's rollouts against the planner's own Python.

Corrects a fixed set of clips (benchmarks/correct.py's sets cut to ``--seconds``: IK kicks 0-1, walks 0-1,
kick 11, which needs one retry; planner seed = clip index, the default MPCConfig) and times every call of
``mujoco.rollout`` (a thin wrapper around the class method: a clock read per call). Prints ``name: value``:

  clips, physics_steps         what was simulated (the same for every run of the same code and knobs)
  track_s                      wall seconds inside MPCTracker.track, all clips
  rollout_s                    of which inside mujoco.rollout (the physics, on ``nthread`` threads)
  python_share                 1 - rollout_s / track_s: the planner's Python (sampling, feedback, FK, cost)
  physics_steps_per_s          physics_steps / rollout_s (what the two threads deliver; drifts with the host)
  python_cpu_s                 CPU seconds of the calling thread inside track but outside mujoco.rollout (the
                               rollout threads are MuJoCo's own; the caller waits for them): the planner's
                               Python, measured in CPU time, which a busy host disturbs less than wall time
  python_cpu_us_per_physics_step   python_cpu_s per physics step

The host's speed drifts (up to 2.5x within an hour on this 2-core machine), and with it both times; the
CPU time of the planner's own thread moves less, so compare ``python_cpu_us_per_physics_step`` between
versions, back to back.
Usage: python benchmarks/planner_overhead.py [--seconds 2.5] [--repeat 1]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=2.5, help="clip length (s)")
    ap.add_argument("--repeat", type=int, default=1, help="run the set this many times (figures summed)")
    args = ap.parse_args(argv)

    from mujoco import rollout as mjr

    import correct as bench
    from physaug.physics.correct import MPCConfig, correct_motion
    from physaug.physics.correct.mpc import MPCTracker

    sets = bench.sets(False, args.seconds)
    clips = sets["ik_kicks"][:2] + sets["walks"][:2] + sets["kicks"][11:12]
    timed = {"rollout": 0.0, "track": 0.0, "track_cpu": 0.0, "rollout_cpu": 0.0}
    orig_rollout, orig_track = mjr.Rollout.rollout, MPCTracker.track

    def timed_by(fn, key):
        """``fn`` adding its wall and thread-CPU seconds to ``timed[key]`` and ``timed[key + "_cpu"]``."""
        def wrapper(self, *a, **k):
            t0, c0 = time.perf_counter(), time.thread_time()
            try:
                return fn(self, *a, **k)
            finally:
                timed[key] += time.perf_counter() - t0
                timed[key + "_cpu"] += time.thread_time() - c0
        return wrapper

    mjr.Rollout.rollout, MPCTracker.track = timed_by(orig_rollout, "rollout"), timed_by(orig_track, "track")
    steps = 0
    try:
        for _ in range(args.repeat):
            for i, m in enumerate(clips):
                steps += correct_motion(m, config=MPCConfig(), seed=i).track.physics_steps
    finally:
        mjr.Rollout.rollout, MPCTracker.track = orig_rollout, orig_track
    print(f"clips: {len(clips) * args.repeat}")
    print(f"physics_steps: {steps}")
    print(f"track_s: {timed['track']:.2f}")
    print(f"rollout_s: {timed['rollout']:.2f}")
    print(f"python_share: {1.0 - timed['rollout'] / timed['track']:.3f}")
    print(f"physics_steps_per_s: {steps / timed['rollout']:.0f}")
    py = timed["track_cpu"] - timed["rollout_cpu"]
    print(f"python_cpu_s: {py:.2f}")
    print(f"python_cpu_us_per_physics_step: {1e6 * py / steps:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
