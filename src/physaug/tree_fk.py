"""Forward kinematics of a joint tree given as plain arrays (parents, offsets).

The one implementation under :func:`physaug.kinematics.fk.fk` and the
:class:`~physaug.types.Skeleton` / :class:`~physaug.types.Motion` methods that need
positions. Batched over leading axes: there is no Python loop over frames, only over joints.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

_CHUNK = 4096  # frames per block: keeps every temporary in cache


def _kernel():
    """The compiled kernel, or None (numba missing, or PHYSAUG_NO_NUMBA=1)."""
    import os

    if os.environ.get("PHYSAUG_NO_NUMBA"):
        return None
    try:
        from physaug._tree_fk_kernel import fk_kernel
    except ImportError:  # pragma: no cover - numba is a dependency
        return None
    return fk_kernel


def tree_fk(parents: Sequence[int], offsets: np.ndarray, rotations: np.ndarray, root_pos: np.ndarray | None = None,
            *, chunk: int = _CHUNK, backend: str = "auto") -> tuple[np.ndarray, np.ndarray]:
    """Global joint positions and rotations of a joint tree.

    Args:
        parents: ``[J]`` parent index per joint (``-1`` for the root), parents before children.
        offsets: ``[J, 3]`` joint positions in their parent's frame at rest (the root's: its rest position).
        rotations: ``[..., J, 4]`` local rotations (wxyz).
        root_pos: ``[..., 3]`` root positions in metres; default: the root's rest offset.

        backend: ``"auto"`` (compiled kernel when numba is there), ``"numba"`` or
            ``"numpy"`` (a loop over joints only, vectorised over frames).

    Returns:
        ``(positions [..., J, 3], global_rotations [..., J, 4])``.
    """
    rotations = np.asarray(rotations, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.float64)
    J = len(parents)
    if rotations.shape[-2:] != (J, 4):
        raise ValueError(f"fk: rotations shape {rotations.shape} does not end in ({J}, 4)")
    lead = rotations.shape[:-2]
    if root_pos is None:
        root_pos = np.broadcast_to(offsets[0], lead + (3,))
    root_pos = np.asarray(root_pos, dtype=np.float64)
    if root_pos.shape != lead + (3,):
        raise ValueError(f"fk: root_pos shape {root_pos.shape}, expected {lead + (3,)}")
    q = np.ascontiguousarray(rotations.reshape(-1, J, 4))
    rp = np.ascontiguousarray(root_pos.reshape(-1, 3))
    N = q.shape[0]
    kern = _kernel() if backend in ("auto", "numba") else None
    if backend == "numba" and kern is None:
        raise RuntimeError("fk: backend='numba' but numba is not available")
    if kern is not None:
        moving = np.ones(J, dtype=bool)  # every joint's rotation is applied, fixed joints too
        nonzero = np.linalg.norm(offsets, axis=-1) > 0
        pos_n = np.empty((N, J, 3))
        glob_n = np.empty((N, J, 4))
        kern(q, rp, np.asarray(parents, dtype=np.int64), np.ascontiguousarray(offsets),
             moving, nonzero, pos_n, glob_n)
        return pos_n.reshape(lead + (J, 3)), glob_n.reshape(lead + (J, 4))
    pos = np.empty((J, 3, N))
    glob = np.empty((J, 4, N))
    off2 = 2.0 * offsets
    off = offsets
    moving = [True] * J  # apply every rotation (a fixed joint's is the identity when read from a file)
    nonzero = np.linalg.norm(off, axis=-1) > 0
    for s in range(0, N, chunk):
        e = min(N, s + chunk)
        Q = np.ascontiguousarray(q[s:e].transpose(1, 2, 0))  # [J, 4, n]
        G = glob[:, :, s:e]
        P = pos[:, :, s:e]
        G[0] = Q[0]
        P[0] = rp[s:e].T
        for j in range(1, J):
            p = parents[j]
            w, x, y, z = G[p]
            if nonzero[j]:
                ox, oy, oz = off2[j]
                tx = y * oz - z * oy
                ty = z * ox - x * oz
                tz = x * oy - y * ox
                px, py, pz = P[p]
                P[j, 0] = px + off[j, 0] + w * tx + (y * tz - z * ty)
                P[j, 1] = py + off[j, 1] + w * ty + (z * tx - x * tz)
                P[j, 2] = pz + off[j, 2] + w * tz + (x * ty - y * tx)
            else:
                P[j] = P[p]
            if moving[j]:
                bw, bx, by, bz = Q[j]
                G[j, 0] = w * bw - x * bx - y * by - z * bz
                G[j, 1] = w * bx + x * bw + y * bz - z * by
                G[j, 2] = w * by - x * bz + y * bw + z * bx
                G[j, 3] = w * bz + x * by - y * bx + z * bw
            else:
                G[j] = G[p]
    positions = pos.transpose(2, 0, 1).reshape(lead + (J, 3))
    grot = glob.transpose(2, 0, 1).reshape(lead + (J, 4))
    return positions, grot
