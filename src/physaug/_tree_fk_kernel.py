"""Compiled FK kernel (numba). Imported lazily by :func:`physaug.tree_fk.tree_fk`.

The loop over frames runs in machine code; it computes exactly what the numpy
path computes (tested against the slow 4x4-matrix reference)."""
from __future__ import annotations

import numba


@numba.njit(cache=True, fastmath=False, nogil=True)
def fk_kernel(q, rp, parents, off, moving, nonzero, pos, glob):  # pragma: no cover - compiled
    N, J = q.shape[0], q.shape[1]
    for n in range(N):
        glob[n, 0, 0] = q[n, 0, 0]
        glob[n, 0, 1] = q[n, 0, 1]
        glob[n, 0, 2] = q[n, 0, 2]
        glob[n, 0, 3] = q[n, 0, 3]
        pos[n, 0, 0] = rp[n, 0]
        pos[n, 0, 1] = rp[n, 1]
        pos[n, 0, 2] = rp[n, 2]
        for j in range(1, J):
            p = parents[j]
            w = glob[n, p, 0]
            x = glob[n, p, 1]
            y = glob[n, p, 2]
            z = glob[n, p, 3]
            if nonzero[j]:
                ox = off[j, 0]
                oy = off[j, 1]
                oz = off[j, 2]
                tx = 2.0 * (y * oz - z * oy)
                ty = 2.0 * (z * ox - x * oz)
                tz = 2.0 * (x * oy - y * ox)
                pos[n, j, 0] = pos[n, p, 0] + ox + w * tx + (y * tz - z * ty)
                pos[n, j, 1] = pos[n, p, 1] + oy + w * ty + (z * tx - x * tz)
                pos[n, j, 2] = pos[n, p, 2] + oz + w * tz + (x * ty - y * tx)
            else:
                pos[n, j, 0] = pos[n, p, 0]
                pos[n, j, 1] = pos[n, p, 1]
                pos[n, j, 2] = pos[n, p, 2]
            if moving[j]:
                bw = q[n, j, 0]
                bx = q[n, j, 1]
                by = q[n, j, 2]
                bz = q[n, j, 3]
                glob[n, j, 0] = w * bw - x * bx - y * by - z * bz
                glob[n, j, 1] = w * bx + x * bw + y * bz - z * by
                glob[n, j, 2] = w * by - x * bz + y * bw + z * bx
                glob[n, j, 3] = w * bz + x * by - y * bx + z * bw
            else:
                glob[n, j, 0] = w
                glob[n, j, 1] = x
                glob[n, j, 2] = y
                glob[n, j, 3] = z
