"""Files in and out. :func:`load_motion` and :func:`save_motion` pick the format by suffix."""
from __future__ import annotations

from pathlib import Path

from physaug.errors import FormatError
from physaug.io.asfamc import find_asf, load_amc, load_asf, save_amc, save_asf
from physaug.io.bvh import load_bvh, save_bvh
from physaug.io.jointmap import find_joint_map, read_joint_map
from physaug.io.names import parse_name
from physaug.io.npz import load_npz, save_npz
from physaug.types import Motion

FORMATS = {".amc": "ASF/AMC (Acclaim)", ".bvh": "BVH (Biovision)", ".npz": "physaug npz"}


def load_motion(path: str | Path, *, skeleton: str | Path | None = None, fps: float | None = None,
                bvh_scale: float | str = "auto", joint_map: str | Path | None = None) -> Motion:
    """Read a motion file (``.amc``, ``.bvh``, ``.npz``).

    Args:
        skeleton: for AMC, the ASF file (default: found beside it, see :func:`find_asf`).
        fps: for AMC, the frame rate (default: from the name, else 120).
        bvh_scale: for BVH, metres per file unit or ``"auto"``.
        joint_map: a joint map TOML for the mapping onto the humanoid (default: found as
            :mod:`physaug.io.jointmap` says; none: the automatic mapping).
    """
    m = _load(path, skeleton, fps, bvh_scale)
    jm = joint_map if joint_map is not None else find_joint_map(path)
    if jm is None:
        return m
    sk = m.skeleton
    sk = sk.replace(meta={**sk.meta, "joint_map": read_joint_map(jm), "joint_map_file": str(jm)})
    return m.replace(skeleton=sk)


def _load(path, skeleton, fps, bvh_scale) -> Motion:
    p = Path(path)
    suf = p.suffix.lower()
    if suf == ".amc":
        rate = fps or parse_name(p).get("fps") or 120.0
        return load_amc(p, skeleton, fps=float(rate))
    if suf == ".bvh":
        return load_bvh(p, scale=bvh_scale)
    if suf == ".npz":
        return load_npz(p)
    raise FormatError(p, f"unknown motion format {suf!r} (supported: {', '.join(FORMATS)})")


def save_motion(motion: Motion, path: str | Path) -> list[Path]:
    """Write ``motion`` in the format of ``path``'s suffix; returns the files written."""
    p = Path(path)
    suf = p.suffix.lower()
    if suf == ".amc":
        asf = save_amc(motion, p)
        return [p, asf]
    if suf == ".bvh":
        save_bvh(motion, p)
        return [p]
    if suf == ".npz":
        save_npz(motion, p)
        return [p]
    raise FormatError(p, f"unknown motion format {suf!r} (supported: {', '.join(FORMATS)})")


__all__ = ["load_motion", "save_motion", "load_amc", "load_asf", "save_amc", "save_asf", "find_asf", "load_bvh",
           "save_bvh", "load_npz", "save_npz", "FORMATS"]
