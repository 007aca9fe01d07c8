"""IK augmentation speed and accuracy: prints ``name: value`` lines.

ik_clips_per_s: new 4-s, 120 Hz clips (480 frames) per second on one core, made
in batches from the bundled CMU kick (11_01) with configs/ik/cmu_11_01_kick.toml,
including the target draw, the blend, FABRIK, the rotation recovery and the
forward kinematics that checks the result. Accuracy lines are measured on
every clip made: keyframe error, bone length error and first/last frame change.
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer clips")
    ap.add_argument("--batch", type=int, default=64, help="clips per batched solve")
    a = ap.parse_args()
    from physaug.augment.ik import augment, load_spec
    from physaug.io import load_motion
    from physaug.kinematics.fk import fk

    spec = load_spec(ROOT / "configs" / "ik" / "cmu_11_01_kick.toml")
    m = load_motion(ROOT / "data" / "sample" / "cmu" / "11_01-kick.amc").slice(0, 480)
    assert m.n_frames == 480
    rounds = 2 if a.quick else 8
    B = a.batch
    augment(m, spec, 2, seed=99)  # warm-up
    t0 = time.perf_counter()
    results = []
    for r in range(rounds):
        results += augment(m, spec, B, seed=r)
    dt = time.perf_counter() - t0
    n = len(results)
    # accuracy, from forward kinematics of every result
    sk = m.skeleton
    par = np.array(sk.parents[1:])
    rest_len = np.linalg.norm(sk.offsets[1:], axis=-1)
    src_pos = m.positions()
    bone_err = fl_err = 0.0
    for res in results:
        p = res.motion.positions()
        bl = np.linalg.norm(p[:, 1:] - p[:, par], axis=-1)
        bone_err = max(bone_err, float(np.abs(bl - rest_len).max()))
        fl_err = max(fl_err, float(np.abs(p[[0, -1]] - src_pos[[0, -1]]).max()))
    key = np.array([r.key_error_m for r in results]) * 1e3
    print(f"clips: {n}")
    print(f"frames_per_clip: {m.n_frames}")
    print(f"batch: {B}")
    print(f"ik_clips_per_s: {n / dt:.1f}")
    print(f"ik_frames_per_s: {n * m.n_frames / dt:.0f}")
    print(f"keyframe_err_mm_max: {key.max():.6f}")
    print(f"keyframe_err_mm_median: {np.median(key):.6f}")
    print(f"all_frames_err_mm_max: {max(r.max_error_m for r in results) * 1e3:.6f}")
    print(f"bone_length_err_m_max: {bone_err:.3e}")
    print(f"first_last_frame_err_m_max: {fl_err:.3e}")
    print(f"clamped_keys: {sum(r.clamped for r in results)}")
    print(f"toe_shift_m_mean: {np.mean([r.effector_shift_m for r in results]):.4f}")


if __name__ == "__main__":
    main()
