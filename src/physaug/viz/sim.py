"""Videos of the simulated humanoid (``physaug render-sim``): MuJoCo's renderer on the states a physics correction
simulated, optionally beside the input skeleton.

``physaug correct`` saves, beside each corrected clip ``DIR/NAME.EXT``, its simulation ``DIR/sim/NAME.npz`` (NAME
the output's path relative to ``DIR`` without its extension): a :class:`SimRecord` with the keys

==============  ============================================================================================
``qpos``        ``[F, 67]`` float64 MuJoCo-frame states (Z up) at ``fps``
``fps``         scalar, the frame rate of ``qpos`` (the source's)
``model_xml``   0-d str: the humanoid's MJCF
``offset``      ``[3]`` and ``scale`` (scalar): the retarget's, ``pelvis = M (scale * root) + offset``, so
``scale``       a source point ``p`` (physaug frame, Y up) is ``M (scale * p) + offset`` in the simulation
``source``      0-d str: the input file
==============  ============================================================================================
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from physaug.errors import FormatError, ValidationError

SIM_KEYS = ("qpos", "fps", "model_xml", "offset", "scale", "source")
#: colour of the input skeleton drawn beside the humanoid (viz.render.ORIGINAL, green)
INPUT_RGBA = (0.17, 0.63, 0.17, 1.0)


@dataclass(frozen=True)
class SimRecord:
    """A corrected clip's simulation (see the module docstring for the file)."""

    qpos: np.ndarray  #: [F, 67] MuJoCo-frame states
    fps: float
    model_xml: str
    offset: np.ndarray  #: [3]
    scale: float
    source: str = ""

    @property
    def n_frames(self) -> int:
        return int(self.qpos.shape[0])

    def save(self, path: str | Path) -> Path:
        """Write the record as an npz (atomically)."""
        from physaug.io.atomic import atomic_write

        p = Path(path)
        arrays = {"qpos": np.asarray(self.qpos, dtype=np.float64), "fps": np.array(float(self.fps)),
                  "model_xml": np.array(self.model_xml), "offset": np.asarray(self.offset, dtype=np.float64),
                  "scale": np.array(float(self.scale)), "source": np.array(self.source)}

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as f:
                np.savez_compressed(f, **arrays)

        atomic_write(p, write)
        return p


def load_sim_record(path: str | Path) -> SimRecord:
    """Read a simulation npz; a missing key or a wrong shape is one :class:`FormatError` naming the file."""
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            missing = [k for k in SIM_KEYS if k not in z.files]
            if missing:
                raise FormatError(p, f"not a physaug simulation record: no {', '.join(missing)} "
                                     f"(keys: {', '.join(z.files)})")
            rec = SimRecord(qpos=np.asarray(z["qpos"], dtype=np.float64), fps=float(z["fps"]),
                            model_xml=str(z["model_xml"]), offset=np.asarray(z["offset"], dtype=np.float64),
                            scale=float(z["scale"]), source=str(z["source"]))
    except (OSError, ValueError) as e:
        raise FormatError(p, f"cannot read the simulation record: {e}") from None
    if rec.qpos.ndim != 2 or rec.qpos.shape[0] < 1 or rec.qpos.shape[1] != 67:
        raise FormatError(p, f"qpos has shape {rec.qpos.shape}, expected [F, 67]")
    if not np.all(np.isfinite(rec.qpos)):
        raise FormatError(p, "qpos holds non-finite values")
    if not (np.isfinite(rec.fps) and rec.fps > 0) or rec.offset.shape != (3,) or not rec.scale > 0:
        raise FormatError(p, f"fps {rec.fps}, offset shape {rec.offset.shape}, scale {rec.scale}: expected fps > 0, "
                             "offset [3], scale > 0")
    return rec


def sim_record_path(clip: str | Path) -> Path:
    """The simulation record of a corrected clip: ``clip`` itself if it is one (an npz with ``qpos`` and
    ``model_xml``), else ``D/sim/REL.npz`` for the nearest folder ``D`` above ``clip`` that has it (``REL`` the
    clip's path relative to ``D``, without its suffix)."""
    p = Path(clip)
    if not p.exists():
        raise FormatError(p, "no such file")
    if p.suffix.lower() == ".npz":
        with np.load(p, allow_pickle=False) as z:
            if "qpos" in z.files and "model_xml" in z.files:
                return p
    rp = p.resolve()
    for d in rp.parents:
        cand = d / "sim" / rp.relative_to(d).with_suffix(".npz")
        if cand.is_file():
            return cand
    raise FormatError(p, "no simulation record beside it (DIR/sim/NAME.npz, written by physaug correct)")


def resample_qpos(qpos: np.ndarray, fps: float, new_fps: float) -> np.ndarray:
    """``qpos [F, 67]`` at ``new_fps``: frames at ``k / new_fps`` for ``k = 0 .. floor(duration * new_fps)``, the
    root position and joint quaternions interpolated (linear, slerp), as :func:`physaug.kinematics.fk.resample`."""
    from physaug import rotations as R

    q = np.asarray(qpos, dtype=np.float64)
    F = q.shape[0]
    n_new = int(np.floor((F - 1) / fps * new_fps + 1e-9)) + 1
    t = np.arange(n_new) * (fps / new_fps)
    i0 = np.clip(np.floor(t + 1e-9).astype(int), 0, F - 1)
    i1 = np.minimum(i0 + 1, F - 1)
    a = np.clip(t - i0, 0.0, 1.0)
    a = np.where(a < 1e-9, 0.0, a)
    out = np.empty((n_new, q.shape[1]))
    out[:, :3] = q[i0, :3] * (1 - a)[:, None] + q[i1, :3] * a[:, None]
    quats0 = q[i0, 3:].reshape(n_new, 16, 4)
    quats1 = q[i1, 3:].reshape(n_new, 16, 4)
    out[:, 3:] = R.slerp(quats0, quats1, np.broadcast_to(a[:, None], (n_new, 16))).reshape(n_new, 64)
    return out


def sim_record_of(correction: Any, humanoid_xml: str, fps: float, source: str = "") -> SimRecord:
    """The record of a :class:`physaug.correction.runner.Correction`: its simulated states (control rate)
    resampled to ``fps`` (the source's), with the humanoid's MJCF and the retarget's ``offset`` and ``scale``."""
    ref = correction.reference
    q = resample_qpos(correction.track.qpos, float(ref.fps), float(fps))
    return SimRecord(qpos=q, fps=float(fps), model_xml=humanoid_xml, offset=np.asarray(ref.offset, dtype=float),
                     scale=float(ref.scale), source=source or str(ref.source or ""))


def input_segments(rec: SimRecord, motion: Any) -> np.ndarray:
    """The input skeleton's bones in the simulation's frame, per record frame: ``[F, J-1, 2, 3]``
    (``M (scale * p) + offset`` of the FK positions, at the record's frame times)."""
    from physaug.humanoid.mjcf import to_mj_vec
    from physaug.kinematics.fk import motion_fk

    pos, _ = motion_fk(motion)  # [T, J, 3] physaug frame, source units
    t = np.arange(rec.n_frames) / rec.fps
    idx = np.clip(np.round(t * motion.fps).astype(int), 0, motion.n_frames - 1)
    mj = to_mj_vec(rec.scale * pos[idx]) + rec.offset
    parents = np.asarray(motion.skeleton.parents)
    child = np.array([j for j in range(len(parents)) if parents[j] >= 0])
    return np.stack([mj[:, parents[child]], mj[:, child]], axis=2)


def _find_source(rec: SimRecord, rec_path: Path) -> Path:
    """The input file a record names: as written (absolute, or relative to the current folder), else relative to
    a folder above the record (a run made from another folder)."""
    src = Path(rec.source)
    if rec.source:
        for cand in [src, *(d / src for d in rec_path.resolve().parents)]:
            if cand.is_file():
                return cand
    raise FormatError(rec_path, f"the input it names, {rec.source!r}, is not there (needed beside the humanoid)")


def _beside_shift(azimuth_deg: float, metres: float) -> np.ndarray:
    """A horizontal shift to the camera's right (MuJoCo free camera at ``azimuth``)."""
    a = np.deg2rad(azimuth_deg)
    return metres * np.array([np.sin(a), -np.cos(a), 0.0])


def render_sim(clip: str | Path, out: str | Path, *, beside_input: bool = False, fps: float = 30.0,
               size: tuple[int, int] = (480, 360), progress: bool = False) -> Path:
    """Write the simulated humanoid of a corrected clip (``clip`` the corrected file or its ``sim/NAME.npz``) as
    ``out`` (``.mp4`` or ``.gif``), at ``fps`` (at most the record's); ``beside_input`` draws the input
    skeleton (green) beside it, in the same scene and scale. Returns ``out``."""
    from physaug.humanoid.render import SimRenderer
    from physaug.io.atomic import atomic_write
    from physaug.viz.render import _check_suffix, _write_gif, _write_mp4

    out = Path(out)
    suf = _check_suffix(out, (".mp4", ".gif"))
    if not fps > 0:
        raise ValidationError(f"render-sim: fps must be positive, got {fps}")
    rec_path = sim_record_path(clip)
    rec = load_sim_record(rec_path)
    fps = min(float(fps), rec.fps)
    q = resample_qpos(rec.qpos, rec.fps, fps)
    segs, shift = None, np.zeros(3)
    if beside_input:
        from physaug.io import load_motion

        motion = load_motion(_find_source(rec, rec_path))
        segs_src = input_segments(rec, motion)
        t = np.arange(q.shape[0]) / fps
        segs = segs_src[np.clip(np.round(t * rec.fps).astype(int), 0, rec.n_frames - 1)]
    w, h = (int(v) for v in size)
    if suf == ".mp4":
        w, h = w - w % 2, h - h % 2
    renderer = SimRenderer(rec.model_xml, w, h, distance=4.2 if beside_input else 3.6)
    if beside_input:
        shift = _beside_shift(renderer.camera.azimuth, 0.5)

    def frame(k: int) -> np.ndarray:
        qk = q[k].copy()
        look = (qk[0], qk[1], 0.9)
        if segs is None:
            return renderer.frame(qk, lookat=look)
        qk[:3] -= shift  # humanoid to the left, the input to the right, around the pelvis
        s = segs[k] + shift
        return renderer.frame(qk, lookat=look, segments=s, rgba=INPUT_RGBA, radius=0.025)

    def frames() -> Iterator[np.ndarray]:
        it = range(q.shape[0])
        if progress:
            from tqdm import tqdm

            it = tqdm(it, desc=f"rendering {out.name}", unit="frame", leave=False)
        for k in it:
            yield frame(k)

    def write(tmp: Path) -> None:
        if suf == ".gif":
            n = q.shape[0]
            _write_gif(frames(), [frame(k) for k in sorted({0, n // 3, (2 * n) // 3, n - 1})], tmp, fps)
        else:
            _write_mp4(frames(), tmp, fps)

    try:
        atomic_write(out, write)
    finally:
        renderer.close()
    return out


def report_figures(run_out: Path, rows: list[dict], dest: Path, *, size: tuple[int, int] = (320, 240),
                   fps: float = 15.0) -> list[tuple[str, str]]:
    """For ``physaug augment``'s report: the simulated humanoid of the first of ``rows`` (dataset manifest rows)
    whose corrected clip (``run_out/corrected/<method>/.../<name>``) has a simulation record, beside its input, as
    ``dest/simulated.gif``. Returns ``[(file name, caption)]``, empty when no clip has a record. Never raises:
    a picture must not break the report."""
    import logging

    log = logging.getLogger("physaug.report")
    for r in rows:
        stage = Path(run_out) / "corrected" / str(r.get("method"))
        clip = next(stage.rglob(Path(str(r.get("output"))).name), None) if stage.is_dir() else None
        try:
            if clip is None or not clip.is_file():
                continue
            sim_record_path(clip)
        except FormatError:
            continue
        name, caption = "simulated.gif", f"{r.get('label')}: {clip.name} as simulated (MuJoCo)"
        try:
            try:
                render_sim(clip, Path(dest) / name, beside_input=True, fps=fps, size=size)
                caption += ", beside its input (green)"
            except FormatError:  # the input it names is not there: the humanoid alone
                render_sim(clip, Path(dest) / name, fps=fps, size=size)
        except Exception as e:  # noqa: BLE001
            log.warning("report: the simulated humanoid of %s not rendered: %s", clip, e)
            return []
        return [(name, caption)]
    return []
