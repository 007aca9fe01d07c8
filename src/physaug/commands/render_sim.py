"""``physaug render-sim CLIP --out X.mp4|X.gif``: the simulated humanoid of a corrected clip, on video."""
from __future__ import annotations

import argparse

NAME = "render-sim"
HELP = "render the simulated humanoid of a corrected clip (MuJoCo, headless) as MP4 or GIF"
DESCRIPTION = (
    "Render the MuJoCo humanoid as physics simulated it for a clip written by 'physaug correct', from the "
    "simulation saved beside it (DIR/sim/NAME.npz), with MuJoCo's own renderer, offscreen (EGL without a display). "
    "--beside-input draws the input skeleton (green) beside the humanoid, at the humanoid's scale. "
    "Example: physaug render-sim corrected/kick.amc --out kick_sim.mp4 --beside-input")
ORDER = 61


def _size(s: str) -> tuple[int, int]:
    try:
        w, h = s.lower().split("x")
        return int(w), int(h)
    except ValueError:
        raise argparse.ArgumentTypeError(f"size {s!r}: expected WIDTHxHEIGHT, e.g. 480x360") from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("clip", metavar="CLIP",
                   help="a clip written by physaug correct (DIR/NAME.EXT), or its simulation DIR/sim/NAME.npz")
    p.add_argument("-o", "--out", required=True, metavar="PATH", help="output video: .mp4 or .gif%(default).0s")
    p.add_argument("--beside-input", action="store_true", help="draw the input skeleton beside the humanoid")
    p.add_argument("--fps", type=float, default=30.0, help="output frame rate (at most the clip's)")
    p.add_argument("--size", type=_size, default=(480, 360), metavar="WxH", help="frame size in pixels (default 480x360)")
    from physaug.commands import add_quiet

    add_quiet(p, "progress bar")


def run(args: argparse.Namespace) -> int:
    from physaug.viz.sim import render_sim

    out = render_sim(args.clip, args.out, beside_input=args.beside_input, fps=args.fps, size=args.size,
                     progress=not args.quiet)
    print(f"render-sim: {out}")
    return 0
