"""Benchmark of `physaug show` drawing: prints `name: value` lines.

The target case is a 4-second, 30 fps overlay of two motions (the sample walk
and kick) at 640x480, written as GIF: it should take well under 10 s on one core.
Motion files are loaded before timing. `--quick` times one repetition of
everything (and a 2 s clip); the default takes the best of 3.

    python benchmarks/show.py [--quick]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))


def best(fn, reps: int) -> float:
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one repetition, 2-second clip")
    a = ap.parse_args()
    reps = 1 if a.quick else 3
    seconds = 2.0 if a.quick else 4.0

    from physaug.io import load_motion
    from physaug.viz import Scene, contact_sheet, save_animation

    sample = ROOT / "data" / "sample"
    walk = load_motion(sample / "cmu" / "07_05-walk.amc")
    kick = load_motion(sample / "cmu" / "11_01-kick.amc")
    hdm = load_motion(sample / "hdm05" / "HDM_bd_kickLFront1Reps_001_120.amc")
    mot = [walk, kick]
    kw = dict(fps=30.0, size=(640, 480), end=seconds, labels=["walk", "kick"])
    n_frames = Scene(mot, **kw).n_frames

    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        t_scene = best(lambda: Scene(mot, **kw).close(), reps)

        def draw_only():
            s = Scene(mot, **kw)
            for _ in s.frames():
                pass
            s.close()

        t_draw = best(draw_only, reps)
        t_gif = best(lambda: save_animation(mot, d / "o.gif", **kw), reps)
        t_mp4 = best(lambda: save_animation(mot, d / "o.mp4", **kw), reps)
        t_side = best(lambda: save_animation(mot, d / "s.gif", layout="side", **kw), reps)
        t_sheet = best(lambda: contact_sheet(hdm, d / "k.png", 8), reps)
        gif_bytes = os.path.getsize(d / "o.gif")

    print(f"clip_seconds: {seconds:g}")
    print(f"frames: {n_frames}")
    print(f"scene_setup_s: {t_scene:.3f}")
    print(f"draw_frames_per_s: {n_frames / t_draw:.1f}")
    print(f"gif_overlay_s: {t_gif:.3f}")
    print(f"gif_frames_per_s: {n_frames / t_gif:.1f}")
    print(f"gif_bytes: {gif_bytes}")
    print(f"mp4_overlay_s: {t_mp4:.3f}")
    print(f"mp4_frames_per_s: {n_frames / t_mp4:.1f}")
    print(f"gif_side_s: {t_side:.3f}")
    print(f"contact_sheet_8_s: {t_sheet:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
