"""FABRIK inverse kinematics (Aristidou & Lasenby 2011), batched, and the way
back from solved joint positions to joint rotations.

Two steps, both vectorised over any number of frames (``N`` = clips x frames):

1. :func:`fabrik` moves the *pivots* of a chain (chain root first, effector
   last) so that the effector reaches a target while every segment keeps its
   length. Before iterating, the source chain is turned rigidly about its root
   by the smallest rotation that points it at the target: this carries the
   chain's bending plane along, and FABRIK (whose every move is along the line
   through a point and its neighbour) then bends and stretches the chain inside
   that plane, so knees and elbows keep the side they bend to. A final turn
   about the root-target axis puts the most bent pivot back on the side it
   started on (a safety net for chains of three or more segments, which are not
   planar); that turn is an isometry fixing root and target.
2. :func:`pivots_to_rotations` turns the solved pivot positions into local
   joint rotations: each pivot joint gets the *smallest swing* that points its
   segment at its new position, applied on top of the rotation its parent's
   change already carries to it (so its twist about the segment, and its
   rotation relative to its parent apart from that swing, are kept). Joints
   between two pivots keep their local rotations (the sub-chain is carried
   rigidly), as do all joints outside the chain. Bone lengths are therefore
   exact by construction (forward kinematics only rotates fixed offsets).

Unreachable targets (further from the root than the summed segment lengths):
the chain is stretched straight towards the target, the usual FABRIK rule;
:func:`fabrik` reports which frames were unreachable.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from physaug import rotations as R
from physaug.types import Skeleton

_EPS = 1e-12


def _norm(v: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("...i,...i->...", v, v))


@dataclass
class FabrikResult:
    """What :func:`fabrik` returns.

    Attributes:
        positions: ``[N, K, 3]`` solved pivot positions (chain root unchanged).
        error: ``[N]`` metres from the effector to its target.
        reachable: ``[N]`` whether the target lay within the chain's reach.
        iterations: ``[N]`` FABRIK iterations each frame took (0: already there).
    """

    positions: np.ndarray
    error: np.ndarray
    reachable: np.ndarray
    iterations: np.ndarray


def chain_reach(lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(inner, outer)`` reach ``[N]`` of chains with segment ``lengths [N, K-1]``:
    the target distances from the root the chain can meet exactly."""
    lengths = np.asarray(lengths, dtype=np.float64)
    outer = lengths.sum(-1)
    inner = np.maximum(0.0, 2.0 * lengths.max(-1) - outer)
    return inner, outer


def fabrik(positions: np.ndarray, target: np.ndarray, *, lengths: np.ndarray | None = None,
           max_iter: int = 64, tol: float = 1e-6, keep_plane: bool = True) -> FabrikResult:
    """Solve the chain ``positions [..., K, 3]`` (root first, effector last) for ``target [..., 3]``.

    Args:
        positions: the source pose of the pivots; also FABRIK's starting point.
        target: where the effector should go.
        lengths: ``[..., K-1]`` segment lengths (default: those of ``positions``).
        max_iter: most forward+backward sweeps per frame.
        tol: a frame stops iterating once its effector is within ``tol`` metres.
        keep_plane: start from the source chain turned rigidly towards the
            target and restore the bending side at the end (see the module doc).

    Returns:
        a :class:`FabrikResult` with arrays shaped like the inputs' leading axes.
    """
    positions = np.asarray(positions, dtype=np.float64)
    lead = positions.shape[:-2]
    K = positions.shape[-2]
    if K < 2 or positions.shape[-1] != 3:
        raise ValueError(f"fabrik: positions shape {positions.shape} must end in (K>=2, 3)")
    P = positions.reshape(-1, K, 3).copy()
    N = P.shape[0]
    t = np.broadcast_to(np.asarray(target, dtype=np.float64), lead + (3,)).reshape(N, 3)
    if lengths is None:
        L = _norm(np.diff(P, axis=1))
    else:
        L = np.broadcast_to(np.asarray(lengths, dtype=np.float64), lead + (K - 1,)).reshape(N, K - 1).copy()
    root = P[:, 0].copy()
    inner, outer = chain_reach(L)
    rt = t - root
    dist = _norm(rt)
    reachable = (dist <= outer) & (dist >= inner)
    iters = np.zeros(N, dtype=np.int64)
    err0 = _norm(P[:, -1] - t)
    todo = err0 > tol

    if keep_plane and K >= 3 and np.any(todo):
        idx = np.nonzero(todo)[0]
        swing = R.between_vectors(P[idx, -1] - root[idx], rt[idx])
        P[idx] = root[idx, None] + R.apply(swing[:, None], P[idx] - root[idx, None])
    init = P.copy() if keep_plane and K >= 3 else None

    # beyond reach: stretched straight towards the target (the FABRIK rule). Targets inside the
    # inner reach (closer than the longest segment minus the rest) are iterated: FABRIK then
    # converges to the nearest pose it can take.
    far = todo & (dist > outer)
    if np.any(far):
        idx = np.nonzero(far)[0]
        u = rt[idx] / np.maximum(dist[idx], _EPS)[:, None]
        cum = np.concatenate([np.zeros((idx.size, 1)), np.cumsum(L[idx], axis=1)], axis=1)
        P[idx] = root[idx, None] + u[:, None] * cum[:, :, None]
    active = todo & ~far
    idx = np.nonzero(active)[0]
    if idx.size:
        # the frames still iterating, laid out [K, 3, n] so every update is on contiguous rows;
        # finished frames are dropped whenever a quarter of them is done
        X = np.ascontiguousarray(P[idx].transpose(1, 2, 0))
        Lr = np.ascontiguousarray(L[idx].T)  # [K-1, n]
        tt = np.ascontiguousarray(t[idx].T)  # [3, n]
        r0 = np.ascontiguousarray(root[idx].T)
        alive = np.ones(idx.size, dtype=bool)
        for it in range(max_iter):
            # backward: effector to target, then each pivot towards its neighbour
            X[K - 1] = tt
            for k in range(K - 2, -1, -1):
                d = X[k] - X[k + 1]
                s_ = Lr[k] / np.maximum(np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), _EPS)
                np.multiply(d, s_, out=d)
                np.add(X[k + 1], d, out=X[k])
            # forward: root back to its place, each pivot towards the next
            X[0] = r0
            for k in range(K - 1):
                d = X[k + 1] - X[k]
                s_ = Lr[k] / np.maximum(np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), _EPS)
                np.multiply(d, s_, out=d)
                np.add(X[k], d, out=X[k + 1])
            iters[idx[alive]] += 1
            d = X[K - 1] - tt
            going = alive & ((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) > tol * tol)
            done = alive & ~going
            if done.any():  # written back the moment they converge: a frame's result never
                P[idx[done]] = X[:, :, done].transpose(2, 0, 1)  # depends on the others in its batch
            alive = going
            if it == max_iter - 1:
                P[idx[alive]] = X[:, :, alive].transpose(2, 0, 1)
                break
            n_alive = int(alive.sum())
            if n_alive == 0:
                break
            if n_alive <= 0.75 * alive.size:
                idx, X, Lr, tt, r0 = (idx[alive], np.ascontiguousarray(X[:, :, alive]), Lr[:, alive],
                                      tt[:, alive], r0[:, alive])
                alive = np.ones(idx.size, dtype=bool)

    if init is not None:
        _restore_bend_side(P, init, root, todo & reachable)
    err = _norm(P[:, -1] - t)
    return FabrikResult(P.reshape(lead + (K, 3)), err.reshape(lead), reachable.reshape(lead), iters.reshape(lead))


def _restore_bend_side(P: np.ndarray, init: np.ndarray, root: np.ndarray, mask: np.ndarray) -> None:
    """Turn pivots 1.. about the root-effector axis so the most bent pivot lies on its initial side."""
    idx = np.nonzero(mask)[0]
    if idx.size == 0:
        return
    X = P[idx]
    I0 = init[idx]
    r = root[idx]
    axis = X[:, -1] - r
    axis = axis / np.maximum(_norm(axis), _EPS)[:, None]

    def perp(Y):
        v = Y[:, 1:-1] - r[:, None]
        return v - np.einsum("nki,ni->nk", v, axis)[:, :, None] * axis[:, None]

    p_init = perp(I0)
    k = np.argmax(_norm(p_init), axis=1)
    ar = np.arange(idx.size)
    a = p_init[ar, k]
    b = perp(X)[ar, k]
    na, nb = _norm(a), _norm(b)
    ok = (na > 1e-9) & (nb > 1e-9)
    # signed angle from b to a about axis
    ang = np.arctan2(np.einsum("ni,ni->n", np.cross(b, a), axis), np.einsum("ni,ni->n", a, b))
    ang = np.where(ok, ang, 0.0)
    turn = np.abs(ang) > 1e-12
    if not np.any(turn):
        return
    q = R.from_axis_angle(axis[turn], ang[turn])
    Y = X[turn]
    Y[:, 1:] = r[turn, None] + R.apply(q[:, None], Y[:, 1:] - r[turn, None])
    X[turn] = Y
    P[idx] = X


def chain_indices(skeleton: Skeleton, pivots: Sequence[str | int]) -> tuple[list[int], list[int]]:
    """``(chain, pivot_idx)``: the joints from the first pivot down to the last,
    and the pivots' joint indices; checks that the pivots lie on that path in order."""
    piv = [skeleton.index(p) if isinstance(p, str) else int(p) for p in pivots]
    if len(piv) < 2:
        raise ValueError("an IK chain needs at least two pivots (chain root and effector)")
    chain = skeleton.chain(piv[-1], piv[0])
    pos = [chain.index(p) if p in chain else -1 for p in piv]
    if any(p < 0 for p in pos) or any(b <= a for a, b in zip(pos, pos[1:])):
        names = [skeleton.joint_names[p] for p in piv]
        raise ValueError(f"pivots {names} are not in order on the path from {names[0]!r} to {names[-1]!r} "
                         f"({[skeleton.joint_names[c] for c in chain]})")
    return chain, piv


def pivots_to_rotations(skeleton: Skeleton, rotations: np.ndarray, positions: np.ndarray, global_rot: np.ndarray,
                        pivots: Sequence[int], new_pivot_pos: np.ndarray) -> np.ndarray:
    """New local rotations ``[N, J, 4]`` that put the pivots at ``new_pivot_pos [N, K, 3]``.

    Args:
        rotations: ``[N, J, 4]`` source local rotations.
        positions, global_rot: their forward kinematics (``[N, J, 3]``, ``[N, J, 4]``).
        pivots: ``K`` joint indices, chain root first, effector last
            (see :func:`chain_indices`).
        new_pivot_pos: solved positions; segment lengths must match the source's.

    Only the local rotations of pivots ``0 .. K-2`` change (see :func:`pivot_swings`).
    """
    piv = list(pivots)
    par = [skeleton.parents[a] for a in piv[:-1]]
    out = np.array(rotations, dtype=np.float64, copy=True)
    out[:, piv[:-1]] = pivot_swings(positions[:, piv], global_rot[:, piv[:-1]], global_rot[:, par], new_pivot_pos)
    return out


def _frame_map(u0: np.ndarray, n0: np.ndarray, u1: np.ndarray, n1: np.ndarray) -> np.ndarray:
    """Rotations ``[..., 4]`` taking the orthonormal pair ``(u0, n0)`` onto ``(u1, n1)``."""
    A = np.stack([u0, n0, np.cross(u0, n0)], axis=-1)
    B = np.stack([u1, n1, np.cross(u1, n1)], axis=-1)
    return R.from_matrix(B @ np.swapaxes(A, -1, -2))


def _plane_normal(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(u, n, ok)``: unit ``b - a``, unit normal of the plane ``a b c`` (perpendicular to ``u``) and
    whether the three points are far enough from collinear to define it."""
    u = b - a
    u = u / np.maximum(_norm(u), _EPS)[..., None]
    w = np.cross(u, c - b)
    nw = _norm(w)
    ok = nw > 1e-6 * np.maximum(_norm(c - b), _EPS)
    return u, w / np.maximum(nw, _EPS)[..., None], ok


def pivot_swings(src_pivot_pos: np.ndarray, g_pivot: np.ndarray, g_parent: np.ndarray,
                 new_pivot_pos: np.ndarray, rule: str = "swing") -> np.ndarray:
    """The new local rotations ``[..., K-1, 4]`` of pivots ``0 .. K-2``.

    Args:
        src_pivot_pos: ``[..., K, 3]`` source pivot positions.
        g_pivot: ``[..., K-1, 4]`` source global rotations of those pivots.
        g_parent: ``[..., K-1, 4]`` source global rotations of their parents.
        new_pivot_pos: ``[..., K, 3]`` solved pivot positions.

    Pivot ``k`` gets ``S_k``, the smallest rotation from where its parent's
    change carries segment ``k`` to where it must point: with the world-space
    change ``D_k = S_k D_{k-1}`` (``D_{-1} = 1``) of segment ``k`` and every
    joint on it, the new local rotation is
    ``conj(D_{k-1} G_parent) * D_k G_pivot``. Joints between pivots keep their
    local rotations, so they ride along with ``D_k``.

    ``rule="plane"`` changes only the chain root's rotation: instead of the
    smallest swing it is the rotation that takes both its segment and the
    bending plane (of pivots 0, 1, 2) onto their new places, so the next pivot
    bends about the same axis of its parent as before (a hinge knee stays a
    hinge for a two-segment chain). Frames whose chain is straight fall back
    to the swing.
    """
    if rule not in ("swing", "plane"):
        raise ValueError(f"pivot_swings: rule must be 'swing' or 'plane', got {rule!r}")
    lead = np.broadcast_shapes(src_pivot_pos.shape[:-2], new_pivot_pos.shape[:-2], g_pivot.shape[:-2],
                               g_parent.shape[:-2])
    K = src_pivot_pos.shape[-2]
    D = R.identity(lead)
    out = np.empty(lead + (K - 1, 4))
    for k in range(K - 1):
        v_cand = R.apply(D, src_pivot_pos[..., k + 1, :] - src_pivot_pos[..., k, :])
        v_new = new_pivot_pos[..., k + 1, :] - new_pivot_pos[..., k, :]
        S = R.between_vectors(v_cand, v_new)
        if k == 0 and rule == "plane" and K >= 3:
            u0, n0, ok0 = _plane_normal(src_pivot_pos[..., 0, :], src_pivot_pos[..., 1, :], src_pivot_pos[..., 2, :])
            u1, n1, ok1 = _plane_normal(new_pivot_pos[..., 0, :], new_pivot_pos[..., 1, :], new_pivot_pos[..., 2, :])
            M = _frame_map(np.broadcast_to(u0, u1.shape), np.broadcast_to(n0, n1.shape), u1, n1)
            S = np.where((ok0 & ok1)[..., None], M, S)
        g_par_new = R.mul(D, g_parent[..., k, :])  # the parent rode along with the previous segment
        D = R.mul(S, D)
        out[..., k, :] = R.normalize(R.mul(R.conj(g_par_new), R.mul(D, g_pivot[..., k, :])))
    return out


def ik_skeleton(skeleton: Skeleton, pivots: Sequence[int]) -> Skeleton:
    """The skeleton with three rotational dofs (``"zyx"``) on every pivot but the
    effector that had fewer (a hinge knee becomes a ball joint), so that files
    written from IK results keep their rotations exactly. Limits of such joints
    are dropped (they were stated for the old dofs)."""
    orders = list(skeleton.rot_orders)
    limits = list(skeleton.limits)
    changed = False
    for j in list(pivots)[:-1]:
        if len(orders[j]) < 3:
            orders[j] = "zyx"
            limits[j] = None
            changed = True
    if not changed:
        return skeleton
    meta = dict(skeleton.meta)
    meta["ik_full_dofs"] = [skeleton.joint_names[j] for j in list(pivots)[:-1] if len(skeleton.rot_orders[j]) < 3]
    return skeleton.replace(rot_orders=tuple(orders), limits=tuple(limits), meta=meta)
