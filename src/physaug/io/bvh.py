"""Biovision BVH files: any channel order, any rig.

* Rotation channels are applied in the listed order as a matrix product
  (``Zrotation Yrotation Xrotation`` = ``Rz Ry Rx``), which is the joint's
  ``rot_orders`` entry; the rest pose is the identity everywhere.
* Position channels: the root's world position is its ``OFFSET`` plus its
  position channels; on any other joint they give its local position in place
  of its ``OFFSET`` (as Blender reads them; MotionBuilder writes them on every
  joint). Constant ones become the joint's offset; moving ones below the root
  read as their mean local position (``skeleton.meta["bvh_moving_joints"]``
  names those joints and their spread, m).
* Static top nodes (a ``Reference`` node above a translating hips): joints above
  the first joint with moving position channels whose channels are constant and
  which have one child each fold into the root's world transform; they are kept
  in ``skeleton.meta["bvh_top"]`` and written back.
* ``End Site`` becomes a fixed joint ``<parent>_end``.
* Up axis: physaug is Y up. A file whose posed figure stands along Z (its vertical
  extent along Z clearly the largest) is turned to Y up on reading (every joint's
  ``axes`` is the turn, so the Euler channels keep their meaning) and back on
  writing; ``skeleton.meta["bvh_up"]`` is ``"y"`` or ``"z"``.
* Units: BVH does not say. ``scale="auto"`` picks, among metres, centimetres,
  millimetres, inches and CMU units (1/0.45 inch), the one that makes the
  figure closest to 1.7 m tall (its height: the 95th percentile over sampled
  frames of the posed figure's vertical extent, or the rest pose's where taller);
  the choice is kept in ``skeleton.meta["bvh_scale"]`` and used again when writing.
* ``skeleton.meta["pose_hint"]``: the local rotations of a frame where the figure stands tallest.
* Writing a skeleton read from a BVH keeps its channel lists, top nodes and up axis.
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
from physaug.tree_fk import tree_fk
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
    return _build(path, names, parents, np.array(offsets), channels, vals, dt, scale, label, actor)


def _blocks(channels: list[list[str]], vals: np.ndarray) -> list[np.ndarray]:
    """Each joint's ``[T, n_channels]`` slice of the frame data."""
    out, c = [], 0
    for chs in channels:
        out.append(vals[:, c:c + len(chs)])
        c += len(chs)
    return out


def _joint_channels(chs: list[str], block: np.ndarray, offset: np.ndarray) -> tuple[str, np.ndarray, np.ndarray]:
    """``(rotation order, local rotations [T, 4], local positions [T, 3])`` of one joint: its position channels
    give its local position in place of its OFFSET (axes without a channel keep the OFFSET's)."""
    rch = [(ci, _ROT[ch]) for ci, ch in enumerate(chs) if ch in _ROT]
    order = "".join(a for _, a in rch)
    T = block.shape[0]
    rot = R.from_euler(np.deg2rad(block[:, [ci for ci, _ in rch]]), order) if rch else R.identity((T,))
    pos = np.broadcast_to(offset, (T, 3)).copy()
    for ci, ch in enumerate(chs):
        if ch in _POS:
            pos[:, _POS[ch]] = block[:, ci]
    return order, rot, pos


def _root_channel_pos(chs: list[str], block: np.ndarray) -> np.ndarray:
    """``[T, 3]`` the root's position channels (0 on axes without one)."""
    out = np.zeros((block.shape[0], 3))
    for ci, ch in enumerate(chs):
        if ch in _POS:
            out[:, _POS[ch]] = block[:, ci]
    return out


def _varies(block: np.ndarray) -> bool:
    return bool(block.size) and float(np.ptp(block, axis=0).max()) > 1e-6 * max(1.0, float(np.abs(block).max()))


def _static_top(parents: list[int], channels: list[list[str]], blocks: list[np.ndarray]) -> int:
    """Index of the real root below a chain of static top nodes (0 if there is none): the first joint with
    moving position channels, when every joint above it is static (constant channels) with that one child."""
    moving = [j for j in range(1, len(parents)) if any(c in _POS for c in channels[j])
              and _varies(blocks[j][:, [i for i, c in enumerate(channels[j]) if c in _POS]])]
    if not moving or _varies(blocks[0][:, [i for i, c in enumerate(channels[0]) if c in _POS]]):
        return 0
    r = moving[0]
    chain = []
    j = parents[r]
    while j != -1:
        chain.append(j)
        j = parents[j]
    for j in chain:
        if _varies(blocks[j]) or sum(1 for p in parents if p == j) != 1:
            return 0
    return r


def _up_axis(parents, offsets, rots, root) -> str:
    """``"y"`` or ``"z"``: the file's up axis, from the posed figure (sampled frames): Z when the figure's
    vertical extent along Z is clearly the largest (1.2x Y's), the joints mostly above the root along +Z."""
    T = rots.shape[0]
    sel = np.unique(np.linspace(0, T - 1, min(T, 60)).astype(int))
    p = tree_fk(tuple(parents), offsets, rots[sel], root[sel])[0]
    ext = np.median(p.max(axis=1) - p.min(axis=1), axis=0)  # [3]
    if ext[2] > 1.2 * ext[1] and ext[2] >= ext[0]:
        above = np.mean(p[..., 2] > p[:, :1, 2])
        if above >= 0.5:
            return "z"
    return "y"


def _pose_hint(parents, offsets, rots, root) -> np.ndarray:
    """``[J, 4]`` the local rotations of the frame (of up to 60 sampled) where the figure stands tallest: a
    natural pose to measure a rig by when its zero pose is no standing figure."""
    T = rots.shape[0]
    sel = np.unique(np.linspace(0, T - 1, min(T, 60)).astype(int))
    y = tree_fk(tuple(parents), offsets, rots[sel], root[sel])[0][..., 1]
    return rots[sel[int(np.argmax(y.max(axis=1) - y.min(axis=1)))]]


#: Z-up file frame -> physaug (Y up): (x, y, z) -> (x, z, -y)
_Q_ZUP = R.from_axis_angle(np.array([1.0, 0.0, 0.0]), -np.pi / 2)


def _fold_top(r: int, names, parents, off, channels, blocks, meta: dict):
    """Fold the static top nodes above joint ``r`` into its world transform; returns the joints from ``r`` on
    (``names, parents, offsets, channels, blocks``) and the root's ``[T, 3]`` position and ``[T, 4]`` rotation.
    The top nodes and their transform go to ``meta`` (``bvh_top``, ``bvh_top_transform``) for writing back."""
    P, Q = np.zeros(3), R.identity()
    chain, j = [], r
    while parents[j] != -1:
        j = parents[j]
        chain.append(j)
    top = []
    for j in reversed(chain):
        _, q, pos = _joint_channels(channels[j], blocks[j][:1], off[j])
        if j == 0:  # the root's world position is its OFFSET plus its position channels
            P = off[0] + _root_channel_pos(channels[0], blocks[0])[0]
        else:
            P = P + R.apply(Q, pos[0])
        Q = R.mul(Q, q[0])
        top.append({"name": names[j], "offset": off[j].tolist(), "channels": list(channels[j]),
                    "values": blocks[j][0].tolist()})
    _, q_r, pos_r = _joint_channels(channels[r], blocks[r], off[r])
    keep = list(range(r, len(names)))
    remap = {old: new for new, old in enumerate(keep)}
    meta["bvh_top"] = top
    meta["bvh_top_transform"] = {"pos": P.tolist(), "quat": Q.tolist(), "root_offset": list(map(float, off[r]))}
    new_off = np.vstack([P + R.apply(Q, off[r])[None], off[keep[1:]]])
    return ([names[j] for j in keep], [-1] + [remap[parents[j]] for j in keep[1:]], new_off,
            [channels[j] for j in keep], [blocks[j] for j in keep], P + R.apply(Q, pos_r), R.mul(Q, q_r))


def _local_motion(names, channels, blocks, off, meta: dict):
    """``(offsets [J, 3], rotation orders, local rotations [T, J, 4])``; position channels below the root give
    the joint's offset (their mean where they move, noted in ``meta["bvh_moving_joints"]``)."""
    T = blocks[0].shape[0]
    J = len(names)
    off = np.array(off, dtype=float)
    orders, rot, moving = [], np.empty((T, J, 4)), {}
    for j in range(J):
        o, q, pos = _joint_channels(channels[j], blocks[j], off[j])
        orders.append(o)
        rot[:, j] = q
        if j and any(c in _POS for c in channels[j]):
            if _varies(pos):
                moving[names[j]] = float(np.ptp(pos, axis=0).max())
            off[j] = pos.mean(axis=0)
    if moving:
        meta["bvh_moving_joints"] = moving
    return off, orders, rot


def _build(path: Path, names, parents, off, channels, vals, dt, scale, label, actor) -> Motion:
    blocks = _blocks(channels, vals)
    meta: dict = {"format": "bvh", "source": str(path)}
    r = _static_top(parents, channels, blocks)
    root_rot = None
    if r:
        names, parents, off, channels, blocks, root_pos, root_rot = _fold_top(r, names, parents, off, channels,
                                                                             blocks, meta)
    else:
        root_pos = off[0] + _root_channel_pos(channels[0], blocks[0])
    off, rot_orders, rot = _local_motion(names, channels, blocks, off, meta)
    if root_rot is not None:
        rot[:, 0] = root_rot
    up = _up_axis(parents, off, rot, root_pos)
    if up == "z":
        off = R.apply(_Q_ZUP, off)
        root_pos = R.apply(_Q_ZUP, root_pos)
        rot = R.mul(R.mul(_Q_ZUP, rot), R.conj(_Q_ZUP))
    meta["bvh_up"] = up
    meta["pose_hint"] = _pose_hint(parents, off, rot, root_pos).tolist()
    axes = np.broadcast_to(_Q_ZUP if up == "z" else R.identity(), (len(names), 4))
    try:
        sk0 = Skeleton(tuple(names), tuple(parents), off, tuple(rot_orders), axes=axes, name=path.stem)
    except ValidationError as e:
        raise FormatError(path, str(e)) from None
    s = _choose_scale(sk0, scale, path, rot, root_pos)
    meta.update({"bvh_scale": s, "bvh_channels": [list(c) for c in channels]})
    sk = Skeleton(sk0.joint_names, sk0.parents, off * s, sk0.rot_orders, axes=axes, name=path.stem, meta=meta)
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


def _choose_scale(sk: Skeleton, scale: float | str, path: Path, rot: np.ndarray, root: np.ndarray) -> float:
    """Metres per file unit: ``scale``, or for ``"auto"`` the unit that makes the figure's height (the 95th
    percentile over sampled frames of its vertical extent, as the posed figure stands; the rest pose where
    that is taller) nearest 1.7 m."""
    if scale != "auto":
        s = float(scale)
        if not s > 0:
            raise FormatError(path, f"scale must be positive, got {scale}")
        return s
    T = rot.shape[0]
    sel = np.unique(np.linspace(0, T - 1, min(T, 60)).astype(int))
    y = tree_fk(sk.parents, sk.offsets, rot[sel], root[sel])[0][..., 1]
    h = max(float(np.percentile(y.max(axis=1) - y.min(axis=1), 95)), sk.rest_height())
    if not h > 0:
        raise FormatError(path, "the figure has no height; pass scale= explicitly")
    best = min(UNIT_CANDIDATES.values(), key=lambda u: abs(np.log(h * u / 1.7)))
    return float(best)


def _fmt(v: float) -> str:
    return f"{v:.10g}"


def _source_layout(sk: Skeleton) -> list[list[str]] | None:
    """The source BVH's channel lists, when ``sk`` is the skeleton they were read with (else ``None``)."""
    chs = sk.meta.get("bvh_channels")
    if not chs or len(chs) != sk.n_joints or sk.meta.get("format") != "bvh":
        return None
    for c, o in zip(chs, sk.rot_orders):
        if "".join(_ROT[x] for x in c if x in _ROT) != o:
            return None
    return [list(c) for c in chs]


def save_bvh(motion: Motion, path: str | Path, *, scale: float | None = None) -> None:
    """Write ``motion`` as a plain HIERARCHY/MOTION BVH (as Blender's importer expects).

    ``scale``: metres per file unit (default: the source BVH's, else 0.01 = cm).
    A skeleton read from a BVH is written as it was read: its channel lists (order, position channels on
    any joint, with the joint's OFFSET as their value), its static top nodes and its up axis. Otherwise
    joints with 3 dofs and identity ``axes`` keep their channel order; any other rotating joint (ASF bones
    with fewer dofs or a non-identity axis) is written with ``Zrotation Yrotation Xrotation``. Fixed joints
    with children get ``CHANNELS 0``; fixed leaves become ``End Site``.
    """
    from physaug.io.atomic import atomic_write_text

    sk = motion.skeleton
    s = float(scale if scale is not None else sk.meta.get("bvh_scale", 0.01))
    inv = 1.0 / s
    J = sk.n_joints
    kids = {j: sk.children(j) for j in range(J)}
    end_sites = set(sk.end_sites)
    layout = _source_layout(sk)
    zup = layout is not None and sk.meta.get("bvh_up") == "z"
    top = sk.meta.get("bvh_top") if layout is not None else None
    # back to the file's frame: Z up (offsets, root, rotations), then below the static top nodes
    offsets = np.array(sk.offsets)
    root_pos = np.array(motion.root_pos)
    rots = np.array(motion.rotations)
    if zup:
        qi = R.conj(_Q_ZUP)
        offsets = R.apply(qi, offsets)
        root_pos = R.apply(qi, root_pos)
        rots = R.mul(R.mul(qi, rots), _Q_ZUP)
    if top:
        tt = sk.meta["bvh_top_transform"]
        Pt, Qt = np.array(tt["pos"]) * s, np.array(tt["quat"])
        local_root = R.apply(R.conj(Qt), root_pos - Pt)
        rots[:, 0] = R.mul(R.conj(Qt), rots[:, 0])
        offsets[0] = np.array(tt["root_offset"]) * s
    ident = np.all(np.abs(sk.axes - np.array([1.0, 0, 0, 0])) < 1e-12, axis=-1) | zup
    orders = []
    for j in range(J):
        o = sk.rot_orders[j]
        if j == 0 or o:
            orders.append(o if (len(o) == 3 and ident[j]) or layout is not None else "zyx")
        else:
            orders.append("")
    if layout is None:
        layout = [(["xposition", "yposition", "zposition"] if j == 0 else []) + [f"{a}rotation" for a in orders[j]]
                  for j in range(J)]
    out = ["HIERARCHY"]
    cols: list[np.ndarray] = []
    T = motion.n_frames
    depth0 = 0
    for d, node in enumerate(top or []):
        ind = "\t" * d
        out += [f"{ind}{'ROOT' if d == 0 else 'JOINT'} {node['name']}", f"{ind}{{",
                f"{ind}\tOFFSET " + " ".join(_fmt(v) for v in node["offset"]),
                f"{ind}\tCHANNELS {len(node['channels'])}" + "".join(" " + _CH_NAME[c] for c in node["channels"])]
        cols.append(np.broadcast_to(np.array(node["values"], dtype=float), (T, len(node["channels"]))))
        depth0 = d + 1

    def write(j: int, depth: int) -> None:
        ind = "\t" * depth
        if j in end_sites and depth > depth0 and not layout[j]:
            out.append(f"{ind}End Site")
            out.append(f"{ind}{{")
            out.append(f"{ind}\tOFFSET " + " ".join(_fmt(v * inv) for v in offsets[j]))
            out.append(f"{ind}}}")
            return
        out.append(f"{ind}{'ROOT' if depth == 0 else 'JOINT'} {sk.joint_names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET " + " ".join(_fmt(v * inv) for v in offsets[j]))
        chs = layout[j]
        out.append(f"{ind}\tCHANNELS {len(chs)}" + "".join(" " + _CH_NAME[c] for c in chs))
        if j == 0:
            pos = local_root if top else root_pos - offsets[0]
        else:
            pos = np.broadcast_to(offsets[j], (T, 3))
        eul = np.rad2deg(R.to_euler(rots[:, j], orders[j])) if orders[j] else np.zeros((T, 0))
        k = 0
        for c in chs:
            if c in _POS:
                cols.append(pos[:, _POS[c]:_POS[c] + 1] * inv)
            else:
                cols.append(eul[:, k:k + 1])
                k += 1
        for c in kids[j]:
            write(c, depth + 1)
        out.append(f"{ind}}}")

    write(0, depth0)
    for d in reversed(range(depth0)):
        out.append("\t" * d + "}")
    data = np.concatenate(cols, axis=1) if cols else np.zeros((T, 0))
    out += ["MOTION", f"Frames: {T}", f"Frame Time: {1.0 / motion.fps:.10g}"]
    out += [" ".join(_fmt(v) for v in row) for row in data]
    out.append("")
    atomic_write_text(path, "\n".join(out))


_CH_NAME = {**{k: k[0].upper() + "rotation" for k in _ROT}, **{k: k[0].upper() + "position" for k in _POS}}
