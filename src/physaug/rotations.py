"""Batched rotation maths on numpy arrays (quaternions ``[..., 4]`` as ``wxyz``).

All functions broadcast over leading axes and never loop in Python over them.
Conventions: see :mod:`physaug.conventions`. Euler orders are in matrix product
order (``"zyx"`` = ``Rz @ Ry @ Rx``).
"""
from __future__ import annotations

import numpy as np

_AXES = {"x": 0, "y": 1, "z": 2}


def normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternions ``[..., 4]`` (a zero quaternion becomes identity)."""
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    out = np.where(n > 0, q / np.where(n > 0, n, 1.0), np.array([1.0, 0, 0, 0]))
    return out


def identity(shape: tuple[int, ...] = ()) -> np.ndarray:
    """Identity quaternions of shape ``[*shape, 4]``."""
    q = np.zeros(tuple(shape) + (4,))
    q[..., 0] = 1.0
    return q


def conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (= inverse for unit quaternions), ``[..., 4]``."""
    return np.asarray(q) * np.array([1.0, -1.0, -1.0, -1.0])


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``), ``[..., 4]``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def apply(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v [..., 3]`` by quaternions ``q [..., 4]``."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``[..., 3, 3]`` from unit quaternions ``[..., 4]``."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.stack(
        [
            1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
        ],
        axis=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


def from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternions ``[..., 4]`` (w >= 0) from rotation matrices ``[..., 3, 3]``.

    Uses the numerically stable branch choice (largest diagonal term)."""
    m = np.asarray(m, dtype=np.float64)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    cand = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=-1)
    k = np.argmax(cand, axis=-1)
    q = np.empty((m.shape[0], 4))
    i0 = k == 0
    s0 = np.sqrt(np.maximum(1.0 + tr[i0], 1e-300)) * 2
    q[i0] = np.stack([0.25 * s0, (m[i0, 2, 1] - m[i0, 1, 2]) / s0,
                      (m[i0, 0, 2] - m[i0, 2, 0]) / s0, (m[i0, 1, 0] - m[i0, 0, 1]) / s0], -1)
    i1 = k == 1
    s1 = np.sqrt(np.maximum(1.0 + m[i1, 0, 0] - m[i1, 1, 1] - m[i1, 2, 2], 1e-300)) * 2
    q[i1] = np.stack([(m[i1, 2, 1] - m[i1, 1, 2]) / s1, 0.25 * s1,
                      (m[i1, 0, 1] + m[i1, 1, 0]) / s1, (m[i1, 0, 2] + m[i1, 2, 0]) / s1], -1)
    i2 = k == 2
    s2 = np.sqrt(np.maximum(1.0 + m[i2, 1, 1] - m[i2, 0, 0] - m[i2, 2, 2], 1e-300)) * 2
    q[i2] = np.stack([(m[i2, 0, 2] - m[i2, 2, 0]) / s2, (m[i2, 0, 1] + m[i2, 1, 0]) / s2,
                      0.25 * s2, (m[i2, 1, 2] + m[i2, 2, 1]) / s2], -1)
    i3 = k == 3
    s3 = np.sqrt(np.maximum(1.0 + m[i3, 2, 2] - m[i3, 0, 0] - m[i3, 1, 1], 1e-300)) * 2
    q[i3] = np.stack([(m[i3, 1, 0] - m[i3, 0, 1]) / s3, (m[i3, 0, 2] + m[i3, 2, 0]) / s3,
                      (m[i3, 1, 2] + m[i3, 2, 1]) / s3, 0.25 * s3], -1)
    q = normalize(q)
    q = np.where(q[:, :1] < 0, -q, q)
    return q.reshape(shape + (4,))


def from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternions ``[..., 4]`` for rotations of ``angle [...]`` (rad) about unit ``axis [..., 3]``."""
    axis = np.asarray(axis, dtype=np.float64)
    angle = np.asarray(angle, dtype=np.float64)[..., None]
    return np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * axis], axis=-1)


def from_rotvec(r: np.ndarray) -> np.ndarray:
    """Quaternions ``[..., 4]`` from rotation vectors ``[..., 3]`` (axis * angle)."""
    r = np.asarray(r, dtype=np.float64)
    ang = np.linalg.norm(r, axis=-1, keepdims=True)
    half = 0.5 * ang
    # sin(half)/ang, with its limit 0.5 at 0
    k = np.where(ang > 1e-12, np.sin(half) / np.where(ang > 1e-12, ang, 1.0), 0.5 - ang**2 / 48.0)
    return np.concatenate([np.cos(half), k * r], axis=-1)


def to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vectors ``[..., 3]`` (angle in [0, pi]) from unit quaternions ``[..., 4]``."""
    q = np.asarray(q, dtype=np.float64)
    q = np.where(q[..., :1] < 0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    ang = 2.0 * np.arctan2(s, q[..., :1])
    k = np.where(s > 1e-12, ang / np.where(s > 1e-12, s, 1.0), 2.0)
    return k * q[..., 1:]


def _axis_quat(axis: str, angle: np.ndarray) -> np.ndarray:
    a = np.asarray(angle, dtype=np.float64)
    q = np.zeros(a.shape + (4,))
    q[..., 0] = np.cos(a / 2)
    q[..., 1 + _AXES[axis]] = np.sin(a / 2)
    return q


def from_euler(angles: np.ndarray, order: str) -> np.ndarray:
    """Quaternions ``[..., 4]`` from Euler angles ``[..., k]`` (rad).

    ``order`` has ``k`` letters in matrix product order: ``"zyx"`` gives
    ``Rz(a[...,0]) @ Ry(a[...,1]) @ Rx(a[...,2])``. Any subset of axes works
    (``"x"``, ``"zx"``); an empty order gives identity.
    """
    angles = np.asarray(angles, dtype=np.float64)
    if angles.shape[-1] != len(order):
        raise ValueError(f"from_euler: {angles.shape[-1]} angles for order {order!r}")
    q = identity(angles.shape[:-1])
    for i, ax in enumerate(order.lower()):
        q = mul(q, _axis_quat(ax, angles[..., i]))
    return q


def to_euler(q: np.ndarray, order: str) -> np.ndarray:
    """Euler angles ``[..., 3]`` (rad) in matrix product ``order`` (3 distinct axes).

    Inverse of :func:`from_euler` for ``len(order) == 3``: the middle angle is
    in ``[-pi/2, pi/2]``. At gimbal lock the third angle is set to 0.
    """
    order = order.lower()
    if len(order) != 3 or len(set(order)) != 3:
        raise ValueError(f"to_euler needs three distinct axes, got {order!r}")
    i, j, k = (_AXES[c] for c in order)
    m = to_matrix(q)
    # R = R_i(a) R_j(b) R_k(c). Parity of the permutation (i, j, k).
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    sb = np.clip(sign * m[..., i, k], -1.0, 1.0)
    b = np.arcsin(sb)
    cb = np.sqrt(np.maximum(1.0 - sb * sb, 0.0))
    lock = cb < 1e-7  # near gimbal lock a and c are ill-conditioned: take c = 0 (error < 1e-7 rad)
    a = np.arctan2(-sign * m[..., j, k], m[..., k, k])
    c = np.arctan2(-sign * m[..., i, j], m[..., i, i])
    # gimbal lock: choose c = 0, a from the remaining block
    a_lock = np.arctan2(sign * m[..., k, j], m[..., j, j])
    a = np.where(lock, a_lock, a)
    c = np.where(lock, 0.0, c)
    return np.stack([a, b, c], axis=-1)


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Geodesic angle (rad) between unit quaternions ``[..., 4]``, in [0, pi]."""
    d = np.abs(np.sum(np.asarray(a) * np.asarray(b), axis=-1))
    return 2.0 * np.arccos(np.clip(d, -1.0, 1.0))


def slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation between unit quaternions ``a, b [..., 4]`` at ``t [...]``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    d = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(d < 0, -b, b)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    st = np.sin(theta)
    small = st < 1e-9
    safe = np.where(small, 1.0, st)
    wa = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    wb = np.where(small, t, np.sin(t * theta) / safe)
    return normalize(wa * a + wb * b)


def between_vectors(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Smallest rotation ``[..., 4]`` taking direction ``u [..., 3]`` onto ``v [..., 3]``.

    Anti-parallel vectors get a half turn about an axis perpendicular to ``u``;
    zero vectors give identity."""
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    nu = np.linalg.norm(u, axis=-1, keepdims=True)
    nv = np.linalg.norm(v, axis=-1, keepdims=True)
    ok = (nu > 1e-12) & (nv > 1e-12)
    u = u / np.where(ok, nu, 1.0)
    v = v / np.where(ok, nv, 1.0)
    d = np.sum(u * v, axis=-1, keepdims=True)
    c = np.cross(u, v)
    q = np.concatenate([1.0 + d, c], axis=-1)
    anti = (d[..., 0] < -1.0 + 1e-12)
    if np.any(anti):
        # any axis perpendicular to u
        alt = np.where(np.abs(u[..., :1]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
        perp = np.cross(u, alt)
        perp /= np.linalg.norm(perp, axis=-1, keepdims=True)
        q = np.where(anti[..., None], np.concatenate([np.zeros_like(d), perp], -1), q)
    q = normalize(q)
    return np.where(ok, q, identity(q.shape[:-1]))


def heading_angle(q: np.ndarray, forward: int = 2, up: int = 1) -> np.ndarray:
    """Heading (rad, about the up axis) of the ``forward`` axis after rotation ``q [..., 4]``."""
    f = np.zeros(3)
    f[forward] = 1.0
    d = apply(q, np.broadcast_to(f, np.shape(q)[:-1] + (3,)))
    # angle about Y of the projected forward vector, measured from +Z towards +X
    return np.arctan2(d[..., 0], d[..., 2])
