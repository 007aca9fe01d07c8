"""What a motion file's name tells: dataset, actor, class, frame rate, take.

* HDM05 cut: ``HDM_<actor>_<class>_<NNN>_<fps>.amc`` (``HDM_bd_kickLFront1Reps_001_120.amc``),
  optionally followed by tags of generated motions (``..._120_ik003.amc``);
* HDM05 uncut: ``HDM_<actor>_<take>_<fps>.amc`` (no class);
* CMU: ``<subject>_<trial>[-<description>].amc|bvh`` (``07_05-walk.amc``); the
  class comes from the description.
"""
from __future__ import annotations

import re
from pathlib import Path

_HDM_CUT = re.compile(r"^HDM_(?P<actor>[a-z]{2})_(?P<label>[A-Za-z][A-Za-z0-9]*)_(?P<num>\d{3})_(?P<fps>\d+)"
                      r"(?P<tag>(?:_[A-Za-z0-9]+)*)$")
_HDM_TAKE = re.compile(r"^HDM_(?P<actor>[a-z]{2})_(?P<take>\d{2}-\d{2}_\d{2})_(?P<fps>\d+)$")
_CMU = re.compile(r"^(?P<subject>\d+)_(?P<trial>\d+)(?:-(?P<desc>[A-Za-z][\w]*))?$")


def parse_name(path: str | Path) -> dict[str, object]:
    """``{"dataset", "actor", "label", "fps"?, "take"?}`` from a file name (values may be None)."""
    stem = Path(path).stem
    m = _HDM_CUT.match(stem)
    if m:
        out = {"dataset": "hdm05", "actor": m["actor"], "label": m["label"], "fps": float(m["fps"]), "take": m["num"]}
        if m["tag"]:
            out["tag"] = m["tag"][1:]  # e.g. "ik003" or "cvae007_mpc": a generated motion of that class
        return out
    m = _HDM_TAKE.match(stem)
    if m:
        return {"dataset": "hdm05", "actor": m["actor"], "label": None, "fps": float(m["fps"]), "take": m["take"]}
    m = _CMU.match(stem)
    if m:
        return {"dataset": "cmu", "actor": m["subject"].zfill(2), "label": m["desc"], "take": m["trial"]}
    return {"dataset": None, "actor": None, "label": None}
