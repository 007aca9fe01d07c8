"""Pictures of motions: animated GIF/MP4 and contact-sheet PNG of 3-D skeletons.

How it draws (and why): every joint of every frame is projected once, in
numpy, through a simple perspective camera (:class:`Camera`) into *pixel*
coordinates; each frame is then drawn as 2-D line segments on one reused
matplotlib Agg canvas. The static part (ground grid, title, legend) is
rendered once and restored per frame (blitting); per frame only the bone
:class:`~matplotlib.collections.LineCollection`, the floor shadows, the dots
and the time stamp are updated and drawn. That is several times faster than
``mplot3d`` + ``FuncAnimation`` (which rebuild and re-project every artist
each frame), keeps matplotlib's anti-aliasing and text, and makes the
projection explicit, so :meth:`Scene.project` tells callers (and tests)
exactly where a 3-D point lands in the image.

GIFs are written with Pillow using one palette for all frames (quantised
from a few sample frames): no palette flicker and about 10x faster than
handing RGB frames to ``imageio``'s GIF writer, which quantises each frame
on its own. MP4s are written with ``imageio`` + ``imageio-ffmpeg`` (H.264).

Conventions: Y is up (:mod:`physaug.conventions`); the ground plane is drawn
at :func:`physaug.kinematics.floor_height` of the motions in a panel. Left
limbs (joints named ``l...``/``Left...``/``_L_``) are drawn a lighter tint of
the motion's colour, right limbs a darker shade, the spine/head in the colour.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from physaug.conventions import UP_AXIS
from physaug.errors import FormatError, ValidationError
from physaug.types import Motion

# ---------------------------------------------------------------------------
# colours
# ---------------------------------------------------------------------------
ORIGINAL = "#2ca02c"  #: green: original (captured) motions
GENERATED = "#1f77b4"  #: blue: generated motions (IK, CVAE) and physics references
CORRECTED = "#d62728"  #: red: physics-corrected motions
#: default colours, in order, for motions given no colour
PALETTE = (ORIGINAL, GENERATED, CORRECTED, "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
           "#bcbd22", "#17becf")
NAMED_COLORS = {"original": ORIGINAL, "generated": GENERATED, "corrected": CORRECTED,
                "reference": GENERATED, "green": ORIGINAL, "blue": GENERATED, "red": CORRECTED}

BACKGROUND = (1.0, 1.0, 1.0)
GRID_COLOR = (0.80, 0.80, 0.80)
SHADOW_COLOR = (0.72, 0.72, 0.72)
TEXT_COLOR = (0.15, 0.15, 0.15)

ANIMATION_SUFFIXES = (".gif", ".mp4")
PICTURE_SUFFIXES = (".gif", ".mp4", ".png")


def parse_color(c: Any) -> tuple[float, float, float]:
    """RGB floats in [0, 1] from a name (``original``/``generated``/``corrected``,
    ``green``/``blue``/``red`` -> the figure colours, or any matplotlib colour
    name), a hex string (``#1f77b4``, ``1f77b4``) or an RGB(A) tuple."""
    from matplotlib.colors import to_rgb

    if isinstance(c, str):
        s = c.strip()
        s = NAMED_COLORS.get(s.lower(), s)
        if re.fullmatch(r"[0-9a-fA-F]{6}", s):
            s = "#" + s
        try:
            return tuple(float(v) for v in to_rgb(s))  # type: ignore[return-value]
        except ValueError:
            raise ValidationError(f"colour {c!r}: not a colour name or hex code "
                                  f"(e.g. {', '.join(NAMED_COLORS)}, '#ff7f0e')") from None
    try:
        return tuple(float(v) for v in to_rgb(tuple(c)))  # type: ignore[return-value]
    except (ValueError, TypeError):
        raise ValidationError(f"colour {c!r}: expected a name, hex code or RGB tuple in [0, 1]") from None


def _resolve(values: Sequence[Any] | None, n: int, what: str) -> list[Any] | None:
    if values is None:
        return None
    if isinstance(values, str):
        values = [values]
    values = list(values)
    if len(values) != n:
        raise ValidationError(f"{what}: {len(values)} given for {n} motion(s)")
    return values


def _mix(rgb: Sequence[float], other: Sequence[float], a: float) -> tuple[float, float, float]:
    return tuple(float((1 - a) * x + a * y) for x, y in zip(rgb, other))  # type: ignore[return-value]


_LIMB = ("hipjoint", "femur", "tibia", "foot", "toes", "clavicle", "humerus", "radius", "wrist", "hand",
         "fingers", "thumb", "shoulder", "arm", "forearm", "upleg", "leg", "toe", "collar", "hip", "knee",
         "ankle", "elbow", "thigh", "calf", "clavicle")


def joint_side(name: str) -> int:
    """+1 for a left-side joint, -1 for right, 0 for the middle (spine, head) or unknown."""
    n = name.lower()
    for pre, s in (("left", 1), ("right", -1)):
        if n.startswith(pre) or f"_{pre}" in n:
            return s
    if re.search(r"(^|_)l_", n):
        return 1
    if re.search(r"(^|_)r_", n):
        return -1
    base = re.sub(r"_end$", "", n)
    if base[:1] in "lr" and base[1:].lstrip("_").startswith(_LIMB):
        return 1 if base[0] == "l" else -1
    return 0


# ---------------------------------------------------------------------------
# camera
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Camera:
    """A pinhole camera looking at ``target`` from ``azim``/``elev`` degrees.

    ``azim`` is the camera's direction from the target about +Y, 0 = on the
    +Z side (so it sees a character facing +Z from the front); ``elev`` is the
    angle above the horizontal. :meth:`project` maps world points to
    ``(u, v, depth)``: ``u`` to the right and ``v`` up in the image, after the
    perspective divide (scale-free; :class:`Scene` fits them to pixels)."""

    target: np.ndarray
    azim: float
    elev: float
    distance: float

    @property
    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        a, e = math.radians(self.azim), math.radians(self.elev)
        back = np.array([math.sin(a) * math.cos(e), math.sin(e), math.cos(a) * math.cos(e)])
        eye = np.asarray(self.target, dtype=float) + self.distance * back
        fwd = -back
        right = np.cross(fwd, np.eye(3)[UP_AXIS])
        right /= np.linalg.norm(right)
        up = np.cross(right, fwd)
        return eye, right, up, fwd

    def project(self, p: np.ndarray) -> np.ndarray:
        """``[..., 3]`` world points -> ``[..., 3]`` of ``(u, v, depth)``."""
        eye, right, up, fwd = self.basis
        d = np.asarray(p, dtype=float) - eye
        z = d @ fwd
        zc = np.maximum(z, 1e-6)
        return np.stack([(d @ right) / zc, (d @ up) / zc, z], axis=-1)


def _auto_azim(roots: np.ndarray, facing: float) -> float:
    """View direction from root positions ``[N, 3]``: across the main
    horizontal travel (a side view of a walk, turned 25 deg towards where it
    goes); for motions that stay within 0.75 m, 35 deg off ``facing`` (the
    azimuth the first frame faces): a three-quarter front view."""
    xz = roots[:, [0, 2]] - roots[:, [0, 2]].mean(0)
    if np.ptp(xz, axis=0).max() > 0.75:
        _, _, vt = np.linalg.svd(xz, full_matrices=False)
        d = vt[0]
        if np.dot(xz[-1] - xz[0], d) < 0:
            d = -d
        travel = math.degrees(math.atan2(d[0], d[1]))  # direction of travel, as an azimuth
        return travel - 90.0 + 25.0
    return facing + 35.0


# ---------------------------------------------------------------------------
# preparing motions
# ---------------------------------------------------------------------------
@dataclass(eq=False)
class _Track:
    """One motion, resampled to the output frame rate, as joint positions."""

    pos: np.ndarray  # [T, J, 3]
    bones: np.ndarray  # [B, 2] (parent, child)
    bone_rgb: np.ndarray  # [B, 3]
    head: tuple[int, int] | None  # joints whose midpoint is the head centre
    facing_azim: float  # azimuth (deg) the first frame faces
    rgb: tuple[float, float, float]
    label: str | None
    points: np.ndarray | None  # [T, K, 3] or None
    panel: int = 0
    floor: float = 0.0

    def at(self, k: int) -> int:
        return min(k, self.pos.shape[0] - 1)


def _time_slice(m: Motion, start: float | None, end: float | None) -> tuple[int, int]:
    i0 = 0 if start is None else int(round(max(0.0, start) * m.fps))
    i1 = m.n_frames if end is None else int(round(end * m.fps)) + 1
    i0, i1 = min(i0, m.n_frames - 1), min(max(i1, i0 + 1), m.n_frames)
    return i0, i1


def _prepare(m: Motion, fps: float, start: float | None, end: float | None, pts: Any,
             rgb: tuple[float, float, float], label: str | None, where: str) -> _Track:
    from physaug import rotations as R
    from physaug.kinematics import fk, resample, rest_forward

    i0, i1 = _time_slice(m, start, end)
    n_src = m.n_frames
    ms = m.slice(i0, i1) if (i0, i1) != (0, n_src) else m
    if abs(ms.fps - fps) > 1e-9:
        ms = resample(ms, fps)
    pos, grot = fk(ms.skeleton, ms.rotations, ms.root_pos)
    T = pos.shape[0]
    sk = ms.skeleton
    L = sk.bone_lengths()
    bones = np.array([(sk.parents[j], j) for j in range(1, sk.n_joints) if L[j] > 1e-6], dtype=int).reshape(-1, 2)
    rgb_arr = []
    for _, c in bones:
        s = joint_side(sk.joint_names[c])
        rgb_arr.append(_mix(rgb, (1, 1, 1), 0.42) if s > 0 else _mix(rgb, (0, 0, 0), 0.28) if s < 0 else rgb)
    head = None
    for j, n in enumerate(sk.joint_names):
        if n.lower() in ("head", "cc_base_head") or n.lower().endswith("head") and not n.lower().endswith("_end"):
            kids = sk.children(j)
            head = (j, kids[0] if kids else j)
            break
    f = R.apply(grot[0, 0], rest_forward(sk))
    facing = math.degrees(math.atan2(f[0], f[2]))
    points = None
    if pts is not None:
        p = np.asarray(pts, dtype=float)
        if p.ndim == 1:
            p = p[None, None, :]
        elif p.ndim == 2 and p.shape[0] == n_src and p.shape[0] != 1:
            p = p[:, None, :]
        elif p.ndim == 2:
            p = p[None]
        if p.ndim != 3 or p.shape[-1] != 3 or not np.all(np.isfinite(p)):
            raise ValidationError(f"points for {where}: shape {np.shape(pts)}; expected [3], [K, 3], "
                                  f"[T, 3] or [T, K, 3] with T = {n_src} frames, finite")
        if p.shape[0] == 1:
            p = np.broadcast_to(p, (T,) + p.shape[1:])
        elif p.shape[0] == n_src:
            src_t = (np.arange(n_src) - i0) / m.fps
            out_t = np.arange(T) / fps
            flat = p.reshape(n_src, -1)
            p = np.stack([np.interp(out_t, src_t, flat[:, c]) for c in range(flat.shape[1])], axis=1)
            p = p.reshape((T,) + np.asarray(pts, dtype=float).reshape(n_src, -1, 3).shape[1:])
        else:
            raise ValidationError(f"points for {where}: {p.shape[0]} frames of points for a motion of {n_src}")
        points = np.ascontiguousarray(p)
    return _Track(pos=pos, bones=bones, bone_rgb=np.array(rgb_arr).reshape(-1, 3), head=head, facing_azim=facing,
                  rgb=rgb, label=label, points=points)


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    if n <= 1 or x.shape[0] <= 2:
        return x
    k = np.ones(n) / n
    pad = np.concatenate([np.repeat(x[:1], n // 2, 0), x, np.repeat(x[-1:], n - 1 - n // 2, 0)])
    return np.stack([np.convolve(pad[:, c], k, mode="valid") for c in range(x.shape[1])], axis=1)


# ---------------------------------------------------------------------------
# the scene
# ---------------------------------------------------------------------------
class Scene:
    """Motions laid out in panels, a camera per panel, and a reusable canvas.

    Args:
        motions: one or more :class:`~physaug.types.Motion`.
        colors: one per motion (names, hex or RGB; see :func:`parse_color`);
            default :data:`PALETTE` in order (green, blue, red, ...).
        labels: one text per motion, shown as a legend (overlay) or above each
            panel (side); default none.
        layout: ``"overlay"`` (one panel, one camera for all) or ``"side"``
            (a panel per motion, left to right, same scale and view angle rules).
        fps: output frame rate; motions are resampled to it. Shorter motions
            hold their last frame until the longest ends.
        size: ``(width, height)`` pixels of a frame.
        points: per motion ``None`` or markers drawn as dots in its colour:
            ``[3]`` one fixed point, ``[K, 3]`` fixed points, ``[T, 3]`` one
            point per source frame (``T`` = the motion's frame count, before
            resampling) or ``[T, K, 3]``.
        title: text at the top.
        start, end: seconds into each motion to show (default: all).
        azim, elev: camera angles in degrees (see :class:`Camera`); ``azim``
            default: chosen per panel from the motion (across the travel).
        follow: if True the camera moves with the motions' horizontal centre
            (smoothed), the scale fits the largest single-frame extent; default
            False: one fixed camera fit to all joints over all frames.
        show_time: print ``t = 1.23 s`` in the corner.
        shadows: draw the skeletons' floor shadows.
    """

    def __init__(self, motions: Sequence[Motion] | Motion, *, colors: Sequence[Any] | None = None,
                 labels: Sequence[str | None] | None = None, layout: str = "overlay", fps: float = 30.0,
                 size: tuple[int, int] = (640, 480), points: Sequence[Any] | None = None, title: str | None = None,
                 start: float | None = None, end: float | None = None, azim: float | None = None,
                 elev: float = 15.0, follow: bool = False, show_time: bool = True, shadows: bool = True):
        if isinstance(motions, Motion):
            motions = [motions]
        motions = list(motions)
        if not motions:
            raise ValidationError("render: no motions given")
        for i, m in enumerate(motions):
            if not isinstance(m, Motion):
                raise ValidationError(f"render: motion {i} is a {type(m).__name__}, not a Motion")
        if layout not in ("overlay", "side"):
            raise ValidationError(f"layout {layout!r}: expected 'overlay' or 'side'")
        fps = float(fps)
        if not (fps > 0 and math.isfinite(fps)):
            raise ValidationError(f"fps {fps}: must be positive")
        try:
            W, H = (int(v) for v in size)
        except (TypeError, ValueError):
            raise ValidationError(f"size {size!r}: expected (width, height)") from None
        if W < 32 or H < 32 or W > 8192 or H > 8192:
            raise ValidationError(f"size {W}x{H}: each side must be 32..8192 pixels")
        if start is not None and end is not None and end <= start:
            raise ValidationError(f"time range: end {end} s is not after start {start} s")
        n = len(motions)
        cols = _resolve(colors, n, "colors")
        labs = _resolve(labels, n, "labels")
        pts = _resolve(points, n, "points") if points is not None else [None] * n
        rgbs = [parse_color(c) for c in cols] if cols else [parse_color(PALETTE[i % len(PALETTE)]) for i in range(n)]
        self.fps, self.size, self.layout, self.title = fps, (W, H), layout, title
        self.follow, self.show_time, self.shadows = bool(follow), bool(show_time), bool(shadows)
        self.tracks = [
            _prepare(m, fps, start, end, pts[i], rgbs[i], None if labs is None else labs[i],
                     m.source or f"motion {i}")
            for i, m in enumerate(motions)]
        self.n_frames = max(t.pos.shape[0] for t in self.tracks)
        n_pan = n if layout == "side" else 1
        for i, t in enumerate(self.tracks):
            t.panel = i if layout == "side" else 0
        self.n_panels = n_pan
        self._setup_cameras(azim, elev)
        self._build_canvas()

    # -- camera fitting -----------------------------------------------------
    def _panel_tracks(self, p: int) -> list[_Track]:
        return [t for t in self.tracks if t.panel == p]

    def _held(self, t: _Track, arr: np.ndarray) -> np.ndarray:
        """``arr`` [T, ...] extended to the scene's frame count by holding its last frame."""
        if arr.shape[0] >= self.n_frames:
            return arr
        return np.concatenate([arr, np.repeat(arr[-1:], self.n_frames - arr.shape[0], 0)])

    def _setup_cameras(self, azim: float | None, elev: float) -> None:
        from physaug.kinematics import floor_height

        W, H = self.size
        top = 0.0
        if self.title:
            top += 0.075 * H
        if self.layout == "side" and any(t.label for t in self.tracks):
            top += 0.06 * H
        # overlay legend: entries left to right, wrapped into rows, in a band above the figures
        self._legend: list[tuple[float, float, str, tuple[float, float, float]]] = []
        if self.layout == "overlay" and any(t.label for t in self.tracks):
            unit = min(W * 0.75, H) / 480.0
            font_px = max(6.0, 11.0 * unit) * 100.0 / 72.0
            x, y = 0.02 * W, H - top - 0.02 * H
            for t in self.tracks:
                if not t.label:
                    continue
                text = "\u25a0 " + t.label
                w = 0.62 * font_px * len(text) + 1.5 * font_px  # estimated text width, plus a gap
                if x > 0.02 * W and x + w > 0.98 * W:
                    x, y = 0.02 * W, y - 1.5 * font_px
                self._legend.append((x, y, text, t.rgb))
                x += w
            top = H - y + 1.5 * font_px
        self._top_px = top
        pw = W / self.n_panels
        self.panel_rects = [(p * pw, 0.0, pw, float(H)) for p in range(self.n_panels)]
        self.cameras: list[Camera] = []
        self.offsets: list[np.ndarray] = []  # per panel [N, 3] camera translation per frame
        self.floors: list[float] = []
        fits = []
        margin = 0.08
        for p in range(self.n_panels):
            tr = self._panel_tracks(p)
            floor = floor_height(np.concatenate([t.pos for t in tr], axis=0))
            for t in tr:
                t.floor = floor
            self.floors.append(floor)
            if self.follow:
                roots = np.mean([self._held(t, t.pos[:, 0, :]) for t in tr], axis=0)
                off = _smooth(roots, max(1, int(round(self.fps * 0.5))))
                off[:, UP_AXIS] = 0.0
                off -= off[0]
            else:
                off = np.zeros((self.n_frames, 3))
            self.offsets.append(off)
            rel = [self._held(t, t.pos) - off[:, None, :] for t in tr]
            cloud = np.concatenate([r.reshape(-1, 3) for r in rel])
            for t in tr:
                if t.points is not None:
                    cloud = np.concatenate([cloud, (self._held(t, t.points) - off[:, None, :]).reshape(-1, 3)])
            shadow = cloud.copy()
            shadow[:, UP_AXIS] = floor
            cloud = np.concatenate([cloud, shadow])
            lo, hi = cloud.min(0), cloud.max(0)
            target = (lo + hi) / 2
            radius = max(float(np.linalg.norm(hi - lo)) / 2, 0.5)
            x0, y0, w, h = self.panel_rects[p]
            aw, ah = w * (1 - 2 * margin), (h - self._top_px) * (1 - 2 * margin)
            if azim is not None:
                cands = [float(azim)]
            else:
                roots = np.concatenate([t.pos[:, 0, :] for t in tr])
                base = _auto_azim(roots, tr[0].facing_azim)
                # a travelling motion in a narrow panel: turn towards the travel (up to 60 deg off
                # a side view) where that draws it larger
                travels = np.ptp(roots[:, [0, 2]], axis=0).max() > 0.75
                cands = [base + d for d in ((0.0, 15.0, 35.0) if travels else (0.0,))]
            best = None
            for i, az in enumerate(cands):
                cam = Camera(target=target, azim=az, elev=float(elev), distance=3.0 * radius + 1.0)
                uv = cam.project(cloud)[:, :2]
                lo_uv, hi_uv = uv.min(0), uv.max(0)
                ext = np.maximum(hi_uv - lo_uv, 1e-9)
                sc = min(aw / ext[0], ah / ext[1])
                if best is None or sc > best[0] * 1.15:  # turn only for a clear gain
                    best = (sc, cam, (lo_uv, hi_uv))
            self.cameras.append(best[1])
            fits.append(best[2])
        # one scale for all panels, so that sizes compare across them
        scales = []
        for (lo, hi), (x0, y0, w, h) in zip(fits, self.panel_rects):
            aw, ah = w * (1 - 2 * margin), (h - self._top_px) * (1 - 2 * margin)
            ext = np.maximum(hi - lo, 1e-6)
            scales.append(min(aw / ext[0], ah / ext[1]))
        self.scale = float(min(scales))
        self._uv_center = [(lo + hi) / 2 for lo, hi in fits]

    def project(self, panel: int, p: np.ndarray, frame: int = 0) -> np.ndarray:
        """``[..., 3]`` world points of a motion in ``panel`` (its index in side
        layout, 0 in overlay) -> ``[..., 2]`` image pixel ``(column, row)``,
        row 0 at the top, as in the arrays :meth:`frame` returns."""
        xy = self._to_plot(panel, np.asarray(p, dtype=float), frame)
        return np.stack([xy[..., 0], self.size[1] - xy[..., 1]], axis=-1)

    def _to_plot(self, panel: int, p: np.ndarray, frame: int) -> np.ndarray:
        """Plot coordinates: pixels from the bottom-left corner."""
        x0, y0, w, h = self.panel_rects[panel]
        off = self.offsets[panel][min(frame, self.n_frames - 1)]
        uv = self.cameras[panel].project(p - off)[..., :2]
        c = self._uv_center[panel]
        cx, cy = x0 + w / 2, y0 + (h - self._top_px) / 2
        return np.stack([cx + (uv[..., 0] - c[0]) * self.scale, cy + (uv[..., 1] - c[1]) * self.scale], axis=-1)

    def _depth(self, panel: int, p: np.ndarray, frame: int) -> np.ndarray:
        return self.cameras[panel].project(p - self.offsets[panel][frame])[..., 2]

    # -- canvas -------------------------------------------------------------
    def _build_canvas(self) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection
        from matplotlib.figure import Figure
        from matplotlib.patches import Rectangle

        W, H = self.size
        dpi = 100.0
        fig = Figure(figsize=(W / dpi, H / dpi), dpi=dpi, facecolor=BACKGROUND)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((0, 0, 1, 1))
        ax.set_xlim(0, W)
        ax.set_ylim(0, H)
        ax.set_axis_off()
        ax.set_facecolor(BACKGROUND)
        self._fig, self._canvas, self._ax = fig, canvas, ax
        px = 72.0 / dpi  # points per pixel
        unit = min(W / self.n_panels * 0.75, H) / 480.0  # 1 at 640x480, smaller in small cells
        lw_pt = max(1.0, 3.0 * unit) * px * 1.4
        self._lw_pt = lw_pt
        self._font = max(6.0, 11.0 * unit)
        # ground grids (static unless following)
        self._grid_lcs = []
        self._grid_clip = []
        for p in range(self.n_panels):
            x0, y0, w, h = self.panel_rects[p]
            clip = Rectangle((x0, y0), w, h, transform=ax.transData, facecolor="none", edgecolor="none")
            self._grid_clip.append(clip)
            lc = LineCollection([], colors=[GRID_COLOR], linewidths=max(0.5, 0.8 * unit), zorder=1, animated=self.follow)
            ax.add_collection(lc)
            lc.set_clip_path(clip)  # after add_collection, which would set the axes patch
            self._grid_lcs.append(lc)
            if not self.follow:
                lc.set_segments(self._grid_segments(p, 0))
        if self.n_panels > 1:
            for p in range(1, self.n_panels):
                x = self.panel_rects[p][0]
                ax.plot([x, x], [0.03 * H, H - self._top_px - 0.01 * H], color=GRID_COLOR, lw=0.8 * unit, zorder=1)
        self._shadow_lc = LineCollection([], colors=[SHADOW_COLOR], linewidths=lw_pt, capstyle="round",
                                         zorder=2, animated=True)
        self._bone_lc = LineCollection([], linewidths=lw_pt, capstyle="round", joinstyle="round", zorder=3,
                                       animated=True)
        ax.add_collection(self._shadow_lc)
        ax.add_collection(self._bone_lc)
        self._dots = ax.scatter([], [], s=[], zorder=4, animated=True, linewidths=0)
        self._marks = ax.scatter([], [], s=[], zorder=5, animated=True, edgecolors=[TEXT_COLOR],
                                 linewidths=max(0.6, 1.0 * unit))
        self._time_text = ax.text(W - 0.015 * W, 0.02 * H, "", ha="right", va="bottom", fontsize=self._font * 0.9,
                                  color=TEXT_COLOR, animated=True, family="DejaVu Sans")
        # decorations: title and labels
        self._decor = []
        y_title = H - 0.015 * H
        if self.title:
            self._decor.append(ax.text(W / 2, y_title, self.title, ha="center", va="top", fontsize=self._font * 1.15,
                                       color=TEXT_COLOR, fontweight="bold"))
        if self.layout == "side":
            y = H - (0.085 * H if self.title else 0.015 * H)
            for t in self.tracks:
                if t.label:
                    x0, _, w, _ = self.panel_rects[t.panel]
                    self._decor.append(ax.text(x0 + w / 2, y, t.label, ha="center", va="top", fontsize=self._font,
                                               color=t.rgb, fontweight="bold", clip_on=True))
        else:
            for x, y, text, rgb in self._legend:
                self._decor.append(ax.text(x, y, text, ha="left", va="top", fontsize=self._font, color=rgb,
                                           fontweight="bold"))
        self._backgrounds: dict[bool, Any] = {}
        self._mark_size = (max(5.0, 12.0 * unit) * px) ** 2  # marker diameter 12 px at 640x480
        self._head_size = (max(3.0, 13.0 * unit) * px * 1.4) ** 2

    def _grid_segments(self, p: int, frame: int) -> np.ndarray:
        floor = self.floors[p]
        off = self.offsets[p][min(frame, self.n_frames - 1)]
        tr = self._panel_tracks(p)
        allp = np.concatenate([t.pos.reshape(-1, 3) for t in tr])
        lo, hi = allp.min(0) - 0.8, allp.max(0) + 0.8
        if self.follow:
            c = self.cameras[p].target + off
            rad = max(1.5, float(np.linalg.norm(allp.max(0) - allp.min(0))) / 2)  # around where the camera looks
            lo, hi = np.maximum(lo, c - rad - 0.8), np.minimum(hi, c + rad + 0.8)
        span = float(max(hi[0] - lo[0], hi[2] - lo[2]))
        step = 0.5 if span < 12 else 1.0 if span < 30 else 5.0
        xs = np.arange(math.floor(lo[0] / step), math.ceil(hi[0] / step) + 1) * step
        zs = np.arange(math.floor(lo[2] / step), math.ceil(hi[2] / step) + 1) * step
        segs = []
        for x in xs:
            segs.append([[x, floor, zs[0]], [x, floor, zs[-1]]])
        for z in zs:
            segs.append([[xs[0], floor, z], [xs[-1], floor, z]])
        segs = np.array(segs)
        # keep segments in front of the camera (clip the far end of any line that passes behind it)
        cam = self.cameras[p]
        eye, _, _, fwd = cam.basis
        d = (segs - off - eye) @ fwd
        near = 0.05
        a, b = d[:, 0], d[:, 1]
        keep = (a > near) | (b > near)
        segs, a, b = segs[keep], a[keep], b[keep]
        for i in range(len(segs)):
            if a[i] <= near or b[i] <= near:
                s = (near - a[i]) / (b[i] - a[i])
                q = segs[i, 0] + s * (segs[i, 1] - segs[i, 0])
                if a[i] <= near:
                    segs[i, 0] = q
                else:
                    segs[i, 1] = q
        return self._to_plot(p, segs, frame)

    def _background(self, decorate: bool) -> Any:
        if decorate not in self._backgrounds:
            for t in self._decor:
                t.set_visible(decorate)
            self._canvas.draw()
            self._backgrounds[decorate] = self._canvas.copy_from_bbox(self._fig.bbox)
        return self._backgrounds[decorate]

    # -- drawing ------------------------------------------------------------
    def frame(self, k: int, *, decorate: bool = True) -> np.ndarray:
        """Frame ``k`` (0 .. n_frames-1) as an RGB ``uint8`` array ``[H, W, 3]``."""
        if not 0 <= k < self.n_frames:
            raise ValidationError(f"frame {k}: the scene has {self.n_frames} frames")
        bg = self._background(decorate)
        canvas, ax = self._canvas, self._ax
        canvas.restore_region(bg)
        segs, cols, depth, shadows = [], [], [], []
        dots, dot_c, dot_s, marks, mark_c = [], [], [], [], []
        for t in self.tracks:
            i = t.at(k)
            P = t.pos[i]
            if len(t.bones):
                seg3 = P[t.bones]  # [B, 2, 3]
                segs.append(self._to_plot(t.panel, seg3, k))
                cols.append(t.bone_rgb)
                depth.append(self._depth(t.panel, seg3.mean(1), k))
                if self.shadows:
                    sh = seg3.copy()
                    sh[..., UP_AXIS] = t.floor
                    shadows.append(self._to_plot(t.panel, sh, k))
            if t.head is not None:
                hc = P[list(t.head)].mean(0)
                dots.append(self._to_plot(t.panel, hc, k))
                dot_c.append(t.rgb)
                dot_s.append(self._head_size)
                segs.append(np.repeat(dots[-1][None, None], 2, axis=1))
                cols.append(np.array([t.rgb]))
                depth.append(self._depth(t.panel, hc[None], k))
            if t.points is not None:
                pk = t.points[i]
                marks.append(self._to_plot(t.panel, pk, k))
                mark_c.extend([t.rgb] * len(pk))
        if self.follow:
            for p, lc in enumerate(self._grid_lcs):
                lc.set_segments(self._grid_segments(p, k))
                ax.draw_artist(lc)
        if shadows:
            self._shadow_lc.set_segments(np.concatenate(shadows))
            ax.draw_artist(self._shadow_lc)
        if segs:
            S, C, D = np.concatenate(segs), np.concatenate(cols), np.concatenate(depth)
            order = np.argsort(-D, kind="stable")  # far first
            self._bone_lc.set_segments(S[order])
            self._bone_lc.set_color(C[order])
            ax.draw_artist(self._bone_lc)
        if dots:
            self._dots.set_offsets(np.array(dots))
            self._dots.set_facecolors(dot_c)
            self._dots.set_sizes(dot_s)
            ax.draw_artist(self._dots)
        if marks:
            self._marks.set_offsets(np.concatenate(marks))
            self._marks.set_facecolors(mark_c)
            self._marks.set_sizes([self._mark_size] * len(mark_c))
            ax.draw_artist(self._marks)
        if self.show_time:
            self._time_text.set_text(f"t = {k / self.fps:.2f} s")
            ax.draw_artist(self._time_text)
        buf = np.asarray(canvas.buffer_rgba())
        return np.ascontiguousarray(buf[..., :3])

    def frames(self, *, decorate: bool = True) -> Iterator[np.ndarray]:
        for k in range(self.n_frames):
            yield self.frame(k, decorate=decorate)

    def key_frames(self, n: int, select: str = "pose") -> np.ndarray:
        """``n`` frame indices from first to last: ``"even"`` spacing in time, or
        ``"pose"``: evenly spaced in accumulated pose change (root-relative
        joint motion summed over the motions), so busy stretches get more."""
        N = self.n_frames
        n = int(n)
        if n < 1:
            raise ValidationError(f"key frames: need at least 1, got {n}")
        if select not in ("even", "pose"):
            raise ValidationError(f"key-frame selection {select!r}: expected 'even' or 'pose'")
        if n >= N:
            return np.arange(N)
        even = np.round(np.linspace(0, N - 1, n)).astype(int)
        if select == "even" or n < 3:
            return even
        change = np.zeros(N)
        for t in self.tracks:
            rel = self._held(t, t.pos - t.pos[:, :1, :])
            change[1:] += np.linalg.norm(np.diff(rel, axis=0), axis=-1).mean(-1)
        cum = np.cumsum(change)
        if cum[-1] < 1e-9:
            return even
        # blend with time so that long still stretches are not skipped entirely
        cum = 0.7 * cum / cum[-1] + 0.3 * np.arange(N) / (N - 1)
        idx = np.searchsorted(cum, np.linspace(0, 1, n), side="left").clip(0, N - 1)
        idx[0], idx[-1] = 0, N - 1
        for i in range(1, n):  # strictly increasing
            idx[i] = max(idx[i], idx[i - 1] + 1)
        for i in range(n - 2, -1, -1):
            idx[i] = min(idx[i], idx[i + 1] - 1)
        return idx

    def close(self) -> None:
        self._fig.clear()
        self._backgrounds.clear()


# ---------------------------------------------------------------------------
# public functions
# ---------------------------------------------------------------------------
def render_frames(motions: Sequence[Motion] | Motion, **kw: Any) -> Iterator[np.ndarray]:
    """RGB ``uint8`` frames ``[H, W, 3]`` of the motions, one per output frame.

    Keyword arguments: those of :class:`Scene` (``colors``, ``labels``,
    ``layout``, ``fps``, ``size``, ``points``, ``title``, ``start``, ``end``,
    ``azim``, ``elev``, ``follow``, ``show_time``, ``shadows``). The scene
    is built (and arguments checked) when this is called, not on first use."""
    scene = Scene(motions, **kw)
    return scene.frames()


def _check_suffix(out_path: str | Path, allowed: Sequence[str]) -> str:
    suf = Path(out_path).suffix.lower()
    if suf not in allowed:
        raise FormatError(out_path, f"unsupported picture format {suf or '(none)'!r}: use {', '.join(allowed)}")
    return suf


def _write_gif(frames: Iterator[np.ndarray], sample: list[np.ndarray], path: Path, fps: float) -> int:
    from PIL import Image

    mont = Image.fromarray(np.concatenate(sample, axis=0))
    pal = mont.quantize(colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    ims = [Image.fromarray(f).quantize(palette=pal, dither=Image.Dither.NONE) for f in frames]
    if not ims:
        raise ValidationError("no frames to write")
    ms = max(20, int(round(1000.0 / fps / 10.0)) * 10)  # GIF delays are centiseconds; browsers clamp < 20 ms
    ims[0].save(path, format="GIF", save_all=True, append_images=ims[1:], duration=ms, loop=0, optimize=False,
                disposal=1)
    return len(ims)


def _write_mp4(frames: Iterator[np.ndarray], path: Path, fps: float) -> int:
    import imageio.v2 as iio

    w = iio.get_writer(str(path), format="FFMPEG", fps=fps, codec="libx264", quality=7, pixelformat="yuv420p",
                       macro_block_size=2, ffmpeg_log_level="error")
    n = 0
    try:
        for f in frames:
            w.append_data(f)
            n += 1
    finally:
        w.close()
    return n


def save_animation(motions: Sequence[Motion] | Motion, out_path: str | Path, *, progress: bool = False,
                   **kw: Any) -> Path:
    """Write the motions as an animated ``.gif`` or ``.mp4`` (by suffix), atomically.

    Keyword arguments: those of :class:`Scene`. GIF frame delays are whole
    centiseconds (30 fps plays at 33.3 fps). MP4 needs even sizes: an odd
    width or height is reduced by one pixel. ``progress`` shows a tqdm bar."""
    from physaug.io.atomic import atomic_write

    out_path = Path(out_path)
    suf = _check_suffix(out_path, ANIMATION_SUFFIXES)
    if suf == ".mp4" and "size" in kw:
        w, h = (int(v) for v in kw["size"])
        kw["size"] = (w - w % 2, h - h % 2)
    scene = Scene(motions, **kw)
    N = scene.n_frames

    def frames() -> Iterator[np.ndarray]:
        it = range(N)
        if progress:
            from tqdm import tqdm

            it = tqdm(it, desc=f"drawing {out_path.name}", unit="frame", leave=False)
        for k in it:
            yield scene.frame(k)

    def write(tmp: Path) -> None:
        if suf == ".gif":
            sample = [scene.frame(k) for k in sorted({0, N // 3, (2 * N) // 3, N - 1})]
            _write_gif(frames(), sample, tmp, scene.fps)
        else:
            _write_mp4(frames(), tmp, scene.fps)

    try:
        atomic_write(out_path, write)
    finally:
        scene.close()
    return out_path


def contact_sheet(motions: Sequence[Motion] | Motion, out_png: str | Path | None, n_frames: int = 8, *,
                  cols: int | None = None, select: str = "pose", size: tuple[int, int] | None = None,
                  follow: bool = True, **kw: Any) -> np.ndarray:
    """Key frames of the motions in a grid, written to ``out_png`` (atomically) if given.

    Args:
        n_frames: how many key frames (fewer if the motion has fewer frames).
        cols: grid columns (default: up to 4); rows follow.
        select: ``"pose"`` (spaced by pose change) or ``"even"`` (in time); see
            :meth:`Scene.key_frames`.
        size: ``(width, height)`` of *one cell*; default ``(320, 240)``, wider
            per motion in side layout.
        follow: the camera follows the motions (same scale in every cell).
        **kw: those of :class:`Scene`. The title and labels are drawn in the first cell.

    Returns:
        The sheet as RGB ``uint8`` ``[rows * cell_h, cols * cell_w, 3]``; every
        cell shows its time stamp.
    """
    from physaug.io.atomic import atomic_write

    if out_png is not None:
        _check_suffix(out_png, (".png",))
    n_mot = 1 if isinstance(motions, Motion) else len(motions)
    if size is None:
        size = (240 * n_mot, 240) if kw.get("layout") == "side" and n_mot > 1 else (320, 240)
    scene = Scene(motions, size=size, follow=follow, **kw)
    try:
        idx = scene.key_frames(n_frames, select)
        n = len(idx)
        c = int(cols) if cols else min(n, 4)
        if c < 1:
            raise ValidationError(f"cols {cols}: must be at least 1")
        r = math.ceil(n / c)
        W, H = scene.size
        sheet = np.full((r * H, c * W, 3), 255, dtype=np.uint8)
        for i, k in enumerate(idx):
            y, x = divmod(i, c)
            sheet[y * H:(y + 1) * H, x * W:(x + 1) * W] = scene.frame(int(k), decorate=(i == 0))
        # thin separators between cells
        for x in range(1, c):
            sheet[:, x * W - 1:x * W + 1] = (200, 200, 200)
        for y in range(1, r):
            sheet[y * H - 1:y * H + 1] = (200, 200, 200)
    finally:
        scene.close()
    if out_png is not None:
        import imageio.v3 as iio

        atomic_write(out_png, lambda tmp: iio.imwrite(tmp, sheet, extension=".png"))
    return sheet


def save_picture(motions: Sequence[Motion] | Motion, out_path: str | Path, *, n_frames: int = 8,
                 cols: int | None = None, select: str = "pose", progress: bool = False, **kw: Any) -> Path:
    """``.gif``/``.mp4`` -> :func:`save_animation`; ``.png`` -> :func:`contact_sheet`
    (``size`` is then the size of one cell; ``n_frames``, ``cols``, ``select``
    apply to the sheet only). Raises :class:`~physaug.errors.FormatError` for
    any other suffix before drawing anything."""
    suf = _check_suffix(out_path, PICTURE_SUFFIXES)
    if suf == ".png":
        contact_sheet(motions, out_path, n_frames, cols=cols, select=select, **kw)
    else:
        save_animation(motions, out_path, progress=progress, **kw)
    return Path(out_path)


__all__ = ["ORIGINAL", "GENERATED", "CORRECTED", "PALETTE", "NAMED_COLORS", "parse_color", "joint_side", "Camera",
           "Scene", "render_frames", "save_animation", "contact_sheet", "save_picture", "ANIMATION_SUFFIXES",
           "PICTURE_SUFFIXES"]
