"""Round trip Motion -> humanoid -> Motion. Prints `name: value` lines.

    python benchmarks/retarget.py [--quick] [--data ../shared/data]

The humanoid is built at 1.70 m with each actor's proportions. For every clip (HDM05: every 6th
cut clip over all classes; CMU: every ASF/AMC clip; cgspeed BVH: all 17, after the T-pose;
at most 480 frames each) the error is the distance between each source joint before and after,
in metres, max over frames, then max / median over clips and the share of clips whose max is
under 1 cm. Two backward maps:

* `plain`: from the humanoid trajectory alone (joints the humanoid lacks get the identity);
  measured on the mapped joints (pelvis, spine, neck, legs, toes, arms);
* `like`: given the source motion the humanoid imitated (what the correctors do); measured on
  every joint of the source skeleton, end sites included.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from physaug.humanoid import Retargeter, build_humanoid  # noqa: E402
from physaug.io import load_motion  # noqa: E402
from physaug.io.datasets import shared_data_dir  # noqa: E402


def clip_sets(data: Path, quick: bool) -> dict[str, list[tuple[Path, Path | None]]]:
    sets: dict[str, list[tuple[Path, Path | None]]] = {}
    cut = data / "hdm05" / "cut"
    if cut.is_dir():
        files = sorted(cut.glob("*/*.amc"))[5::6]
        sets["hdm05"] = [(f, data / "hdm05" / "asf" / f"HDM_{f.name.split('_')[1]}.asf") for f in files]
    cmu = data / "cmu" / "amc"
    if cmu.is_dir():
        out = []
        for f in sorted(cmu.glob("*.amc")):
            subj = f.name.split("_")[0]
            asf = sorted((data / "cmu" / "asf").glob(f"{subj}*.asf"))
            if asf:
                out.append((f, asf[0]))
        sets["cmu_asf"] = out
    bvh = data / "cmu" / "bvh_cgspeed"
    if bvh.is_dir():
        sets["cgspeed_bvh"] = [(f, None) for f in sorted(bvh.glob("*.bvh"))]
    if not sets:  # the bundled sample
        s = ROOT / "data" / "sample"
        sets["sample_hdm05"] = [(f, s / "hdm05" / f"HDM_{f.name.split('_')[1]}.asf")
                                for f in sorted((s / "hdm05").glob("*.amc"))]
    if quick:
        sets = {k: v[:4] for k, v in sets.items()}
    return sets


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="4 clips per set")
    ap.add_argument("--data", default=str(shared_data_dir()))
    a = ap.parse_args()
    t0 = time.perf_counter()
    for name, clips in clip_sets(Path(a.data), a.quick).items():
        plain, like = [], []
        for path, asf in clips:
            m = load_motion(path, skeleton=asf) if asf is not None else load_motion(path)
            if path.suffix == ".bvh":
                m = m.slice(1, None)  # the cgspeed T-pose first frame
            m = m.slice(0, 480)
            rt = Retargeter(build_humanoid(m.skeleton), m.skeleton)
            ref = rt.to_reference(m)
            b = rt.to_motion(ref.qpos, m.fps, offset=ref.offset)
            plain.append(float(np.linalg.norm(rt.mapped_positions(b) - rt.mapped_positions(m), axis=-1).max()))
            b = rt.to_motion(ref.qpos, m.fps, offset=ref.offset, like=m)
            like.append(float(np.linalg.norm(b.positions() - m.positions(), axis=-1).max()))
        for mode, e in (("plain", np.array(plain)), ("like", np.array(like))):
            print(f"{name}_{mode}_clips: {len(e)}")
            print(f"{name}_{mode}_err_mm_max: {1000 * e.max():.4g}")
            print(f"{name}_{mode}_err_mm_median: {1000 * np.median(e):.4g}")
            print(f"{name}_{mode}_share_within_1cm: {np.mean(e < 0.01):.3f}")
    print(f"wall_s: {time.perf_counter() - t0:.1f}")


if __name__ == "__main__":
    main()
