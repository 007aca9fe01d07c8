"""Folders of mocap files as tables of clips, and leave-one-actor-out splits.

Where a clip's class (and actor) comes from, first that applies (``Clip.label_source`` says which):

1. ``manifest``: a label manifest (``path,label,actor``; :mod:`physaug.io.labels`), given or found as
   ``labels.csv`` / ``labels.toml`` in the scanned folder;
2. ``name``: the file name (HDM05 and CMU patterns, :func:`physaug.io.names.parse_name`);
3. ``cmu_index``: a CMU file whose name carries no description, from a CMU index CSV when one is given;
4. ``folder``: the parent folder's name, when ``folder_labels`` is on (``walk/take_01.bvh`` is a walk).

The shared data folder (HDM05, CMU) is :func:`shared_data_dir`: the environment variable ``PHYSAUG_SHARED``,
else ``shared/data`` beside the repository (``<repository>/../shared/data``).
"""
from __future__ import annotations

import csv
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Iterable, Sequence

from physaug.errors import FormatError
from physaug.io.asfamc import find_asf
from physaug.io.atomic import atomic_write_text
from physaug.io.names import parse_name

MOTION_SUFFIXES = (".amc", ".bvh", ".npz")

#: the environment variable that names the shared data folder
SHARED_ENV = "PHYSAUG_SHARED"


def shared_data_dir() -> Path:
    """The shared mocap data folder: ``$PHYSAUG_SHARED`` when set, else ``../shared/data`` beside the
    repository (the folder holding ``src/``). The folder may be missing; callers check what they need in it."""
    env = os.environ.get(SHARED_ENV, "").strip()
    if env:
        return Path(env).expanduser()
    return Path(__file__).resolve().parents[4] / "shared" / "data"


@dataclass(frozen=True)
class Clip:
    """One row of a dataset table."""

    path: str
    skeleton_file: str | None
    label: str | None
    actor: str | None
    frames: int
    fps: float
    format: str
    label_source: str | None = None  #: "manifest", "name", "cmu_index", "folder" or None (unlabelled)

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def count_frames(path: str | Path) -> tuple[int, float | None]:
    """``(frames, fps or None)`` read cheaply from a file's text, without parsing the motion."""
    p = Path(path)
    suf = p.suffix.lower()
    if suf == ".amc":
        n = 0
        with open(p, "rb") as f:
            for line in f:
                if line[:1].isdigit() and line.strip().isdigit():
                    n += 1
        return n, None
    if suf == ".bvh":
        frames = fps = None
        with open(p, "r", encoding="latin-1") as f:
            for line in f:
                s = line.strip()
                if s.lower().startswith("frames:"):
                    frames = int(s.split(":", 1)[1])
                elif s.lower().startswith("frame time:"):
                    fps = 1.0 / float(s.split(":", 1)[1])
                    break
        if frames is None:
            raise FormatError(p, "no 'Frames:' line")
        return frames, fps
    if suf == ".npz":
        import numpy as np

        with np.load(p) as z:
            return int(z["root_pos"].shape[0]), float(z["fps"])
    raise FormatError(p, f"unknown motion file type {suf!r}")


def load_cmu_index(csv_path: str | Path) -> dict[tuple[str, str], str]:
    """``{(subject, trial): description}`` from the CMU trial index CSV (``cmu_motion_index.csv``)."""
    out = {}
    with open(csv_path, newline="", encoding="latin-1") as f:
        for row in csv.DictReader(f):
            try:
                s = str(int(row.get("Subject", "").strip())).zfill(2)
                t = str(int(row.get("Trial #", row.get("Trial", "")).strip())).zfill(2)
            except (ValueError, AttributeError):
                continue
            out[(s, t)] = (row.get("Motion Description") or "").strip()
    return out


def scan(folder: str | Path, *, classes: Sequence[str] | None = None, cmu_index: str | Path | None = None,
         recursive: bool = True, labels: str | Path | None = None, folder_labels: bool = False) -> list[Clip]:
    """Table of the motion files below ``folder``, sorted by path.

    Args:
        classes: keep only these labels.
        cmu_index: a CMU index CSV to label CMU files whose names carry no description.
        labels: a label manifest (default: ``labels.csv`` or ``labels.toml`` in ``folder``, if there).
        folder_labels: label files no other source labels by their parent folder's name.
    """
    from physaug.io.labels import find_label_manifest, read_label_manifest

    folder = Path(folder)
    if not folder.is_dir():
        raise FormatError(folder, "not a folder")
    idx = load_cmu_index(cmu_index) if cmu_index else {}
    mpath = labels if labels is not None else find_label_manifest(folder)
    manifest = read_label_manifest(mpath) if mpath is not None else None
    files: Iterable[Path] = folder.rglob("*") if recursive else folder.glob("*")
    clips = []
    for p in sorted(files):
        if p.suffix.lower() not in MOTION_SUFFIXES or not p.is_file():
            continue
        info = parse_name(p)
        label, actor, source = _label(p, info, manifest, idx, folder if folder_labels else None)
        if classes is not None and label not in classes:
            continue
        frames, fps = count_frames(p)
        fps = fps or info.get("fps") or 120.0
        sk = None
        if p.suffix.lower() == ".amc":
            try:
                sk = str(find_asf(p))
            except FormatError:
                sk = None
        clips.append(Clip(str(p), sk, label, actor, frames, float(fps), p.suffix.lower()[1:], source))
    return clips


def _label(p: Path, info: dict, manifest, idx: dict, root: Path | None) -> tuple[str | None, str | None, str | None]:
    """``(label, actor, source)`` of one file (see the module doc for the order)."""
    actor = info.get("actor")
    if manifest is not None:
        hit = manifest.lookup(p)
        if hit is not None and hit[0]:
            return hit[0], hit[1] or actor, "manifest"
    if info.get("label"):
        return info["label"], actor, "name"
    if info.get("dataset") == "cmu" and idx:
        lab = idx.get((str(info["actor"]), str(info.get("take", "")).zfill(2))) or None
        if lab:
            return lab, actor, "cmu_index"
    if root is not None and p.parent.resolve() != root.resolve():
        return p.parent.name, actor, "folder"
    return None, actor, None


def leave_one_actor_out(clips: Sequence[Clip], actor: str) -> tuple[list[Clip], list[Clip]]:
    """``(train, test)``: the test set is every clip of ``actor``."""
    actors = {c.actor for c in clips}
    if actor not in actors:
        raise ValueError(f"actor {actor!r} not in the clips (actors: {sorted(a for a in actors if a)})")
    return [c for c in clips if c.actor != actor], [c for c in clips if c.actor == actor]


def actor_folds(clips: Sequence[Clip]) -> list[tuple[str, list[Clip], list[Clip]]]:
    """Every leave-one-actor-out fold: ``[(actor, train, test), ...]`` sorted by actor."""
    return [(a, *leave_one_actor_out(clips, a)) for a in sorted({c.actor for c in clips if c.actor})]


def write_table(clips: Sequence[Clip], path: str | Path) -> None:
    """Write the clip table as TSV (atomically)."""
    cols = ["path", "skeleton_file", "label", "actor", "frames", "fps", "format", "label_source"]
    rows = ["\t".join(cols)] + ["\t".join("" if getattr(c, k) is None else str(getattr(c, k)) for k in cols)
                                for c in clips]
    atomic_write_text(path, "\n".join(rows) + "\n")
