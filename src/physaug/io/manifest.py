"""Manifests for long jobs: one JSON object per line, appended as each item finishes.

A killed job leaves whole lines only (each row is written with one ``write``
call and flushed; a torn last line is ignored on reading), so a rerun reads the
manifest, skips the ids already done and carries on. Output files themselves
are written atomically (:mod:`physaug.io.atomic`) *before* their row is
appended, so a row always points at a complete file.
"""
from __future__ import annotations

import functools
import json
import logging
import os
import platform
import sys
from pathlib import Path
from typing import Any, Iterable, Mapping

log = logging.getLogger(__name__)


def read_manifest(path: str | Path) -> list[dict[str, Any]]:
    """All complete rows of a JSONL manifest (missing file: no rows; torn lines are skipped)."""
    p = Path(path)
    if not p.exists():
        return []
    rows = []
    with open(p, encoding="utf-8") as f:
        for k, line in enumerate(f, start=1):
            line = line.strip()
            if not line:
                continue
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                log.warning("%s:%d: skipping a torn manifest line (interrupted run?)", p, k)
    return rows


class Manifest:
    """Append-only JSONL manifest keyed by a row field (default ``"id"``)."""

    def __init__(self, path: str | Path, key: str = "id"):
        self.path = Path(path)
        self.key = key
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rows = read_manifest(self.path)
        self.done = {r.get(key) for r in self.rows}
        # a torn last line (no newline) would corrupt the next append: end it first
        if self.path.exists() and self.path.stat().st_size:
            with open(self.path, "rb") as f:
                f.seek(-1, os.SEEK_END)
                last = f.read(1)
            if last != b"\n":
                with open(self.path, "ab") as f:
                    f.write(b"\n")

    def __contains__(self, item_id: Any) -> bool:
        return item_id in self.done

    def append(self, row: Mapping[str, Any]) -> None:
        if self.key not in row:
            raise KeyError(f"manifest row lacks its key {self.key!r}")
        line = json.dumps(dict(row), sort_keys=True, default=_jsonable) + "\n"
        try:
            with open(self.path, "a", encoding="utf-8") as f:
                f.write(line)
                f.flush()
                os.fsync(f.fileno())
        except OSError as e:
            from physaug.io.atomic import named

            raise named(e, self.path) from None
        self.rows.append(dict(row))
        self.done.add(row[self.key])


def _jsonable(o: Any) -> Any:
    try:
        import numpy as np

        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, np.generic):
            return o.item()
    except ImportError:  # pragma: no cover
        pass
    return str(o)


_PACKAGES = ("physaug", "numpy", "scipy", "mujoco", "torch", "gymnasium", "stable-baselines3", "ray")


def versions(packages: Iterable[str] = _PACKAGES) -> dict:
    """Versions of Python, the platform and the given packages (None where not installed), and the CPU.

    The CPU matters: MKL and oneDNN pick their kernels by the host's instruction set, and kernels that round
    differently make the same seed train a different network on another host, unless the portable settings
    (``PHYSAUG_PORTABLE_NUMERICS=1``, :data:`physaug.PORTABLE_NUMERICS`) are in effect: ``numerics`` records
    them. ``torch_cpu_capability`` (ATen's own kernels) is recorded when torch is already loaded (this
    function does not import it)."""
    from importlib import metadata

    out: dict[str, Any] = {"python": sys.version.split()[0], "platform": platform.platform(), "cpu": cpu_model()}
    for p in packages:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    from physaug import NUMERICS_ENV

    out["numerics"] = {k: os.environ.get(k) for k in NUMERICS_ENV}
    torch = sys.modules.get("torch")
    if torch is not None:
        try:
            out["torch_cpu_capability"] = str(torch.backends.cpu.get_cpu_capability())
        except Exception:  # noqa: BLE001 - an old or partial torch
            out["torch_cpu_capability"] = None
    return out


@functools.cache
def cpu_model() -> str | None:
    """The processor's model name (``/proc/cpuinfo`` on Linux, else :func:`platform.processor`), None if unknown."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip() or None
    except OSError:
        pass
    return platform.processor() or None


def write_run_info(out_dir: str | Path, config: Mapping[str, Any], name: str = "run.json") -> Path:
    """Save the resolved config and versions beside a job's outputs (atomically)."""
    from physaug.io.atomic import atomic_write_json

    info = {"config": dict(config), "versions": versions(), "argv": sys.argv}
    return atomic_write_json(Path(out_dir) / name, info)
