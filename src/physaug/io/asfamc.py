"""Acclaim ASF (skeleton) and AMC (motion) files, as used by HDM05 and CMU.

Mapping to :class:`~physaug.types.Skeleton`:

* one joint for the root and one per ASF bone, placed at the bone's *start*
  (its parent's tip); a leaf bone also gets an end-site joint ``<bone>_end``
  at its tip. So CMU/HDM05's 30 bones give 31 + 7 = 38 joints.
* lengths: ``:units length L`` means the file's length unit is ``1/L`` inch;
  lengths and root translations are converted to metres
  (``m = value * 0.0254 / L``; CMU and HDM05 use ``L = 0.45``).
* angles: ``angle deg`` (default) or ``rad``; radians inside.
* rotations: Acclaim Euler angles are about **static** axes, so
  ``dof rx ry rz`` and ``axis ... XYZ`` mean ``R = Rz Ry Rx``; the joint's
  rotation order (matrix product order) is the dof list reversed. A bone's
  local rotation is ``C M C^-1`` with ``C`` its ``axis`` and ``M`` its AMC
  rotation, which is exactly the Skeleton's ``axes``/``rot_orders`` model.
* frame numbers may start above 1 (CMU excerpts); they must run on without
  gaps. The first frame number is kept as ``motion.meta["first_frame"]``.
"""
from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from physaug import rotations as R
from physaug.conventions import INCH
from physaug.errors import FormatError, ValidationError
from physaug.io._text import read_text, to_float
from physaug.io.atomic import atomic_write_text
from physaug.io.names import parse_name
from physaug.types import Motion, Skeleton

_DOF_AXES = {"rx": "x", "ry": "y", "rz": "z"}


# ---------------------------------------------------------------------------
# ASF
# ---------------------------------------------------------------------------
def _euler_static(values_deg: list[float], order: str, to_rad: float) -> np.ndarray:
    """Quaternion of static-axis Euler angles given in file order (``"XYZ"``: x first)."""
    order = order.lower()
    vals = np.array(values_deg[::-1]) * to_rad
    return R.from_euler(vals, order[::-1])


@dataclass
class _AsfSections:
    """What the lines of an ASF file say, section by section, before the tree is checked.

    ``root`` maps a root keyword to ``(tokens, line)``; a bone is a dict of its block's fields plus its
    ``"line"``; ``hier_line`` is the line of each parent's last :hierarchy entry."""

    name: str
    units: dict[str, str] = field(default_factory=dict)
    root: dict[str, tuple[list[str], int]] = field(default_factory=dict)
    bones: dict[str, dict[str, Any]] = field(default_factory=dict)
    bone_order: list[str] = field(default_factory=list)
    hierarchy: dict[str, list[str]] = field(default_factory=dict)
    hier_line: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class _AsfJoint:
    """One joint of the Skeleton being built (offset in metres, axis a quaternion, limits in radians)."""

    name: str
    parent: int
    offset: np.ndarray
    rot_order: str
    axis: np.ndarray
    limits: np.ndarray | None


def load_asf(path: str | Path) -> Skeleton:
    """Read an ASF skeleton file. Raises :class:`FormatError` on bad input."""
    path = Path(path)
    asf = _read_asf_sections(path, read_text(path).splitlines())
    length_unit, angle_unit, to_rad = _asf_units(path, asf.units)
    scale = INCH / length_unit
    order_toks, root_axis = _asf_root_order_axis(path, asf.root)
    root_position = np.array(_asf_root_vec(path, asf.root, "position")) * scale
    root_orient = _euler_static(_asf_root_vec(path, asf.root, "orientation"), root_axis, to_rad)
    parent_of = _asf_parents(path, asf)
    _check_reachable(path, asf, parent_of)
    order = _depth_first(asf.hierarchy)
    root = _AsfJoint("root", -1, root_position, "".join(_DOF_AXES[t] for t in order_toks if t.startswith("r"))[::-1],
                     root_orient, None)
    joints, tips = _asf_bone_joints(path, asf, order, parent_of, root, scale, to_rad)
    leaves = {b for b in order if b != "root" and not asf.hierarchy.get(b)}
    joints = _with_end_sites(joints, tips, leaves)
    meta = {"format": "asf", "asf_length": length_unit, "asf_angle": angle_unit,
            "asf_root_order": [t.upper() for t in order_toks], "asf_root_axis": root_axis.upper(), "source": str(path)}
    try:
        return Skeleton(
            tuple(j.name for j in joints), tuple(j.parent for j in joints), np.array([j.offset for j in joints]),
            tuple(j.rot_order for j in joints), axes=np.array([j.axis for j in joints]),
            limits=tuple(j.limits for j in joints), name=asf.name, meta=meta,
        )
    except ValidationError as e:
        raise FormatError(path, str(e)) from None


def _read_asf_sections(path: Path, lines: list[str]) -> _AsfSections:
    """Sort the file's lines into its sections (:units, :root, :bonedata, :hierarchy); checks each line."""
    asf = _AsfSections(name=path.stem)
    section = None
    cur: dict[str, Any] | None = None
    i = 0
    seen_keyword = False
    while i < len(lines):
        raw = lines[i]
        ln = i + 1
        i += 1
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        toks = s.split()
        if s.startswith(":"):
            seen_keyword = True
            section = toks[0][1:].lower()
            if section == "name" and len(toks) > 1:
                asf.name = toks[1]
            continue
        if not seen_keyword:
            raise FormatError(path, f"not an ASF file (expected ':version', ':units', ... got {s[:40]!r})", ln)
        if section == "units":
            if len(toks) >= 2:
                asf.units[toks[0].lower()] = toks[1]
        elif section == "root":
            asf.root[toks[0].lower()] = (toks[1:], ln)
        elif section == "bonedata":
            cur, i = _bonedata_line(path, asf, cur, s, toks, ln, lines, i)
        elif section == "hierarchy":
            _hierarchy_line(asf, toks, ln)
        # documentation, version: ignored
    if cur is not None:
        raise FormatError(path, "bone block not closed by 'end' (truncated file?)", cur["line"])
    if not asf.bones:
        raise FormatError(path, "no :bonedata bones")
    if not asf.hierarchy:
        raise FormatError(path, "no :hierarchy section")
    return asf


def _bonedata_line(path: Path, asf: _AsfSections, cur: dict[str, Any] | None, s: str, toks: list[str], ln: int,
                   lines: list[str], i: int) -> tuple[dict[str, Any] | None, int]:
    """One line of :bonedata: opens, fills or closes a bone block. Returns the open block (or None) and the
    index of the next line to read (a ``limits`` entry reads on over one line per dof)."""
    if toks[0] == "begin":
        return {"line": ln}, i
    if toks[0] == "end":
        _close_bone(path, asf, cur, ln)
        return None, i
    if cur is None:
        raise FormatError(path, f"bone data outside a begin/end block: {s[:40]!r}", ln)
    key = toks[0].lower()
    if key == "limits":
        lim_lines = [s[len(toks[0]):]]
        n = len(cur.get("dof", []))
        while len(lim_lines) < n and i < len(lines):
            lim_lines.append(lines[i])
            i += 1
        cur["limits"] = _limits(path, lim_lines, ln)
    elif key in _BONE_FIELDS:
        cur[key] = _BONE_FIELDS[key](path, toks, ln)
    # bodymass, cofmass, id: ignored
    return cur, i


def _close_bone(path: Path, asf: _AsfSections, cur: dict[str, Any] | None, ln: int) -> None:
    """Check a finished bone block and add it to ``asf``."""
    if cur is None:
        raise FormatError(path, "'end' without 'begin' in :bonedata", ln)
    for req in ("name", "direction", "length"):
        if req not in cur:
            raise FormatError(path, f"bone block missing '{req}'", cur["line"])
    if cur["name"] in asf.bones or cur["name"] == "root":
        raise FormatError(path, f"bone {cur['name']!r} defined twice", cur["line"])
    asf.bones[cur["name"]] = cur
    asf.bone_order.append(cur["name"])


def _bone_name(path: Path, toks: list[str], ln: int) -> str:
    if len(toks) < 2:
        raise FormatError(path, "bone 'name' without a value", ln)
    return toks[1]


def _bone_direction(path: Path, toks: list[str], ln: int) -> list[float]:
    if len(toks) != 4:
        raise FormatError(path, f"'direction' needs 3 numbers, got {len(toks) - 1}", ln)
    return [to_float(t, path, ln, "direction") for t in toks[1:]]


def _bone_length(path: Path, toks: list[str], ln: int) -> float:
    if len(toks) != 2:
        raise FormatError(path, "'length' needs one number", ln)
    length = to_float(toks[1], path, ln, "length")
    if length < 0:
        raise FormatError(path, f"negative bone length {length}", ln)
    return length


def _bone_axis(path: Path, toks: list[str], ln: int) -> tuple[list[float], str]:
    if len(toks) != 5 or not re.fullmatch(r"[XYZxyz]{3}", toks[4]):
        raise FormatError(path, "'axis' needs 3 angles and an order such as XYZ", ln)
    return [to_float(t, path, ln, "axis") for t in toks[1:4]], toks[4]


def _bone_dof(path: Path, toks: list[str], ln: int) -> list[str]:
    dofs = [t.lower() for t in toks[1:]]
    for d in dofs:
        if d not in _DOF_AXES:
            raise FormatError(path, f"unsupported dof {d!r} (only rx ry rz are supported)", ln)
    if len(set(dofs)) != len(dofs):
        raise FormatError(path, f"repeated dof in {dofs}", ln)
    return dofs


#: the parser of each bone-block field but ``limits`` (which spans lines)
_BONE_FIELDS = {"name": _bone_name, "direction": _bone_direction, "length": _bone_length, "axis": _bone_axis,
                "dof": _bone_dof}


def _limits(path: Path, lim_lines: list[str], ln: int) -> list[list[float]]:
    """``[[min, max], ...]`` from a ``limits`` entry's lines (file units, file dof order)."""
    lims = []
    for k, lt in enumerate(lim_lines):
        nums = re.findall(r"[-+]?(?:inf|[0-9.]+(?:e[-+]?[0-9]+)?)", lt, flags=re.I)
        if len(nums) != 2:
            raise FormatError(path, f"limits entry {lt.strip()!r} is not '(min max)'", ln + k)
        lims.append([float(nums[0]), float(nums[1])])
    return lims


def _hierarchy_line(asf: _AsfSections, toks: list[str], ln: int) -> None:
    """One line of :hierarchy: ``parent child child ...`` (``begin``/``end`` skipped)."""
    if toks[0] in ("begin", "end"):
        return
    parent = toks[0]
    if parent in asf.hierarchy:
        asf.hierarchy[parent].extend(toks[1:])
    else:
        asf.hierarchy[parent] = list(toks[1:])
    asf.hier_line[parent] = ln


def _asf_units(path: Path, units: dict[str, str]) -> tuple[float, str, float]:
    """``(length unit L, "deg" | "rad", radians per file angle unit)`` from :units."""
    try:
        length_unit = float(units.get("length", "1.0"))
    except ValueError:
        raise FormatError(path, f"bad ':units length' {units.get('length')!r}") from None
    if not length_unit > 0:
        raise FormatError(path, f"':units length' must be positive, got {length_unit}")
    angle_unit = units.get("angle", "deg").lower()
    if angle_unit not in ("deg", "rad"):
        raise FormatError(path, f"':units angle' must be deg or rad, got {angle_unit!r}")
    return length_unit, angle_unit, (np.pi / 180 if angle_unit == "deg" else 1.0)


def _asf_root_order_axis(path: Path, root: dict[str, tuple[list[str], int]]) -> tuple[list[str], str]:
    """The root's channel ``order`` (lower case, file order) and its ``axis`` order (``"XYZ"``)."""
    order_toks = [t.lower() for t in root.get("order", (["tx", "ty", "tz", "rx", "ry", "rz"], 0))[0]]
    if sorted(order_toks) != ["rx", "ry", "rz", "tx", "ty", "tz"]:
        raise FormatError(path, f"root 'order' must list TX TY TZ RX RY RZ in some order, got {order_toks}",
                          root.get("order", (None, None))[1])
    root_axis = root.get("axis", (["XYZ"], 0))[0][0]
    if not re.fullmatch(r"[XYZxyz]{3}", root_axis):
        raise FormatError(path, f"root 'axis' {root_axis!r} is not an order like XYZ", root.get("axis", (0, None))[1])
    return order_toks, root_axis


def _asf_root_vec(path: Path, root: dict[str, tuple[list[str], int]], key: str) -> list[float]:
    """The root's ``position`` or ``orientation``: 3 numbers in file units (default zeros)."""
    toks, ln = root.get(key, (["0", "0", "0"], None))
    if len(toks) != 3:
        raise FormatError(path, f"root '{key}' needs 3 numbers", ln)
    return [to_float(t, path, ln or 0, f"root {key}") for t in toks]


def _asf_parents(path: Path, asf: _AsfSections) -> dict[str, str]:
    """``{bone: parent}`` from :hierarchy; every name must be a bone (or ``root``), every bone one parent."""
    parent_of: dict[str, str] = {}
    for parent, kids in asf.hierarchy.items():
        if parent != "root" and parent not in asf.bones:
            raise FormatError(path, f"hierarchy names unknown parent {parent!r}", asf.hier_line[parent])
        for k in kids:
            if k not in asf.bones:
                raise FormatError(path, f"hierarchy names unknown bone {k!r}", asf.hier_line[parent])
            if k in parent_of:
                raise FormatError(path, f"bone {k!r} has two parents ({parent_of[k]!r}, {parent!r})",
                                  asf.hier_line[parent])
            parent_of[k] = parent
    return parent_of


def _check_reachable(path: Path, asf: _AsfSections, parent_of: dict[str, str]) -> None:
    """Every bone hangs below ``root``, reached once (the tree has no cycle)."""
    hierarchy, hier_line = asf.hierarchy, asf.hier_line
    stack = ["root"]
    visited = {"root"}
    while stack:
        b = stack.pop(0)
        for k in hierarchy.get(b, []):
            if k in visited:
                raise FormatError(path, f"hierarchy has a cycle through bone {k!r}", hier_line.get(b))
            visited.add(k)
            stack.append(k)
    missing = [b for b in asf.bone_order if b not in visited]
    if missing:
        cyc = [b for b in missing if b in parent_of]
        why = "a cycle (not reachable from root)" if cyc else "no parent in :hierarchy"
        raise FormatError(path, f"bones {missing[:5]} have {why}", hier_line.get(parent_of.get(missing[0], ""), None))


def _depth_first(hierarchy: dict[str, list[str]]) -> list[str]:
    """``root`` and the bones depth first, parents before children (the tree is known to be acyclic)."""
    order: list[str] = []

    def dfs(b: str) -> None:
        order.append(b)
        for k in hierarchy.get(b, []):
            dfs(k)

    dfs("root")
    return order


def _asf_bone_joints(path: Path, asf: _AsfSections, order: list[str], parent_of: dict[str, str], root: _AsfJoint,
                     scale: float, to_rad: float) -> tuple[list[_AsfJoint], dict[str, np.ndarray]]:
    """The root and one joint per bone, in ``order``; each bone's joint sits at its parent's tip.

    Returns the joints and each bone's tip offset ``[3]`` (metres, in the bone's own joint frame)."""
    joints = [root]
    index = {"root": 0}
    tip: dict[str, np.ndarray] = {"root": np.zeros(3)}
    for b in order[1:]:
        d = asf.bones[b]
        direction = np.array(d["direction"], dtype=float)
        nd = np.linalg.norm(direction)
        if nd < 1e-12 and d["length"] > 0:
            raise FormatError(path, f"bone {b!r} has a zero direction", d["line"])
        direction = direction / nd if nd > 1e-12 else np.array([0.0, 1.0, 0.0])
        p = parent_of[b]
        index[b] = len(joints)
        dofs = d.get("dof", [])
        axis = _euler_static(d["axis"][0], d["axis"][1], to_rad) if "axis" in d else R.identity()
        lim = d.get("limits")
        if lim is not None and len(lim) != len(dofs):
            raise FormatError(path, f"bone {b!r}: {len(lim)} limits for {len(dofs)} dofs", d["line"])
        limits = None if lim is None else np.array(lim[::-1], dtype=float) * to_rad
        joints.append(_AsfJoint(b, index[p], tip[p], "".join(_DOF_AXES[x] for x in dofs)[::-1], axis, limits))
        tip[b] = direction * d["length"] * scale
    return joints, tip


def _with_end_sites(joints: list[_AsfJoint], tips: dict[str, np.ndarray], leaves: set[str]) -> list[_AsfJoint]:
    """The joints with an end site ``<bone>_end`` (no dofs) after each leaf bone, at its tip; parents re-indexed."""
    out: list[_AsfJoint] = []
    remap: dict[int, int] = {}
    for j, jt in enumerate(joints):
        remap[j] = len(out)
        out.append(dataclasses.replace(jt, parent=-1 if jt.parent < 0 else remap[jt.parent]))
        if jt.name in leaves:
            out.append(_AsfJoint(f"{jt.name}_end", remap[j], tips[jt.name], "", R.identity(), None))
    return out


# ---------------------------------------------------------------------------
# AMC
# ---------------------------------------------------------------------------
def _amc_slow_check(path: Path, frames: list[tuple[int, int]], names: list[str], rests: list[str],
                    lines_no: list[int], expected: dict[str, int]) -> None:
    """Locate and report the first structural fault (only run when the fast path fails)."""
    for f, (lo, hi) in enumerate(frames):
        seen = set()
        for k in range(lo, hi):
            n = names[k]
            if n not in expected:
                raise FormatError(path, f"joint {n!r} is not in the skeleton (ASF)", lines_no[k])
            if n in seen:
                raise FormatError(path, f"joint {n!r} appears twice in one frame", lines_no[k])
            seen.add(n)
            vals = rests[k].split()
            if len(vals) != expected[n]:
                raise FormatError(path, f"joint {n!r} has {len(vals)} values, its dofs need {expected[n]}", lines_no[k])
            for v in vals:
                to_float(v, path, lines_no[k], f"joint {n!r}")
        miss = [n for n in expected if n not in seen]
        if miss:
            at = lines_no[lo] - 1 if lo < len(lines_no) else (lines_no[-1] if lines_no else None)
            hint = " (truncated file?)" if f == len(frames) - 1 else ""
            raise FormatError(path, f"frame {f + 1} lacks joints {miss[:6]}{hint}", at)


def load_amc(path: str | Path, skeleton: Skeleton | str | Path | None = None, *,
             label: str | None = None, actor: str | None = None, fps: float = 120.0) -> Motion:
    """Read an AMC motion on its ASF skeleton.

    Args:
        path: the ``.amc`` file.
        skeleton: a Skeleton from :func:`load_asf`, or the ASF path; default:
            found by :func:`find_asf`.
        label, actor: override what the file name tells (see
            :func:`physaug.io.names.parse_name`).
        fps: AMC files do not store their rate; HDM05 and CMU are 120 Hz.
    """
    path = Path(path)
    if skeleton is None:
        skeleton = find_asf(path)
    if not isinstance(skeleton, Skeleton):
        skeleton = _load_asf_cached(skeleton)
    sk = skeleton
    text = read_text(path)
    to_rad = np.pi / 180.0 if sk.meta.get("asf_angle", "deg") == "deg" else 1.0
    names: list[str] = []
    rests: list[str] = []
    lines_no: list[int] = []
    frame_starts: list[int] = []
    frame_numbers: list[int] = []
    frame_lines: list[int] = []
    for ln, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        if not s or s[0] == "#":
            continue
        if s[0] == ":":
            up = s.upper()
            if up.startswith(":RADIANS"):
                to_rad = 1.0
            elif up.startswith(":DEGREES"):
                to_rad = np.pi / 180.0
            continue
        if s.isdigit():
            frame_numbers.append(int(s))
            frame_starts.append(len(names))
            frame_lines.append(ln)
            continue
        if not frame_numbers:
            raise FormatError(path, f"data before the first frame number: {s[:40]!r} (not an AMC file?)", ln)
        parts = s.split(None, 1)
        names.append(parts[0])
        rests.append(parts[1] if len(parts) > 1 else "")
        lines_no.append(ln)
    if not frame_numbers:
        raise FormatError(path, "no frames (not an AMC file, or empty)")
    fn = np.array(frame_numbers)
    if np.any(np.diff(fn) != 1):
        k = int(np.argmax(np.diff(fn) != 1)) + 1
        raise FormatError(path, f"frame number {fn[k]} follows {fn[k - 1]}: frames must run on without gaps",
                          frame_lines[k])
    frames = list(zip(frame_starts, frame_starts[1:] + [len(names)]))
    # expected joints: the ASF bones with dofs (+ root)
    expected: dict[str, int] = {}
    for j, n in enumerate(sk.joint_names):
        if j == 0:
            expected[n] = 6
        elif sk.rot_orders[j]:
            expected[n] = len(sk.rot_orders[j])
    T = len(frames)
    first = names[frames[0][0]:frames[0][1]]
    # fast path: every frame lists the same joints in the same order
    ok = set(first) == set(expected) and len(first) == len(expected)
    if ok:
        per = len(first)
        ok = len(names) == per * T and all(names[lo:hi] == first for lo, hi in frames)
    if ok:
        try:
            vals = np.array(" ".join(rests).split(), dtype=np.float64)
        except ValueError:
            ok = False
    if ok:
        width = sum(expected[n] for n in first)
        ok = vals.size == width * T
    if not ok:
        _amc_slow_check(path, frames, names, rests, lines_no, expected)
        # the slow check found nothing: the frames list joints in varying order
        rows = []
        for lo, hi in frames:
            d = {names[k]: rests[k] for k in range(lo, hi)}
            rows.append(" ".join(d[n] for n in first))
        vals = np.array(" ".join(rows).split(), dtype=np.float64)
        width = sum(expected[n] for n in first)
    vals = vals.reshape(T, width)
    if not np.all(np.isfinite(vals)):
        t, c = np.argwhere(~np.isfinite(vals))[0]
        raise FormatError(path, f"non-finite value in frame {frame_numbers[t]}", frame_lines[t])
    col: dict[str, int] = {}
    c = 0
    for n in first:
        col[n] = c
        c += expected[n]
    J = sk.n_joints
    rot = np.empty((T, J, 4))
    rot[:] = (1.0, 0.0, 0.0, 0.0)
    # root
    root_order = [t.lower() for t in sk.meta.get("asf_root_order", ["TX", "TY", "TZ", "RX", "RY", "RZ"])]
    scale = INCH / float(sk.meta.get("asf_length", 1.0))
    rc = col[sk.joint_names[0]]
    root_vals = vals[:, rc:rc + 6]
    tcols = [root_order.index(a) for a in ("tx", "ty", "tz")]
    root_pos = root_vals[:, tcols] * scale
    rcols = [k for k, t in enumerate(root_order) if t.startswith("r")]
    ang = root_vals[:, rcols[::-1]] * to_rad  # product order = reversed file order
    M = R.from_euler(ang, sk.rot_orders[0])
    rot[:, 0] = _conjugate_by(sk.axes[0], M)
    for j in range(1, J):
        n = sk.joint_names[j]
        o = sk.rot_orders[j]
        if not o:
            continue
        c0 = col[n]
        a = vals[:, c0:c0 + len(o)][:, ::-1] * to_rad
        rot[:, j] = _conjugate_by(sk.axes[j], R.from_euler(a, o))
    info = parse_name(path)
    try:
        return Motion(sk, fps, root_pos, rot, label=label or info.get("label"), actor=actor or info.get("actor"),
                      source=str(path), meta={"format": "amc", "first_frame": int(fn[0])})
    except ValidationError as e:
        raise FormatError(path, str(e)) from None


_ASF_CACHE: dict[tuple[str, int, int], Skeleton] = {}


def _load_asf_cached(path: str | Path) -> Skeleton:
    """load_asf with a small cache keyed on (path, mtime, size): Skeletons are immutable."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        return load_asf(p)
    key = (str(p.resolve()), st.st_mtime_ns, st.st_size)
    sk = _ASF_CACHE.get(key)
    if sk is None:
        if len(_ASF_CACHE) > 64:
            _ASF_CACHE.clear()
        sk = _ASF_CACHE[key] = load_asf(p)
    return sk


def _conjugate_by(c: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``c * m * conj(c)`` for a fixed quaternion ``c [4]`` and ``m [..., 4]``."""
    return R.mul(R.mul(c, m), R.conj(c))


def local_to_dofs(skeleton: Skeleton, rotations: np.ndarray) -> dict[int, np.ndarray]:
    """Per joint with dofs, the Euler values ``[T, k]`` (rad, product order) that
    reproduce ``rotations [T, J, 4]`` as ``axes * euler * conj(axes)``.

    A joint with fewer than 3 dofs gets the projection onto its dofs: the
    Euler decomposition with the missing axes last, which is exact whenever
    the rotation lies in the joint's dof subspace (as every motion read from
    an AMC does). Of the two Euler solutions ``(a, b, c)`` and
    ``(a + pi, pi - b, c + pi)`` the one whose dropped angles are smallest is
    used, so a middle angle beyond 90 degrees (HDM05 has ankles near -200)
    survives the projection."""
    out = {}
    for j, o in enumerate(skeleton.rot_orders):
        if not o:
            continue
        c = skeleton.axes[j]
        m = R.mul(R.mul(R.conj(c), rotations[:, j]), c)
        full = o + "".join(a for a in "xyz" if a not in o)
        e = R.to_euler(m, full)
        if len(o) < 3:
            alt = np.stack([e[:, 0] + np.pi, np.pi - e[:, 1], e[:, 2] + np.pi], axis=-1)
            alt = np.angle(np.exp(1j * alt))  # wrap to (-pi, pi]
            k = len(o)
            use_alt = np.sum(np.abs(alt[:, k:]), axis=-1) < np.sum(np.abs(e[:, k:]), axis=-1) - 1e-12
            e = np.where(use_alt[:, None], alt, e)
        out[j] = e[:, : len(o)]
    return out


def _fmt(v: float) -> str:
    s = f"{v:.10f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


# ---------------------------------------------------------------------------
# writers
# ---------------------------------------------------------------------------
def _asf_bones(sk: Skeleton) -> list[dict[str, Any]]:
    """Turn a Skeleton into ASF bones (start = joint, tip = common child offset).

    Joints whose children start at different places get zero-dof helper bones
    ``<child>_offset``; end sites that are the only child become bone tips."""
    kids = {j: sk.children(j) for j in range(sk.n_joints)}
    bones: list[dict[str, Any]] = []
    end_sites = set(sk.end_sites)

    def emit(j: int, parent_bone: str) -> None:
        # joint j (non-root) becomes bone j; its tip is its children's common offset
        ch = kids[j]
        offs = [sk.offsets[c] for c in ch]
        same = len(ch) > 0 and all(np.allclose(o, offs[0], atol=1e-12) for o in offs)
        tip = offs[0] if same else np.zeros(3)
        bones.append({"name": sk.joint_names[j], "parent": parent_bone, "vec": tip, "order": sk.rot_orders[j],
                      "axis": sk.axes[j], "limits": sk.limits[j]})
        for c in ch:
            if c in end_sites and len(ch) == 1:
                continue  # becomes the bone's tip
            attach(c, sk.joint_names[j], None if same else sk.offsets[c])

    def attach(c: int, parent_bone: str, offset: np.ndarray | None) -> None:
        if offset is not None and np.linalg.norm(offset) > 0:
            helper = f"{sk.joint_names[c]}_offset"
            bones.append({"name": helper, "parent": parent_bone, "vec": offset, "order": "", "axis": R.identity(),
                          "limits": None})
            parent_bone = helper
        emit(c, parent_bone)

    for c in kids[0]:
        attach(c, "root", sk.offsets[c])
    return bones


def save_asf(skeleton: Skeleton, path: str | Path) -> None:
    """Write an ASF file (lengths in the source's ``:units length`` or, if none, metres)."""
    sk = skeleton
    length_unit = float(sk.meta.get("asf_length", INCH))  # INCH -> file unit = 1 m
    inv = length_unit / INCH
    deg = 180.0 / np.pi
    lines = ["# ASF written by physaug", ":version 1.10", f":name {sk.name}", ":units", "  mass 1.0",
             f"  length {_fmt(length_unit)}", "  angle deg", ":documentation", "  written by physaug", ":root"]
    root_order = [t.upper() for t in sk.meta.get("asf_root_order", ["TX", "TY", "TZ", "RX", "RY", "RZ"])]
    # the root's rotation order must agree with rot_orders[0] (product order reversed)
    rot_toks = ["R" + a.upper() for a in sk.rot_orders[0][::-1]]
    if len(rot_toks) != 3:
        rot_toks = ["RX", "RY", "RZ"]
    it = iter(rot_toks)
    root_order = [t if t.startswith("T") else next(it) for t in root_order]
    lines.append("   order " + " ".join(root_order))
    lines.append("   axis XYZ")
    lines.append("   position " + " ".join(_fmt(v * inv) for v in sk.offsets[0]))
    lines.append("   orientation " + " ".join(_fmt(v * deg) for v in R.to_euler(sk.axes[0], "zyx")[::-1]))
    lines.append(":bonedata")
    bones = _asf_bones(sk)
    for k, b in enumerate(bones, start=1):
        vec = np.asarray(b["vec"], dtype=float)
        L = float(np.linalg.norm(vec))
        d = vec / L if L > 0 else np.array([0.0, 1.0, 0.0])
        ax = R.to_euler(b["axis"], "zyx")[::-1] * deg
        lines += ["  begin", f"     id {k}", f"     name {b['name']}",
                  "     direction " + " ".join(f"{v:.15g}" for v in d),
                  f"     length {L * inv:.15g}", "     axis " + " ".join(f"{v:.15g}" for v in ax) + " XYZ"]
        if b["order"]:
            lines.append("    dof " + " ".join("r" + a for a in b["order"][::-1]))
            if b["limits"] is not None:
                lim = np.asarray(b["limits"])[::-1] * deg
                lines.append("    limits " + "\n           ".join(f"({lo:.10g} {hi:.10g})" for lo, hi in lim))
        lines.append("  end")
    lines += [":hierarchy", "  begin"]
    children: dict[str, list[str]] = {}
    for b in bones:
        children.setdefault(b["parent"], []).append(b["name"])
    for parent in ["root"] + [b["name"] for b in bones]:
        if parent in children:
            lines.append(f"    {parent} " + " ".join(children[parent]))
    lines += ["  end", ""]
    atomic_write_text(path, "\n".join(lines))


def save_amc(motion: Motion, path: str | Path, *, asf_path: str | Path | None = None) -> Path:
    """Write ``motion`` as AMC, and its skeleton as ASF beside it.

    The ASF goes to ``asf_path`` (default: the AMC path with suffix ``.asf``).
    Returns the ASF path. Joints without dofs (end sites) are not written.
    """
    path = Path(path)
    sk = motion.skeleton
    asf = Path(asf_path) if asf_path is not None else path.with_suffix(".asf")
    save_asf(sk, asf)
    inv = float(sk.meta.get("asf_length", INCH)) / INCH
    deg = 180.0 / np.pi
    root_order = [t.lower() for t in sk.meta.get("asf_root_order", ["TX", "TY", "TZ", "RX", "RY", "RZ"])]
    rot_toks = ["r" + a for a in sk.rot_orders[0][::-1]]
    it = iter(rot_toks)
    root_order = [t if t.startswith("t") else next(it) for t in root_order]
    dofs = local_to_dofs(sk, motion.rotations)
    T = motion.n_frames
    root_rot_file = dict(zip(rot_toks, (dofs[0][:, ::-1] * deg).T))
    root_cols = {"tx": motion.root_pos[:, 0] * inv, "ty": motion.root_pos[:, 1] * inv, "tz": motion.root_pos[:, 2] * inv,
                 **root_rot_file}
    root_block = np.stack([root_cols[t] for t in root_order], axis=1)
    per_joint = [(sk.joint_names[j], dofs[j][:, ::-1] * deg) for j in range(1, sk.n_joints) if j in dofs]
    first = int(motion.meta.get("first_frame", 1)) if motion.meta.get("format") == "amc" else 1
    out = ["#!OML:ASF " + asf.name, ":FULLY-SPECIFIED", ":DEGREES"]
    root_name = "root"  # Acclaim names the root "root" whatever the source called it
    for t in range(T):
        out.append(str(first + t))
        out.append(root_name + " " + " ".join(f"{v:.10g}" for v in root_block[t]))
        for n, v in per_joint:
            out.append(n + " " + " ".join(f"{x:.10g}" for x in v[t]))
    out.append("")
    atomic_write_text(path, "\n".join(out))
    return asf


# ---------------------------------------------------------------------------
# finding the skeleton of an AMC
# ---------------------------------------------------------------------------
def find_asf(amc_path: str | Path) -> Path:
    """The ASF that goes with ``amc_path``.

    Looks beside the file, in its parent folders and in an ``asf/`` folder
    next to any of them, for (in order): the same stem; HDM05's
    ``HDM_<actor>.asf``; CMU's ``<subject>.asf`` or ``<subject>-*.asf``."""
    p = Path(amc_path)
    stem = p.stem
    cands = [stem]
    m = re.match(r"HDM_([a-z]{2})_", stem)
    if m:
        cands.append(f"HDM_{m.group(1)}")
    m = re.match(r"(\d+)_\d+", stem)
    if m:
        cands += [m.group(1), f"{m.group(1)}-*"]
    dirs = []
    for d in [p.parent, *list(p.parents)[1:4]]:
        dirs += [d, d / "asf"]
    for c in cands:
        for d in dirs:
            hits = sorted(d.glob(c + ".asf")) + sorted(d.glob(c + ".ASF"))
            if hits:
                return hits[0]
    raise FormatError(p, f"no ASF skeleton found for this AMC (looked for {', '.join(c + '.asf' for c in cands)} "
                         "beside it and in nearby asf/ folders); pass the skeleton explicitly")
