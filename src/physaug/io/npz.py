"""physaug's own ``.npz`` motion format (lossless, fast).

Keys (all numpy arrays; strings as 0-d unicode arrays):

========================  ==========================================================
``format``                ``"physaug-motion"``
``version``               format version (1)
``fps``                   float, frames per second
``root_pos``              ``[T, 3]`` float64, metres
``rotations``             ``[T, J, 4]`` float64, local wxyz quaternions
``joint_names``           ``[J]`` str
``parents``               ``[J]`` int64 (-1 for the root)
``offsets``               ``[J, 3]`` float64, metres
``rot_orders``            ``[J]`` str, matrix product order ("" = fixed)
``axes``                  ``[J, 4]`` float64
``limits``                ``[J, 3, 2]`` float64 radians, NaN where the joint has none
``skeleton_name``         str
``label``, ``actor``,     str ("" when unknown)
``source``
``meta``, ``skeleton_meta``  JSON text
========================  ==========================================================
"""
from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from physaug.errors import FormatError, ValidationError
from physaug.types import Motion, Skeleton

FORMAT = "physaug-motion"
VERSION = 1


def save_npz(motion: Motion, path: str | Path) -> None:
    """Write ``motion`` to ``path`` atomically."""
    from physaug.io.atomic import atomic_write

    sk = motion.skeleton
    lim = np.full((sk.n_joints, 3, 2), np.nan)
    for j, l in enumerate(sk.limits):
        if l is not None:
            lim[j, : len(l)] = l
    arrays = dict(
        format=np.array(FORMAT), version=np.array(VERSION), fps=np.array(motion.fps),
        root_pos=motion.root_pos, rotations=motion.rotations, joint_names=np.array(sk.joint_names),
        parents=np.array(sk.parents, dtype=np.int64), offsets=sk.offsets, rot_orders=np.array(sk.rot_orders),
        axes=sk.axes, limits=lim, skeleton_name=np.array(sk.name), label=np.array(motion.label or ""),
        actor=np.array(motion.actor or ""), source=np.array(motion.source or ""),
        meta=np.array(json.dumps(dict(motion.meta), default=str)),
        skeleton_meta=np.array(json.dumps(dict(sk.meta), default=str)),
    )

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)

    atomic_write(path, write)


def load_npz(path: str | Path) -> Motion:
    """Read a motion written by :func:`save_npz`."""
    path = Path(path)
    try:
        z = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise FormatError(path, "file not found") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        if "pickle" in str(e).lower():  # numpy takes any file that is neither zip nor .npy for a pickle
            raise FormatError(path, "not an npz file (not a zip archive of arrays)") from None
        raise FormatError(path, f"not a readable npz file ({e})") from None
    try:
        with z:
            if str(z.get("format", "")) != FORMAT:
                raise FormatError(path, f"not a physaug motion (format key {str(z.get('format', ''))!r})")
            rot_orders = tuple(str(s) for s in z["rot_orders"])
            lim = z["limits"]
            limits = tuple(None if np.all(np.isnan(lim[j])) else lim[j, : len(o)] for j, o in enumerate(rot_orders))
            sk = Skeleton(tuple(str(s) for s in z["joint_names"]), tuple(int(p) for p in z["parents"]),
                          z["offsets"], rot_orders, axes=z["axes"], limits=limits, name=str(z["skeleton_name"]),
                          meta=json.loads(str(z["skeleton_meta"])))
            return Motion(sk, float(z["fps"]), z["root_pos"], z["rotations"], label=str(z["label"]) or None,
                          actor=str(z["actor"]) or None, source=str(z["source"]) or str(path),
                          meta=json.loads(str(z["meta"])))
    except KeyError as e:
        raise FormatError(path, f"missing array {e}") from None
    except (ValidationError, ValueError, zipfile.BadZipFile, EOFError, OSError) as e:
        if isinstance(e, FormatError):
            raise
        raise FormatError(path, f"invalid contents: {e}") from None
