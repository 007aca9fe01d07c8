"""Class (and actor) labels from a manifest file: ``path,label,actor`` rows in CSV, or the same in TOML.

CSV (a header row names the columns; ``actor`` may be left out or empty)::

    path,label,actor
    walks/take_01.bvh,walk,anna
    take_07.bvh,jump,

TOML::

    [[clip]]
    path = "walks/take_01.bvh"
    label = "walk"
    actor = "anna"

Paths are relative to the manifest's folder (absolute ones are taken as they are); a bare file name matches a
file of that name anywhere below it. :func:`physaug.io.datasets.scan` finds ``labels.csv`` or ``labels.toml``
in the folder it scans by itself.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

from physaug.errors import FormatError

MANIFEST_NAMES = ("labels.csv", "labels.toml")


@dataclass(frozen=True)
class LabelManifest:
    """Labels by file: ``by_path`` (resolved path -> (label, actor)) and ``by_name`` (bare file names)."""

    path: Path
    by_path: dict[str, tuple[str | None, str | None]]
    by_name: dict[str, tuple[str | None, str | None]]

    def lookup(self, file: str | Path) -> tuple[str | None, str | None] | None:
        """``(label, actor)`` of ``file``, or ``None`` when the manifest does not list it."""
        p = Path(file)
        hit = self.by_path.get(str(p.resolve()))
        return hit if hit is not None else self.by_name.get(p.name)


def _rows_csv(path: Path) -> list[tuple[int, dict[str, str]]]:
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            rd = csv.DictReader(f)
            cols = [c.strip().lower() for c in (rd.fieldnames or [])]
            if "path" not in cols or "label" not in cols:
                raise FormatError(path, f"a label manifest needs a header with path and label (and actor) columns, "
                                        f"got {rd.fieldnames}", 1)
            return [(i + 2, {k.strip().lower(): (v or "").strip() for k, v in r.items() if k}) for i, r in
                    enumerate(rd)]
    except OSError as e:
        raise FormatError(path, f"cannot be read: {e}") from None


def _rows_toml(path: Path) -> list[tuple[int | None, dict[str, str]]]:
    from physaug.io.tomlfile import read_toml

    d = read_toml(path, "label manifest")
    clips = d.get("clip")
    if not isinstance(clips, list) or not all(isinstance(c, dict) for c in clips):
        raise FormatError(path, "a label manifest needs [[clip]] tables with path, label (and actor)")
    out = []
    for c in clips:
        bad = [k for k, v in c.items() if not isinstance(v, str)]
        if bad:
            raise FormatError(path, f"clip {c.get('path')!r}: {', '.join(bad)} must be strings")
        out.append((None, {k.lower(): v.strip() for k, v in c.items()}))
    return out


def read_label_manifest(path: str | Path) -> LabelManifest:
    """Read a ``.csv`` or ``.toml`` label manifest; :class:`FormatError` naming the file and row on bad input."""
    path = Path(path)
    if not path.is_file():
        raise FormatError(path, "label manifest not found")
    rows = _rows_toml(path) if path.suffix.lower() == ".toml" else _rows_csv(path)
    by_path, by_name = {}, {}
    for line, r in rows:
        f = r.get("path", "")
        if not f:
            raise FormatError(path, "a row without a path", line)
        val = (r.get("label") or None, r.get("actor") or None)
        p = Path(f)
        if len(p.parts) == 1:
            by_name[p.name] = val
        by_path[str((p if p.is_absolute() else path.parent / p).resolve())] = val
    return LabelManifest(path, by_path, by_name)


def find_label_manifest(folder: str | Path) -> Path | None:
    """``labels.csv`` or ``labels.toml`` in ``folder``, if there is one."""
    for n in MANIFEST_NAMES:
        p = Path(folder) / n
        if p.is_file():
            return p
    return None
