"""Biovision BVH files: any channel order, any rig.

* Rotation channels are applied in the listed order as a matrix product
  (``Zrotation Yrotation Xrotation`` = ``Rz Ry Rx``), which is the joint's
  ``rot_orders`` entry; the rest pose is the identity everywhere.
* The root's world position is its ``OFFSET`` plus its position channels (as
  Blender reads it). Position channels on other joints replace their OFFSET
  when they are constant over the clip; varying ones are rejected.
* ``End Site`` becomes a fixed joint ``<parent>_end``.
* Units: BVH does not say. ``scale="auto"`` picks, among metres, centimetres,
  millimetres, inches and CMU units (1/0.45 inch), the one that makes the
  rest pose closest to 1.7 m tall; the choice is kept in
  ``skeleton.meta["bvh_scale"]`` and used again when writing.
* Every frame is data: the T-pose first frame of the cgspeed CMU conversion is
  kept (drop it with ``motion.slice(1)`` if you do not want it).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from physaug import rotations as R
from physaug.conventions import INCH
from physaug.errors import FormatError, ValidationError
from physaug.io._text import read_text, to_float
from physaug.io.names import parse_name
from physaug.types import Motion, Skeleton

UNIT_CANDIDATES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": INCH, "cmu": INCH / 0.45}
_ROT = {"xrotation": "x", "yrotation": "y", "zrotation": "z"}
_POS = {"xposition": 0, "yposition": 1, "zposition": 2}


#: the frame times a BVH header may declare (s): 10 kHz to 1 Hz (an absurd one would ask for huge arrays when the
#: motion is resampled)
MIN_FRAME_TIME = 1e-4
MAX_FRAME_TIME = 1.0


def _tokens(lines: list[str], start: int, stop: int):
    for i in range(start, stop):
        s = lines[i]
        for t in s.replace("{", " { ").replace("}", " } ").split():
            yield t, i + 1


def load_bvh(path: str | Path, *, scale: float | str = "auto", label: str | None = None,
             actor: str | None = None) -> Motion:
    """Read a BVH file. ``scale``: metres per file unit, or ``"auto"`` (see module doc)."""
    path = Path(path)
    text = read_text(path)
    lines = text.splitlines()
    motion_line = None
    first = None
    for i, s in enumerate(lines):
        st = s.strip()
        if not st:
            continue
        if first is None:
            first = (st, i + 1)
        if st.upper().startswith("MOTION"):
            motion_line = i
            break
    if first is None or not first[0].upper().startswith("HIERARCHY"):
        raise FormatError(path, "not a BVH file: it must start with HIERARCHY", first[1] if first else None)
    if motion_line is None:
        raise FormatError(path, "no MOTION section (truncated file?)")
    toks = list(_tokens(lines, first[1], motion_line))
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[list[str]] = []
    chan_lines: list[int] = []
    k = 0
    stack: list[int] = []

    def need(n: int, what: str) -> None:
        if k + n > len(toks):
            raise FormatError(path, f"hierarchy ends inside {what} (truncated file?)", toks[-1][1] if toks else None)

    pending: int | None = None  # joint index whose '{' is expected
    while k < len(toks):
        t, ln = toks[k]
        tu = t.upper()
        if tu in ("ROOT", "JOINT"):
            need(2, tu)
            if tu == "ROOT" and names:
                raise FormatError(path, "a second ROOT (only one skeleton per file is supported)", ln)
            if tu == "JOINT" and not stack:
                raise FormatError(path, "JOINT outside the ROOT's braces", ln)
            nm = toks[k + 1][0]
            if nm in names:
                raise FormatError(path, f"joint name {nm!r} used twice", ln)
            names.append(nm)
            parents.append(stack[-1] if stack else -1)
            offsets.append([0.0, 0.0, 0.0])
            channels.append([])
            chan_lines.append(ln)
            pending = len(names) - 1
            k += 2
        elif tu == "END":
            need(2, "End Site")
            if not stack:
                raise FormatError(path, "End Site outside any joint", ln)
            base = f"{names[stack[-1]]}_end"
            nm = base
            c = 1
            while nm in names:
                c += 1
                nm = f"{base}{c}"
            names.append(nm)
            parents.append(stack[-1])
            offsets.append([0.0, 0.0, 0.0])
            channels.append([])
            chan_lines.append(ln)
            pending = len(names) - 1
            k += 2
        elif t == "{":
            if pending is None:
                raise FormatError(path, "'{' without a joint", ln)
            stack.append(pending)
            pending = None
            k += 1
        elif t == "}":
            if not stack:
                raise FormatError(path, "unbalanced '}'", ln)
            stack.pop()
            k += 1
        elif tu == "OFFSET":
            need(4, "OFFSET")
            if not stack:
                raise FormatError(path, "OFFSET outside a joint", ln)
            offsets[stack[-1]] = [to_float(toks[k + i][0], path, ln, "OFFSET") for i in (1, 2, 3)]
            k += 4
        elif tu == "CHANNELS":
            need(2, "CHANNELS")
            if not stack:
                raise FormatError(path, "CHANNELS outside a joint", ln)
            try:
                n = int(toks[k + 1][0])
            except ValueError:
                raise FormatError(path, f"CHANNELS count {toks[k + 1][0]!r} is not a number", ln) from None
            if n < 0 or n > 6:
                raise FormatError(path, f"CHANNELS count {n} (0 to 6 supported)", ln)
            need(2 + n, "CHANNELS")
            chs = [toks[k + 2 + i][0].lower() for i in range(n)]
            for c in chs:
                if c not in _ROT and c not in _POS:
                    raise FormatError(path, f"unknown channel {c!r} (CHANNELS {n} lists {n} names: "
                                            "wrong channel count?)", ln)
            if len(set(chs)) != n:
                raise FormatError(path, f"repeated channel in {chs}", ln)
            channels[stack[-1]] = chs
            chan_lines[stack[-1]] = ln
            k += 2 + n
        elif t.lower() in _ROT or t.lower() in _POS:
            raise FormatError(path, f"channel name {t!r} after the CHANNELS list: wrong channel count?", ln)
        else:
            raise FormatError(path, f"unexpected token {t!r} in HIERARCHY", ln)
    if stack or pending is not None:
        raise FormatError(path, "HIERARCHY braces not closed (truncated file?)", motion_line)
    if not names:
        raise FormatError(path, "no ROOT in HIERARCHY")
    # --- motion header
    i = motion_line + 1
    hdr: dict[str, tuple[str, int]] = {}
    while i < len(lines) and len(hdr) < 2:
        s = lines[i].strip()
        i += 1
        if not s:
            continue
        if ":" not in s:
            raise FormatError(path, f"expected 'Frames:' and 'Frame Time:', got {s[:40]!r}", i)
        key, val = s.split(":", 1)
        hdr[key.strip().lower()] = (val.strip(), i)
    if "frames" not in hdr or "frame time" not in hdr:
        raise FormatError(path, "MOTION section lacks 'Frames:' or 'Frame Time:'", motion_line + 1)
    try:
        n_frames = int(hdr["frames"][0])
    except ValueError:
        raise FormatError(path, f"'Frames: {hdr['frames'][0]}' is not a whole number", hdr["frames"][1]) from None
    dt = to_float(hdr["frame time"][0], path, hdr["frame time"][1], "Frame Time")
    if not MIN_FRAME_TIME <= dt <= MAX_FRAME_TIME:
        raise FormatError(path, f"Frame Time {dt:g} s is outside {MIN_FRAME_TIME:g}..{MAX_FRAME_TIME:g} s "
                                f"({1 / MAX_FRAME_TIME:g} to {1 / MIN_FRAME_TIME:g} frames per second)",
                          hdr["frame time"][1])
    if n_frames < 1:
        raise FormatError(path, f"'Frames: {n_frames}': no frames", hdr["frames"][1])
    data_lines = []
    data_no = []
    for j in range(i, len(lines)):
        s = lines[j].strip()
        if s:
            data_lines.append(s)
            data_no.append(j + 1)
    n_ch = sum(len(c) for c in channels)
    if len(data_lines) < n_frames:
        raise FormatError(path, f"declares {n_frames} frames but has {len(data_lines)} (truncated file?)",
                          data_no[-1] if data_no else None)
    if len(data_lines) > n_frames:
        raise FormatError(path, f"declares {n_frames} frames but has {len(data_lines)} data lines", data_no[n_frames])
    try:
        vals = np.array(" ".join(data_lines).split(), dtype=np.float64)
        ok = vals.size == n_frames * n_ch
    except ValueError:
        ok = False
    if not ok or not np.all(np.isfinite(vals)):
        for s, ln in zip(data_lines, data_no):
            parts = s.split()
            if len(parts) != n_ch:
                raise FormatError(path, f"frame line has {len(parts)} values, the channels need {n_ch}", ln)
            for p in parts:
                to_float(p, path, ln, "frame value")
        raise FormatError(path, "malformed MOTION data")  # pragma: no cover - the loop above finds it
    vals = vals.reshape(n_frames, n_ch)
    # --- build skeleton and motion
    J = len(names)
    off = np.array(offsets)
    rot_orders = []
    rot = np.empty((n_frames, J, 4))
    root_pos = np.broadcast_to(off[0], (n_frames, 3)).copy()
    c = 0
    for j in range(J):
        chs = channels[j]
        block = vals[:, c:c + len(chs)]
        c += len(chs)
        rch = [(ci, _ROT[ch]) for ci, ch in enumerate(chs) if ch in _ROT]
        pch = [(ci, _POS[ch]) for ci, ch in enumerate(chs) if ch in _POS]
        order = "".join(a for _, a in rch)
        rot_orders.append(order)
        if rch:
            rot[:, j] = R.from_euler(np.deg2rad(block[:, [ci for ci, _ in rch]]), order)
        else:
            rot[:, j] = (1.0, 0.0, 0.0, 0.0)
        if pch:
            if j == 0:
                for ci, ax in pch:
                    root_pos[:, ax] = off[0, ax] + block[:, ci]
            else:
                pv = block[:, [ci for ci, _ in pch]]
                if np.ptp(pv, axis=0).max() > 1e-6 * max(1.0, np.abs(pv).max()):
                    raise FormatError(path, f"joint {names[j]!r} has varying position channels "
                                            "(only the root may translate)", chan_lines[j])
                for ci, ax in pch:
                    off[j, ax] = block[0, ci]
    sk_kw = dict(name=path.stem, meta={})
    try:
        sk0 = Skeleton(tuple(names), tuple(parents), off, tuple(rot_orders), **sk_kw)
    except ValidationError as e:
        raise FormatError(path, str(e)) from None
    s = _choose_scale(sk0, scale, path)
    meta = {"format": "bvh", "bvh_scale": s, "bvh_channels": [list(c) for c in channels], "source": str(path)}
    sk = Skeleton(sk0.joint_names, sk0.parents, off * s, sk0.rot_orders, name=path.stem, meta=meta)
    info = parse_name(path)
    try:
        return Motion(sk, _snap_fps(1.0 / dt), root_pos * s, rot, label=label or info.get("label"),
                      actor=actor or info.get("actor"), source=str(path), meta={"format": "bvh"})
    except ValidationError as e:
        raise FormatError(path, str(e)) from None


def _snap_fps(fps: float) -> float:
    """``Frame Time: .0083333`` means 120 fps: snap to a whole rate within 0.05%."""
    r = round(fps)
    return float(r) if r > 0 and abs(fps - r) < 5e-4 * r else fps


def _choose_scale(sk: Skeleton, scale: float | str, path: Path) -> float:
    if scale != "auto":
        s = float(scale)
        if not s > 0:
            raise FormatError(path, f"scale must be positive, got {scale}")
        return s
    h = sk.rest_height()
    if h <= 0:
        raise FormatError(path, "rest pose has no height; pass scale= explicitly")
    best = min(UNIT_CANDIDATES.values(), key=lambda u: abs(np.log(h * u / 1.7)))
    return float(best)


def _fmt(v: float) -> str:
    return f"{v:.10g}"


def save_bvh(motion: Motion, path: str | Path, *, scale: float | None = None) -> None:
    """Write ``motion`` as a plain HIERARCHY/MOTION BVH (as Blender's importer expects).

    ``scale``: metres per file unit (default: the source BVH's, else 0.01 = cm).
    Joints with 3 dofs and identity ``axes`` keep their channel order; any other
    rotating joint (ASF bones with fewer dofs or a non-identity axis) is written
    with ``Zrotation Yrotation Xrotation``. Fixed joints with children get
    ``CHANNELS 0``; fixed leaves become ``End Site``.
    """
    from physaug.io.atomic import atomic_write_text

    sk = motion.skeleton
    s = float(scale if scale is not None else sk.meta.get("bvh_scale", 0.01))
    inv = 1.0 / s
    J = sk.n_joints
    kids = {j: sk.children(j) for j in range(J)}
    end_sites = set(sk.end_sites)
    ident = np.all(np.abs(sk.axes - np.array([1.0, 0, 0, 0])) < 1e-12, axis=-1)
    orders = []
    for j in range(J):
        o = sk.rot_orders[j]
        if j == 0 or o:
            orders.append(o if (len(o) == 3 and ident[j]) else "zyx")
        else:
            orders.append("")
    out = ["HIERARCHY"]

    def write(j: int, depth: int) -> None:
        ind = "\t" * depth
        if j in end_sites and depth > 0:
            out.append(f"{ind}End Site")
            out.append(f"{ind}{{")
            out.append(f"{ind}\tOFFSET " + " ".join(_fmt(v * inv) for v in sk.offsets[j]))
            out.append(f"{ind}}}")
            return
        out.append(f"{ind}{'ROOT' if j == 0 else 'JOINT'} {sk.joint_names[j]}")
        out.append(f"{ind}{{")
        o = sk.offsets[j] * inv
        out.append(f"{ind}\tOFFSET " + " ".join(_fmt(v) for v in o))
        rch = [f"{a.upper()}rotation" for a in orders[j]]
        chs = (["Xposition", "Yposition", "Zposition"] if j == 0 else []) + rch
        out.append(f"{ind}\tCHANNELS {len(chs)}" + "".join(" " + c for c in chs))
        for c in kids[j]:
            write(c, depth + 1)
        out.append(f"{ind}}}")

    write(0, 0)
    T = motion.n_frames
    cols = [(motion.root_pos - sk.offsets[0]) * inv]
    for j in range(J):
        if orders[j]:
            cols.append(np.rad2deg(R.to_euler(motion.rotations[:, j], orders[j])))
    data = np.concatenate(cols, axis=1)
    out += ["MOTION", f"Frames: {T}", f"Frame Time: {1.0 / motion.fps:.10g}"]
    out += [" ".join(_fmt(v) for v in row) for row in data]
    out.append("")
    atomic_write_text(path, "\n".join(out))
