"""Loading and FK speed. Prints `name: value` lines.

    python benchmarks/io_fk.py [--quick] [--data ../shared/data]

load_hdm05_cut_s: wall seconds to load every HDM05 cut AMC in the data folder (with its ASF).
fk_frames_per_s: FK frames per second on one core (numba kernel), a batch of HDM05 clips
  (38 joints per frame: the 31 ASF joints + 7 end sites).
fk_numpy_frames_per_s: the same with the pure-numpy path (backend="numpy").
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from physaug.io import load_motion  # noqa: E402
from physaug.io.datasets import shared_data_dir  # noqa: E402
from physaug.kinematics import fk  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one class only for loading, fewer FK repeats")
    ap.add_argument("--data", default=str(shared_data_dir()))
    a = ap.parse_args()
    data = Path(a.data)
    cut = data / "hdm05" / "cut"
    if cut.is_dir():
        files = sorted(cut.glob("kickLFront1Reps/*.amc" if a.quick else "*/*.amc"))
    else:
        files = sorted((ROOT / "data" / "sample" / "hdm05").glob("*.amc"))
    t = time.perf_counter()
    motions = [load_motion(f) for f in files]
    dt = time.perf_counter() - t
    frames = sum(m.n_frames for m in motions)
    print(f"load_files: {len(files)}")
    print(f"load_frames: {frames}")
    print(f"load_hdm05_cut_s: {dt:.3f}")
    print(f"load_frames_per_s: {frames / dt:.0f}")
    # FK on a batch of clips of one actor (same skeleton), stacked as [B, T, J, 4]
    by_sk: dict[int, list] = {}
    for m in motions:
        by_sk.setdefault(id(m.skeleton), []).append(m)
    batch = max(by_sk.values(), key=len)
    rot = np.concatenate([m.rotations for m in batch])[None]  # [1, all frames, J, 4]
    rp = np.concatenate([m.root_pos for m in batch])[None]
    T = rot.shape[1]
    sk = batch[0].skeleton
    reps = 3 if a.quick else 10
    for backend, key in (("numba", "fk_frames_per_s"), ("numpy", "fk_numpy_frames_per_s")):
        fk(sk, rot[:1, :2], rp[:1, :2], backend=backend)  # compile / warm up
        best = 0.0
        for _ in range(reps):
            t = time.perf_counter()
            fk(sk, rot, rp, backend=backend)
            best = max(best, rot.shape[0] * T / (time.perf_counter() - t))
        print(f"{key}: {best:.0f}")
    print(f"fk_batch_shape: {list(rot.shape)}")
    print(f"fk_joints: {sk.n_joints}")


if __name__ == "__main__":
    main()
