"""The files that ship with physaug: the configs (``configs/``: pipeline configs, CVAE presets, IK specs, PPO
configs), the sample clips (``data/sample/``) and the demo's trained models (``models/``).

In a wheel they are package data, ``physaug/configs``, ``physaug/data`` and ``physaug/models`` (the repository's
folders, mapped into the package by ``setup.py``); in a source checkout run without installing they
are the repository's folders themselves. Either way :func:`config_dir` and :func:`data_dir` find them, and
:func:`find_config` turns a shipped config's name (``demo``, ``ik/hdm05_kickLFront1Reps``) into its path.
"""
from __future__ import annotations

import importlib.resources
from pathlib import Path

from physaug.errors import ValidationError


def _shipped(name: str) -> Path | None:
    """``physaug/<name>`` inside the installed package, or the repository's ``<name>/`` for a source checkout."""
    try:
        p = Path(str(importlib.resources.files("physaug") / name))
    except (ModuleNotFoundError, TypeError):  # pragma: no cover - physaug not importable as a package
        p = None
    if p is not None and p.is_dir():
        return p
    repo = Path(__file__).resolve().parents[2] / name  # src/physaug/resources.py -> the repository root
    return repo if repo.is_dir() else None


def config_dir() -> Path | None:
    """The folder of the shipped configs (``demo.toml``, ``hdm05.toml``, ``cvae/``, ``ik/``, ``ppo/``)."""
    return _shipped("configs")


def data_dir() -> Path | None:
    """The folder holding the sample clips (``sample/hdm05``, ``sample/cmu``)."""
    return _shipped("data")


def models_dir() -> Path | None:
    """The folder of the shipped trained models (``demo_cvae.pt``, ``demo_recogniser.pt``; ``models/README.md``)."""
    return _shipped("models")


def shipped_configs(kind: str = "") -> list[str]:
    """Names of the shipped configs under ``configs/<kind>`` (``""``: the pipeline configs), sorted."""
    d = config_dir()
    if d is None or not (d / kind).is_dir():
        return []
    return sorted(p.stem for p in (d / kind).glob("*.toml"))


def _bare_name(p: Path) -> bool:
    """Whether ``p`` is a shipped file's name rather than a path: no such file, no suffix, no folder."""
    return not (p.is_file() or p.suffix or len(p.parts) != 1)


def find_config(name_or_path: str | Path, kind: str = "", what: str = "config") -> Path:
    """A config file: a path as given (``x.toml``, ``dir/x``: its reader reports a missing file), or a bare name
    (``demo``), the shipped ``configs/<kind>/<name>.toml``.

    ``kind`` is ``""`` (pipeline configs), ``"cvae"``, ``"ik"`` or ``"ppo"``. A bare name that is neither a file nor
    shipped is one :class:`ValidationError` listing the shipped names."""
    p = Path(name_or_path)
    if not _bare_name(p):
        return p
    d = config_dir()
    q = d / kind / f"{p.name}.toml" if d is not None else None
    if q is not None and q.is_file():
        return q
    avail = ", ".join(shipped_configs(kind)) or "none"
    raise ValidationError(f"{what} {str(name_or_path)!r}: no such file, and not a shipped name (shipped: {avail})")


#: the shipped PPO policies (``models/<name>.pt``; models/README.md says how each was trained)
SHIPPED_POLICIES = ("hdm05_kick",)


def find_policy(name_or_path: str | Path) -> Path:
    """A policy file: a path as given (its reader reports a missing file), or the name of a shipped policy
    (``hdm05_kick``: ``models/hdm05_kick.pt``). A bare name that is neither is one :class:`ValidationError` listing
    the shipped names."""
    p = Path(name_or_path)
    if not _bare_name(p):
        return p
    d = models_dir()
    q = d / f"{p.name}.pt" if d is not None else None
    if p.name in SHIPPED_POLICIES and q is not None and q.is_file():
        return q
    raise ValidationError(f"policy {str(name_or_path)!r}: no such file, and not a shipped policy "
                          f"(shipped: {', '.join(SHIPPED_POLICIES)})")
