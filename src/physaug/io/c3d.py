"""C3D marker files (read with ezc3d).

Returns marker trajectories in metres, in the file's own axes (for HDM05 and
CMU: millimetres, Z up), plus the rate and labels. :func:`to_y_up` turns
Z-up points into physaug's Y-up frame.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from physaug.errors import FormatError

_UNIT = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "in": 0.0254}


@dataclass(frozen=True)
class Markers:
    """Marker trajectories.

    Attributes:
        points: ``[T, M, 3]`` metres, NaN where a marker is missing.
        labels: ``[M]`` marker names.
        rate: frames per second.
        first_frame: the file's first frame number.
        units: the unit the file declared.
    """

    points: np.ndarray
    labels: tuple[str, ...]
    rate: float
    first_frame: int
    units: str


def _check_size(path: Path) -> None:
    """Refuse a file shorter than its header's frames need (ezc3d reads a truncated file as a shorter one)."""
    import struct

    raw = path.read_bytes()
    if len(raw) < 512:
        raise FormatError(path, f"{len(raw)} bytes: shorter than a C3D header (truncated file?)")
    pblock = raw[0]
    proc = raw[(pblock - 1) * 512 + 3] if 0 < pblock and len(raw) >= pblock * 512 else 84
    end = ">" if proc == 86 else "<"  # 84 Intel, 85 DEC: little-endian words; 86 MIPS: big-endian
    n_pts, n_analog, first, last = struct.unpack(end + "4H", raw[2:10])
    scale = struct.unpack(end + "f", raw[12:16])[0] if proc != 85 else -1.0  # DEC floats: assume real data
    data_start = struct.unpack(end + "H", raw[16:18])[0]
    word = 4 if scale < 0 else 2
    frames = last - first + 1
    need = (data_start - 1) * 512 + frames * (n_pts * 4 + n_analog) * word
    if data_start >= 1 and frames > 0 and len(raw) < need:
        have = max(0, (len(raw) - (data_start - 1) * 512) // max(1, (n_pts * 4 + n_analog) * word))
        raise FormatError(path, f"its header declares {frames} frames but the file holds {have} "
                                f"({len(raw)} of {need} bytes: truncated file?)")


def load_c3d(path: str | Path) -> Markers:
    path = Path(path)
    if not path.is_file():
        raise FormatError(path, "file not found")
    with open(path, "rb") as f:
        head = f.read(2)
    if len(head) < 2 or head[1] != 0x50:
        raise FormatError(path, "not a C3D file (byte 2 of the header must be 0x50)")
    try:
        import ezc3d
    except ImportError as e:  # pragma: no cover - ezc3d is a dependency
        raise FormatError(path, "reading C3D needs the 'ezc3d' package") from e
    try:
        c = ezc3d.c3d(str(path))
    except Exception as e:  # ezc3d raises plain RuntimeError/IOError on bad files
        raise FormatError(path, f"unreadable C3D: {e}") from None
    pts = np.asarray(c["data"]["points"], dtype=np.float64)  # [4, M, T]
    params = c["parameters"]["POINT"]
    labels = tuple(str(s).strip() for s in params["LABELS"]["value"])
    units = str(params.get("UNITS", {}).get("value", ["mm"])[0]).strip().lower() or "mm"
    rate = float(params["RATE"]["value"][0])
    first = int(c["header"]["points"]["first_frame"])
    _check_size(path)
    xyz = pts[:3].transpose(2, 1, 0) * _UNIT.get(units, 1e-3)
    # ezc3d marks missing points with NaN already; also treat exact zeros as missing
    missing = np.all(xyz == 0.0, axis=-1)
    xyz[missing] = np.nan
    return Markers(xyz, labels[: xyz.shape[1]], rate, first, units)


def to_y_up(points: np.ndarray) -> np.ndarray:
    """Z-up ``[..., 3]`` lab points to Y up by rotating -90 degrees about +X: ``(x, y, z) -> (x, z, -y)``."""
    p = np.asarray(points, dtype=np.float64)
    return np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)


def vicon_to_acclaim(points: np.ndarray) -> np.ndarray:
    """VICON lab frame (Z up) to the frame of the ASF/AMC files made from it.

    Measured on HDM05 (HDM_dg_06-03_03_120, markers against FK of its AMC):
    ASF x = lab y, ASF y (up) = lab z, ASF z = lab x. That is the cyclic
    permutation ``(x, y, z) -> (y, z, x)``, a proper rotation."""
    p = np.asarray(points, dtype=np.float64)
    return np.stack([p[..., 1], p[..., 2], p[..., 0]], axis=-1)
