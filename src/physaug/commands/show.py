"""``physaug show FILE... --out X.gif|X.mp4|X.png``: pictures of motions."""
from __future__ import annotations

import argparse

NAME = "show"
HELP = "draw motions as 3-D skeletons: animated GIF/MP4 or a contact sheet PNG of key frames"
DESCRIPTION = (
    "Draw one or several motions as 3-D skeletons over a ground plane, overlaid in one view or side by side, "
    "each in its own colour (default green, blue, red, ...; left limbs lighter, right limbs darker). "
    "The output suffix picks the picture: .gif or .mp4 animate the motions (one fixed camera for all frames); "
    ".png writes a contact sheet of key frames. Motions are resampled to --fps; shorter ones hold their last "
    "frame. Example: physaug show walk.amc kick.amc --layout side --out both.gif")
ORDER = 30


def _size(s: str) -> tuple[int, int]:
    try:
        w, h = s.lower().split("x")
        return int(w), int(h)
    except ValueError:
        raise argparse.ArgumentTypeError(f"size {s!r}: expected WIDTHxHEIGHT, e.g. 640x480") from None


def _csv(s: str) -> list[str]:
    return [p.strip() for p in s.split(",")]


def add_arguments(p: argparse.ArgumentParser) -> None:
    # "%(default).0s" prints nothing: it stops the CLI's ArgumentDefaultsHelpFormatter from
    # appending "(default: None)" to options whose default the help text already explains.
    p.add_argument("files", nargs="+", metavar="FILE", help="motion files (.amc, .bvh, .npz)")
    p.add_argument("-o", "--out", required=True, metavar="PATH",
                   help="output picture: .gif or .mp4 (animation) or .png (contact sheet)%(default).0s")
    p.add_argument("--layout", choices=("overlay", "side"), default="overlay",
                   help="all motions in one view, or one panel per motion left to right")
    p.add_argument("--colors", type=_csv, metavar="C1,C2,...",
                   help="one colour per file: original|generated|corrected (green|blue|red), any matplotlib "
                        "colour name or hex (default: green, blue, red, orange, ...)%(default).0s")
    p.add_argument("--labels", type=_csv, metavar="L1,L2,...",
                   help="one label per file (default: the file names; 'none' for no labels)%(default).0s")
    p.add_argument("--title", help="text at the top%(default).0s")
    p.add_argument("--fps", type=float, default=30.0, help="output frame rate; motions are resampled to it")
    p.add_argument("--start", type=float, metavar="SEC", help="start this many seconds into each motion%(default).0s")
    p.add_argument("--end", type=float, metavar="SEC", help="end this many seconds into each motion%(default).0s")
    p.add_argument("--skeleton", help="ASF file for AMC input (default: found beside each AMC)%(default).0s")
    p.add_argument("--bvh-scale", default="auto", help="metres per BVH unit for BVH input, or 'auto'")
    p.add_argument("--drop-first", action="store_true", help="drop each motion's first frame (the cgspeed T-pose)%(default).0s")
    p.add_argument("--frames", type=int, default=8, metavar="N", help="key frames in a .png contact sheet")
    p.add_argument("--cols", type=int, metavar="N", help="contact sheet columns (default: up to 4)%(default).0s")
    p.add_argument("--select", choices=("pose", "even"), default="pose",
                   help="contact sheet key frames: spaced by pose change, or evenly in time")
    p.add_argument("--size", type=_size, metavar="WxH",
                   help="frame size for .gif/.mp4 (default 640x480; side layout 400 px wide per motion), "
                        "cell size for .png (default 320x240; side layout 240 px per motion)%(default).0s")
    p.add_argument("--azim", type=float, metavar="DEG",
                   help="camera azimuth about the up axis, 0 = looking from +Z (default: chosen per motion)%(default).0s")
    p.add_argument("--elev", type=float, default=15.0, metavar="DEG", help="camera elevation above the ground")
    p.add_argument("--no-shadows", action="store_true", help="do not draw floor shadows%(default).0s")
    from physaug.commands import add_quiet

    add_quiet(p)
    p.add_argument("--targets", nargs="+", metavar="MANIFEST",
                   help="manifest.jsonl files of augment-ik: each FILE named in a row's 'output' gets its "
                        "target p_key drawn as a dot in its colour (the paper's Fig. 9)%(default).0s")


def _targets(files: list[str], manifests: list[str]) -> list:
    """Per file, the ``p_key`` [3] of the manifest row whose ``output`` names it, else None."""
    from pathlib import Path

    import numpy as np

    from physaug.errors import ValidationError
    from physaug.io.manifest import read_manifest

    by_name: dict[str, list[float]] = {}
    for m in manifests:
        if not Path(m).is_file():
            raise ValidationError(f"--targets: {m} not found")
        for row in read_manifest(m):
            if row.get("output") and row.get("p_key") is not None:
                by_name[Path(str(row["output"])).name] = row["p_key"]
    pts = [np.asarray(by_name[Path(f).name], dtype=float) if Path(f).name in by_name else None for f in files]
    if all(p is None for p in pts):
        raise ValidationError("--targets: no FILE is named in the manifests' 'output' column")
    return pts


def run(args: argparse.Namespace) -> int:
    import logging
    import time
    from pathlib import Path

    from physaug.errors import ValidationError
    from physaug.io import load_motion
    from physaug.viz import PICTURE_SUFFIXES, contact_sheet, save_animation
    from physaug.viz.render import _check_suffix

    log = logging.getLogger("physaug.show")
    out = Path(args.out)
    suf = _check_suffix(out, PICTURE_SUFFIXES)  # before any loading
    n = len(args.files)
    for what, vals in (("--colors", args.colors), ("--labels", args.labels)):
        if vals is not None and len(vals) != n and not (what == "--labels" and vals == ["none"]):
            raise ValidationError(f"{what}: {len(vals)} given for {n} file(s)")
    if args.frames < 1:
        raise ValidationError(f"--frames {args.frames}: must be at least 1")
    if args.fps <= 0:
        raise ValidationError(f"--fps {args.fps}: must be positive")
    scale = args.bvh_scale if args.bvh_scale == "auto" else float(args.bvh_scale)
    motions = []
    for f in args.files:
        m = load_motion(f, skeleton=args.skeleton if Path(f).suffix.lower() == ".amc" else None, bvh_scale=scale)
        if args.drop_first and m.n_frames > 1:
            m = m.slice(1)
        motions.append(m)
    if args.labels == ["none"]:
        labels = None
    elif args.labels is not None:
        labels = args.labels
    else:
        labels = [Path(f).stem for f in args.files]
    points = _targets(args.files, args.targets) if args.targets else None
    kw = dict(colors=args.colors, labels=labels, layout=args.layout, fps=args.fps, title=args.title, points=points,
              start=args.start, end=args.end, azim=args.azim, elev=args.elev, shadows=not args.no_shadows)
    side = args.layout == "side" and n > 1
    t0 = time.perf_counter()
    if suf == ".png":
        size = args.size or ((240 * n, 240) if side else (320, 240))
        sheet = contact_sheet(motions, out, args.frames, cols=args.cols, select=args.select, size=size, **kw)
        print(f"wrote {out} ({sheet.shape[1]}x{sheet.shape[0]} contact sheet, {time.perf_counter() - t0:.1f} s)")
    else:
        size = args.size or ((min(400 * n, 1600), 480) if side else (640, 480))
        save_animation(motions, out, size=size, progress=not args.quiet, **kw)
        log.debug("drew %s in %.2f s", out, time.perf_counter() - t0)
        print(f"wrote {out} ({size[0]}x{size[1]} at {args.fps:g} fps, {time.perf_counter() - t0:.1f} s)")
    return 0
