"""Windows of canonical joint positions for motion prediction (MotionAug's HDM05 protocol).

The exact windowing (see also ``docs/prediction.md``):

1. **Downsample** every clip to 60 Hz. A 120 Hz clip keeps frames ``0, 2, 4, ...``
   (``Motion.slice(0, None, 2)``); a clip at any other rate whose rate is an
   integer multiple of 60 keeps every ``fps/60``-th frame from frame 0, else it is
   resampled with :func:`physaug.kinematics.resample` (slerp, frames at ``k/60`` s).
2. **Joints**: 3-D positions (FK, metres, Y up) of the reference skeleton's
   non-end-site joints, minus those that sit on their parent at rest (zero offset;
   on HDM05: ``lhipjoint``, ``rhipjoint``, ``lowerback`` coincide with ``root``):
   28 joints on HDM05, listed in :func:`select_joints`.
3. **Windows** of ``N_OBS + N_PRED = 12 + 30 = 42`` consecutive 60 Hz frames; the
   window starting at frame ``s`` observes frames ``s .. s+11`` and predicts
   ``s+12 .. s+41``. Starts are ``0, stride, 2 stride, ...`` while ``s + 42 <= T``
   (no padding; a clip shorter than 42 frames at 60 Hz gives no window and is
   skipped). Training stride 5, validation and test stride 10 (defaults).
4. **Canonical frame** per window: every frame is expressed relative to the root
   at the *last observed* frame ``p = s + 11``: subtract the root's horizontal
   position (x, z; heights are kept) and rotate about +Y by minus the root heading
   (:func:`physaug.kinematics.heading`), so the character faces +Z at frame ``p``
   and the trajectory (translation) stays in the data.
"""
from __future__ import annotations

import csv
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from physaug.conventions import UP_AXIS
from physaug.errors import ValidationError

log = logging.getLogger("physaug.prediction")

SIX_CLASSES = ("kickLFront1Reps", "jogLeftCircle4StepsRstart", "sneak2StepsLStart", "grabHighR", "depositFloorR",
               "throwBasketball")
FPS = 60.0
N_OBS = 12
N_PRED = 30
WINDOW = N_OBS + N_PRED
TRAIN_STRIDE = 5
TEST_STRIDE = 10


class LeakageError(ValidationError):
    """An augmented set was generated from the held-out actor's takes."""


# ---------------------------------------------------------------------------
# joints and per-clip arrays
# ---------------------------------------------------------------------------
def select_joints(skeleton) -> tuple[str, ...]:
    """Names of the non-end-site joints that do not coincide with their parent at rest (root kept)."""
    ends = set(skeleton.end_sites)
    off = np.linalg.norm(skeleton.offsets, axis=-1)
    return tuple(n for j, n in enumerate(skeleton.joint_names)
                 if j not in ends and (j == 0 or off[j] > 1e-6))


def downsample(motion, fps: float = FPS):
    """The motion at ``fps``: exact frame decimation from frame 0 when the rate is a multiple, else resampled."""
    ratio = motion.fps / fps
    if abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1:
        return motion.slice(0, None, int(round(ratio)))
    from physaug.kinematics import resample

    return resample(motion, fps)


@dataclass
class ClipArrays:
    """One clip at 60 Hz: selected-joint world positions, root heading, and labels."""

    pos: np.ndarray  # [T, J, 3] metres, world
    heading: np.ndarray  # [T] rad about +Y
    label: str
    actor: str | None
    name: str  # file stem (identifies a take)
    source: str | None = None  # for augmented clips: the take it was made from (stem), if known

    @property
    def n_frames(self) -> int:
        return int(self.pos.shape[0])


def clip_arrays(motion, joints: Sequence[str], *, label: str | None = None, name: str | None = None,
                source: str | None = None, fps: float = FPS) -> ClipArrays:
    """Downsample ``motion``, run FK, keep ``joints`` (by name) and the root heading."""
    from physaug.kinematics import heading, motion_fk

    m = downsample(motion, fps)
    sk = m.skeleton
    try:
        idx = [sk.index(n) for n in joints]
    except KeyError as e:
        raise ValidationError(f"{motion.source or 'motion'}: skeleton {sk.name!r} lacks a benchmark joint: {e}") from None
    pos, glob = motion_fk(m)
    h = heading(sk, glob[:, 0])
    lab = label or m.label
    if not lab:
        raise ValidationError(f"{motion.source or 'motion'}: no class label")
    nm = name or (Path(m.source).stem if m.source else "motion")
    return ClipArrays(pos[:, idx].astype(np.float64), h.astype(np.float64), lab, m.actor, nm, source)


# ---------------------------------------------------------------------------
# windows
# ---------------------------------------------------------------------------
def window_starts(n_frames: int, stride: int, length: int = WINDOW) -> np.ndarray:
    """Start frames ``0, stride, ...`` of every window of ``length`` that fits in ``n_frames``."""
    if stride < 1:
        raise ValidationError(f"stride must be >= 1, got {stride}")
    if n_frames < length:
        return np.zeros(0, dtype=np.int64)
    return np.arange(0, n_frames - length + 1, stride, dtype=np.int64)


def canonical_windows(pos: np.ndarray, heading: np.ndarray, starts: np.ndarray, n_obs: int = N_OBS,
                      length: int = WINDOW) -> np.ndarray:
    """``[N, length, J, 3]`` windows of ``pos [T, J, 3]`` in the frame of the root at frame ``s + n_obs - 1``.

    ``heading [T]`` is the root heading per frame (rad about +Y)."""
    starts = np.asarray(starts, dtype=np.int64)
    idx = starts[:, None] + np.arange(length)[None, :]
    w = pos[idx]  # [N, L, J, 3]
    piv = starts + n_obs - 1
    origin = pos[piv, 0].copy()  # root of the pivot frame
    origin[:, UP_AXIS] = 0.0
    ang = -heading[piv]
    c, s = np.cos(ang)[:, None, None], np.sin(ang)[:, None, None]
    d = w - origin[:, None, None, :]
    # rotation about +Y by `ang`: x' = c x + s z, z' = -s x + c z
    out = np.empty_like(d)
    out[..., 0] = c * d[..., 0] + s * d[..., 2]
    out[..., 1] = d[..., 1]
    out[..., 2] = -s * d[..., 0] + c * d[..., 2]
    return out


@dataclass
class WindowSet:
    """Windows drawn lazily from concatenated clips (``get`` canonicalises a batch)."""

    pos: np.ndarray  # [F, J, 3]
    heading: np.ndarray  # [F]
    starts: np.ndarray  # [N] global frame index of each window
    labels: np.ndarray  # [N] class index
    is_real: np.ndarray  # [N] bool
    classes: tuple[str, ...]
    clips: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.starts.shape[0])

    def materialize(self, max_bytes: int = 768 << 20) -> bool:
        """Canonicalise every window once (float32) when they fit in ``max_bytes``; ``get`` then gathers."""
        need = len(self) * WINDOW * self.n_joints * 3 * 4
        if need > max_bytes or len(self) == 0:
            return False
        if getattr(self, "_all", None) is None:
            self._all = np.concatenate([self._compute(self.starts[s:s + 4096], np.float32)
                                        for s in range(0, len(self), 4096)])
        return True

    def get(self, idx: np.ndarray | None = None, dtype=np.float32) -> np.ndarray:
        """``[n, 42, J*3]`` canonical windows (all of them when ``idx`` is None)."""
        cache = getattr(self, "_all", None)
        if cache is not None and dtype == np.float32:
            return cache if idx is None else cache[np.asarray(idx)]
        st = self.starts if idx is None else self.starts[np.asarray(idx)]
        return self._compute(st, dtype)

    def _compute(self, st: np.ndarray, dtype) -> np.ndarray:
        w = canonical_windows(self.pos, self.heading, st)
        return w.reshape(w.shape[0], w.shape[1], -1).astype(dtype)

    @property
    def n_joints(self) -> int:
        return int(self.pos.shape[1])


def build_windows(clips: Sequence[ClipArrays], stride: int, classes: Sequence[str],
                  real: Sequence[bool] | bool = True) -> WindowSet:
    """Every window (``stride``) of ``clips``, concatenated; clips shorter than 42 frames are skipped."""
    classes = tuple(classes)
    if isinstance(real, bool):
        real = [real] * len(clips)
    pos, head, starts, labels, isr, names = [], [], [], [], [], []
    off = 0
    J = None
    for c, r in zip(clips, real):
        if J is None:
            J = c.pos.shape[1]
        elif c.pos.shape[1] != J:
            raise ValidationError(f"{c.name}: {c.pos.shape[1]} joints, expected {J}")
        st = window_starts(c.n_frames, stride)
        if len(st) == 0:
            log.debug("%s: %d frames at 60 Hz < %d, skipped", c.name, c.n_frames, WINDOW)
            continue
        if c.label not in classes:
            raise ValidationError(f"{c.name}: class {c.label!r} not in {classes}")
        pos.append(c.pos)
        head.append(c.heading)
        starts.append(st + off)
        labels.append(np.full(len(st), classes.index(c.label)))
        isr.append(np.full(len(st), bool(r)))
        names.append(c.name)
        off += c.n_frames
    if not pos:
        return WindowSet(np.zeros((0, J or 1, 3)), np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64),
                         np.zeros(0, bool), classes, [])
    return WindowSet(np.concatenate(pos), np.concatenate(head), np.concatenate(starts), np.concatenate(labels),
                     np.concatenate(isr), classes, names)


def concat_windows(a: WindowSet, b: WindowSet) -> WindowSet:
    if len(a) == 0:
        return b
    if len(b) == 0:
        return a
    off = a.pos.shape[0]
    return WindowSet(np.concatenate([a.pos, b.pos]), np.concatenate([a.heading, b.heading]),
                     np.concatenate([a.starts, b.starts + off]), np.concatenate([a.labels, b.labels]),
                     np.concatenate([a.is_real, b.is_real]), a.classes, a.clips + b.clips)


# ---------------------------------------------------------------------------
# real data: leave one actor out, validation takes
# ---------------------------------------------------------------------------
def validation_takes(train_clips: Sequence[Any], every: int = 6) -> set[str]:
    """Stems of the validation takes: per class, sorted by path, takes ``i % every == every - 1``."""
    out = set()
    for lab in sorted({c.label for c in train_clips}):
        cl = sorted((c for c in train_clips if c.label == lab), key=lambda c: Path(c.path).name)
        out |= {Path(c.path).stem for i, c in enumerate(cl) if i % every == every - 1}
    return out


def load_real(clip_rows: Sequence[Any], joints: Sequence[str] | None = None, progress: bool = False
              ) -> tuple[list[ClipArrays], tuple[str, ...]]:
    """Clip arrays of dataset rows (``physaug.io.datasets.Clip``); joints default to the first skeleton's."""
    from tqdm import tqdm

    from physaug.io import load_motion

    out = []
    for c in tqdm(clip_rows, desc="load real", disable=not progress, unit="clip"):
        m = load_motion(c.path)
        if joints is None:
            joints = select_joints(m.skeleton)
        out.append(clip_arrays(m, joints, label=c.label, name=Path(c.path).stem))
        out[-1].actor = c.actor
    return out, tuple(joints or ())


# ---------------------------------------------------------------------------
# augmented folders: manifest, provenance, leakage
# ---------------------------------------------------------------------------
_SOURCE_COLS = ("source", "sources", "source_path", "source_file", "source_take", "src")
_ACTOR_COLS = ("source_actor", "source_actors", "actor", "actors", "train_actors", "training_actors")
_HOLDOUT_COLS = ("holdout", "heldout", "held_out", "holdout_actor")


def _split_multi(v: str | None) -> list[str]:
    if not v:
        return []
    for sep in ";,+|":
        v = v.replace(sep, " ")
    return [x for x in v.split() if x]


def _actor_of(source: str) -> str | None:
    from physaug.io.datasets import parse_name

    a = parse_name(source).get("actor")
    return str(a) if a else None


@dataclass
class AugItem:
    path: Path
    label: str
    sources: list[str]  # stems of source takes (may be empty: unknown)
    actors: list[str]  # actors the item derives from (may be empty)
    holdout: list[str] | None  # the actors the generator was told to hold out, when the manifest says


def _row_item(folder: Path, r: dict, classes: Sequence[str]) -> AugItem | None:
    from physaug.io.datasets import parse_name

    rel = r.get("path") or r.get("output") or r.get("file")
    if not rel:
        return None
    p = Path(str(rel))
    p = p if p.is_absolute() else folder / p
    srcs = [Path(x).stem for c in _SOURCE_COLS if c in r for x in _split_multi(str(r[c] or ""))]
    actors = [a for c in _ACTOR_COLS if c in r for a in _split_multi(str(r[c] or ""))]
    hc = [c for c in _HOLDOUT_COLS if c in r]
    hold = [a for c in hc for a in _split_multi(str(r[c] or ""))] if hc else None
    lab = r.get("label") or r.get("class")
    if not lab:
        lab = parse_name(p).get("label") or next((parse_name(x).get("label") for x in srcs), None)
    if lab not in classes:
        lab = next((q.name for q in p.parents if q.name in classes), lab)
    return AugItem(p, str(lab or ""), srcs, actors, hold)


def _name_provenance(it: AugItem) -> AugItem:
    """A generated file named after its source take (``HDM_bd_kick_001_120_ik003``) names its source and actor.

    A CVAE sample (tag ``cvae``: ``HDM_bd_kick_007_120_cvae``, as the pipeline names them) is named
    after its reference skeleton's actor and a sample index, not a take: it gets the actor but no
    source take (so it is not dropped as if made from validation take 007)."""
    from physaug.io.datasets import parse_name

    info = parse_name(it.path)
    if info.get("dataset") == "hdm05" and info.get("actor"):
        it.actors = sorted(set(it.actors) | {str(info["actor"])})
        tag = info.get("tag")
        if not (tag and str(tag).startswith("cvae")):
            stem = it.path.stem
            src = stem[: -len(tag) - 1] if tag and stem.endswith("_" + str(tag)) else stem
            if src not in it.sources:
                it.sources.append(src)
    it.actors = sorted(set(it.actors) | {a for a in (_actor_of(s) for s in it.sources) if a})
    return it


def read_augmented(folder: str | Path, classes: Sequence[str]) -> list[AugItem]:
    """The motions of an augmented folder with their class and provenance.

    Rows of ``folder/manifest.tsv`` (``path`` + ``label``/``class`` columns, as ``augment-cvae``
    writes) or ``folder/manifest.jsonl`` (``output``/``path`` + ``source`` ..., as ``augment-ik``
    and ``physaug augment``'s ``dataset/`` write; rows with ``kept: false`` are skipped), paths
    relative to the folder; else every motion file below the folder. Provenance
    (source take, actors, the generator's held-out actors) comes from the columns
    ``source``/``source_actor``/``actor``/``holdout`` ... and from HDM05-style file names
    (``HDM_bd_kick_001_120_ik003``: made from take ``HDM_bd_kick_001_120`` of actor ``bd``).
    The class is the row's label, else the file name's, the source's, or a parent folder's."""

    from physaug.io.datasets import MOTION_SUFFIXES

    folder = Path(folder)
    if not folder.is_dir():
        raise ValidationError(f"augmented set {folder}: not a folder")
    tsv, jsonl = folder / "manifest.tsv", folder / "manifest.jsonl"
    items: list[AugItem] = []
    if tsv.is_file():
        with open(tsv, newline="") as f:
            rd = csv.DictReader(f, delimiter="\t")
            cols = rd.fieldnames or []
            if "path" not in cols or not ({"label", "class"} & set(cols)):
                raise ValidationError(f"{tsv}: needs 'path' and 'label' columns, has {cols}")
            rows = list(rd)
    elif jsonl.is_file():
        from physaug.io.manifest import read_manifest

        rows = read_manifest(jsonl)
        if rows and not any(k in rows[0] for k in ("path", "output", "file")):
            raise ValidationError(f"{jsonl}: rows need an 'output' or 'path' field, have {sorted(rows[0])}")
    else:
        rows = [{"path": str(p.relative_to(folder))} for p in sorted(folder.rglob("*"))
                if p.suffix.lower() in MOTION_SUFFIXES and p.is_file()]
    seen = set()
    for r in rows:
        if r.get("kept") is False:  # a pipeline dataset manifest also lists the rejected motions
            continue
        it = _row_item(folder, r, classes)
        if it is None or str(it.path) in seen:
            continue
        seen.add(str(it.path))
        items.append(_name_provenance(it))
    kept = [it for it in items if it.label in classes]
    if items and not kept:
        raise ValidationError(f"augmented set {folder}: none of its {len(items)} motions is of classes {list(classes)}")
    return kept


def check_leakage(items: Sequence[AugItem], heldout: str, where: str) -> None:
    """Raise :class:`LeakageError` if any item was made from ``heldout``'s takes (or by a
    generator that was not told to hold ``heldout`` out)."""
    bad = [it for it in items if heldout in it.actors]
    if bad:
        raise LeakageError(f"augmented set {where}: {len(bad)} motions derive from held-out actor {heldout!r} "
                           f"(e.g. {bad[0].path} from {bad[0].sources or bad[0].actors}); regenerate it from the "
                           f"training actors only")
    bad = [it for it in items if it.holdout is not None and heldout not in it.holdout]
    if bad:
        raise LeakageError(f"augmented set {where}: {len(bad)} motions come from a generator that held out "
                           f"{bad[0].holdout} but not {heldout!r} (e.g. {bad[0].path}); it saw the test actor")


def load_augmented(folder: str | Path, joints: Sequence[str], classes: Sequence[str], heldout: str,
                   exclude_sources: set[str] = frozenset(), progress: bool = False) -> tuple[list[ClipArrays], dict]:
    """Clip arrays of an augmented folder, after the leakage check. Motions made from
    ``exclude_sources`` (validation takes) are dropped. Returns ``(clips, info)``."""
    from tqdm import tqdm

    from physaug.io import load_motion

    items = read_augmented(folder, classes)
    check_leakage(items, heldout, str(folder))
    out, dropped, unknown = [], 0, 0
    for it in tqdm(items, desc=f"load {Path(folder).name}", disable=not progress, unit="clip"):
        if set(it.sources) & set(exclude_sources):
            dropped += 1
            continue
        m = load_motion(it.path)
        # provenance the file itself carries
        srcs = list(it.sources)
        for k in ("ik_source", "source_take", "source"):
            v = m.meta.get(k)
            if isinstance(v, str) and v:
                srcs.append(Path(v).stem)
        acts = set(it.actors) | {a for a in (_actor_of(s) for s in srcs) if a}
        if m.actor:
            acts.add(str(m.actor))
        if heldout in acts:
            raise LeakageError(f"augmented set {folder}: {it.path} derives from held-out actor {heldout!r} "
                               f"(sources {srcs or sorted(acts)})")
        if set(srcs) & set(exclude_sources):
            dropped += 1
            continue
        if not srcs and not acts and it.holdout is None:
            unknown += 1
        out.append(clip_arrays(m, joints, label=it.label, name=it.path.stem, source=srcs[0] if srcs else None))
    info = {"folder": str(folder), "motions": len(out), "dropped_validation_sources": dropped,
            "unknown_provenance": unknown}
    if unknown:
        log.warning("augmented set %s: %d motions carry no provenance (source take/actor); cannot check them "
                    "for leakage", folder, unknown)
    return out, info
