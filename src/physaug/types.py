"""The two types everything shares: :class:`Skeleton` and :class:`Motion`.

Both are frozen dataclasses whose arrays are read-only copies; both validate
on construction and raise :class:`~physaug.errors.ValidationError` saying what
is wrong. Conventions (units, axes, quaternion order): :mod:`physaug.conventions`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import numpy as np

from physaug import rotations as R
from physaug.errors import ValidationError
from physaug.tree_fk import tree_fk

_EMPTY: Mapping[str, Any] = MappingProxyType({})


def _readonly(a: Any, dtype=np.float64) -> np.ndarray:
    arr = np.array(a, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


def _freeze(m: Mapping[str, Any] | None) -> Mapping[str, Any]:
    return MappingProxyType(dict(m or {}))


def _rebuild(cls, kwargs: dict[str, Any]):
    return cls(**kwargs)


def _reduce(obj):
    """Pickle support for the frozen types (their read-only ``meta`` mapping cannot be pickled):
    rebuild through the constructor, so an unpickled object is validated and frozen again."""
    kw = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    kw["meta"] = dict(obj.meta)
    return _rebuild, (type(obj), kw)


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A kinematic tree in its rest pose.

    Attributes:
        joint_names: ``[J]`` unique names; joint 0 is the root.
        parents: ``[J]`` parent index per joint, ``-1`` for the root; every
            parent comes before its children.
        offsets: ``[J, 3]`` metres: joint position in its parent's frame at rest
            (for the root, its rest position in the world).
        rot_orders: ``[J]`` the joint's rotational degrees of freedom, as Euler
            axes in matrix product order (``"zyx"`` = ``Rz Ry Rx``; ``"x"`` a
            hinge; ``""`` a fixed joint such as an end site).
        axes: ``[J, 4]`` quaternion of the frame the degrees of freedom are
            expressed in (ASF ``axis``; identity for BVH). The local rotation is
            ``axes[j] * euler(rot_orders[j]) * conj(axes[j])``.
        limits: ``[J]`` ``None`` or a ``[len(rot_orders[j]), 2]`` array of
            (min, max) radians, in ``rot_orders`` order, where the file gives them.
        name: a label for the skeleton (e.g. the ASF ``:name`` or actor).
        meta: format details kept for faithful writing (read-only mapping).
    """

    joint_names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray
    rot_orders: tuple[str, ...]
    axes: np.ndarray | None = None
    limits: tuple[np.ndarray | None, ...] | None = None
    name: str = "skeleton"
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.joint_names)
        J = len(names)
        if J == 0:
            raise ValidationError("Skeleton: no joints")
        if len(set(names)) != J:
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ValidationError(f"Skeleton {self.name!r}: duplicate joint names {dup}")
        parents = tuple(int(p) for p in self.parents)
        if len(parents) != J:
            raise ValidationError(f"Skeleton {self.name!r}: {len(parents)} parents for {J} joints")
        if parents[0] != -1:
            raise ValidationError(f"Skeleton {self.name!r}: joint 0 ({names[0]}) must be the root (parent -1)")
        for j, p in enumerate(parents[1:], start=1):
            if not (0 <= p < j):
                raise ValidationError(
                    f"Skeleton {self.name!r}: joint {names[j]!r} has parent index {p}; "
                    "parents must precede children (no cycles, one root)")
        offsets = _readonly(self.offsets)
        if offsets.shape != (J, 3):
            raise ValidationError(f"Skeleton {self.name!r}: offsets shape {offsets.shape}, expected ({J}, 3)")
        if not np.all(np.isfinite(offsets)):
            bad = names[int(np.argwhere(~np.isfinite(offsets))[0, 0])]
            raise ValidationError(f"Skeleton {self.name!r}: non-finite offset at joint {bad!r}")
        orders = tuple(str(o).lower() for o in self.rot_orders)
        if len(orders) != J:
            raise ValidationError(f"Skeleton {self.name!r}: {len(orders)} rotation orders for {J} joints")
        for n, o in zip(names, orders):
            if any(c not in "xyz" for c in o) or len(set(o)) != len(o):
                raise ValidationError(f"Skeleton {self.name!r}: joint {n!r} has bad rotation order {o!r}")
        axes = R.identity((J,)) if self.axes is None else np.asarray(self.axes, dtype=np.float64)
        if axes.shape != (J, 4):
            raise ValidationError(f"Skeleton {self.name!r}: axes shape {axes.shape}, expected ({J}, 4)")
        if not np.all(np.isfinite(axes)) or np.any(np.abs(np.linalg.norm(axes, axis=-1) - 1) > 1e-6):
            raise ValidationError(f"Skeleton {self.name!r}: axes must be finite unit quaternions")
        limits: list[np.ndarray | None] = []
        src_limits = self.limits if self.limits is not None else (None,) * J
        if len(src_limits) != J:
            raise ValidationError(f"Skeleton {self.name!r}: {len(src_limits)} limit entries for {J} joints")
        for n, o, lim in zip(names, orders, src_limits):
            if lim is None:
                limits.append(None)
                continue
            arr = _readonly(lim)
            if arr.shape != (len(o), 2) or np.any(arr[:, 0] > arr[:, 1]):
                raise ValidationError(f"Skeleton {self.name!r}: joint {n!r} limits {arr.tolist()} do not fit dofs {o!r}")
            limits.append(arr)
        object.__setattr__(self, "joint_names", names)
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "rot_orders", orders)
        object.__setattr__(self, "axes", _readonly(R.normalize(axes)))
        object.__setattr__(self, "limits", tuple(limits))
        object.__setattr__(self, "meta", _freeze(self.meta))

    __reduce__ = _reduce

    # -- queries -----------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def index(self, name: str) -> int:
        """Index of joint ``name``; raises ``KeyError`` naming the skeleton's joints."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"joint {name!r} not in skeleton {self.name!r} "
                           f"(joints: {', '.join(self.joint_names)})") from None

    def children(self, j: int) -> list[int]:
        return [c for c, p in enumerate(self.parents) if p == j]

    @property
    def end_sites(self) -> tuple[int, ...]:
        """Joints with no degrees of freedom and no children (BVH End Sites, ASF bone tips)."""
        has_child = set(self.parents)
        return tuple(j for j in range(1, self.n_joints) if not self.rot_orders[j] and j not in has_child)

    def bone_lengths(self) -> np.ndarray:
        """``[J]`` rest distance of each joint to its parent (0 for the root)."""
        L = np.linalg.norm(self.offsets, axis=-1)
        L[0] = 0.0
        return L

    def chain(self, tip: str | int, base: str | int | None = None) -> list[int]:
        """Joint indices from ``base`` (default: root) down to ``tip``, inclusive."""
        t = self.index(tip) if isinstance(tip, str) else int(tip)
        b = None if base is None else (self.index(base) if isinstance(base, str) else int(base))
        out = [t]
        while out[-1] != b and self.parents[out[-1]] != -1:
            out.append(self.parents[out[-1]])
        if b is not None and out[-1] != b:
            raise KeyError(f"{self.joint_names[b]!r} is not an ancestor of {self.joint_names[t]!r}")
        return out[::-1]

    def rest_height(self) -> float:
        """Vertical extent (m) of the rest pose."""
        p = tree_fk(self.parents, self.offsets, R.identity((self.n_joints,)))[0]
        return float(p[:, 1].max() - p[:, 1].min())

    def replace(self, **changes: Any) -> "Skeleton":
        return dataclasses.replace(self, **changes)

    def allclose(self, other: "Skeleton", atol: float = 1e-9) -> bool:
        """Same names, parents, orders and (within ``atol``) offsets and axes."""
        return (
            self.joint_names == other.joint_names
            and self.parents == other.parents
            and self.rot_orders == other.rot_orders
            and np.allclose(self.offsets, other.offsets, atol=atol)
            and np.all(R.angle_between(self.axes, other.axes) < max(atol, 1e-7))
        )

    def __repr__(self) -> str:
        return f"Skeleton({self.name!r}, {self.n_joints} joints)"


@dataclass(frozen=True, eq=False)
class Motion:
    """A motion clip on a skeleton.

    Attributes:
        skeleton: the :class:`Skeleton`.
        fps: frames per second (> 0).
        root_pos: ``[T, 3]`` metres, root joint position in the world.
        rotations: ``[T, J, 4]`` local joint rotations (wxyz, unit norm) relative
            to the rest pose; see :mod:`physaug.conventions`.
        label: action class, if known (e.g. ``"kickLFront1Reps"``).
        actor: actor or subject id, if known.
        source: path of the file it came from, if any.
        meta: extra read-only information (format details, provenance).
    """

    skeleton: Skeleton
    fps: float
    root_pos: np.ndarray
    rotations: np.ndarray
    label: str | None = None
    actor: str | None = None
    source: str | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        sk = self.skeleton
        if not isinstance(sk, Skeleton):
            raise ValidationError(f"Motion: skeleton must be a Skeleton, got {type(sk).__name__}")
        where = f"Motion {self.source or ''}".rstrip()
        fps = float(self.fps)
        if not np.isfinite(fps) or fps <= 0:
            raise ValidationError(f"{where}: fps must be positive, got {self.fps}")
        root = np.asarray(self.root_pos, dtype=np.float64)
        rot = np.asarray(self.rotations, dtype=np.float64)
        if root.ndim != 2 or root.shape[1] != 3 or root.shape[0] < 1:
            raise ValidationError(f"{where}: root_pos shape {root.shape}, expected (T>=1, 3)")
        T = root.shape[0]
        if rot.shape != (T, sk.n_joints, 4):
            raise ValidationError(f"{where}: rotations shape {rot.shape}, expected ({T}, {sk.n_joints}, 4)")
        for nm, a in (("root_pos", root), ("rotations", rot)):
            if not np.all(np.isfinite(a)):
                t = int(np.argwhere(~np.isfinite(a))[0, 0])
                raise ValidationError(f"{where}: non-finite {nm} at frame {t}")
        norms = np.linalg.norm(rot, axis=-1)
        if np.any(np.abs(norms - 1.0) > 1e-4):
            t, j = np.argwhere(np.abs(norms - 1.0) > 1e-4)[0]
            raise ValidationError(f"{where}: rotation of joint {sk.joint_names[j]!r} at frame {t} "
                                  f"is not a unit quaternion (norm {norms[t, j]:.6g})")
        object.__setattr__(self, "fps", fps)
        object.__setattr__(self, "root_pos", _readonly(root))
        if np.any(np.abs(norms - 1.0) > 1e-12):
            rot = rot / norms[..., None]
        object.__setattr__(self, "rotations", _readonly(rot))
        object.__setattr__(self, "meta", _freeze(self.meta))

    __reduce__ = _reduce

    @property
    def n_frames(self) -> int:
        return int(self.root_pos.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.n_frames - 1) / self.fps

    def replace(self, **changes: Any) -> "Motion":
        return dataclasses.replace(self, **changes)

    def slice(self, start: int = 0, stop: int | None = None, step: int = 1) -> "Motion":
        """Frames ``start:stop:step`` as a new Motion (fps divided by ``step``)."""
        sl = slice(start, stop, step)
        return self.replace(root_pos=self.root_pos[sl], rotations=self.rotations[sl], fps=self.fps / step)

    def positions(self) -> np.ndarray:
        """``[T, J, 3]`` global joint positions (metres)."""
        return tree_fk(self.skeleton.parents, self.skeleton.offsets, self.rotations, self.root_pos)[0]

    def allclose(self, other: "Motion", atol: float = 1e-9) -> bool:
        """Same skeleton and frames; rotations compared up to quaternion sign."""
        if self.n_frames != other.n_frames or not self.skeleton.allclose(other.skeleton, atol):
            return False
        return bool(np.allclose(self.root_pos, other.root_pos, atol=atol)
                    and np.all(R.angle_between(self.rotations, other.rotations) < max(atol, 1e-7))
                    and abs(self.fps - other.fps) < 1e-9)

    def __repr__(self) -> str:
        return (f"Motion({self.n_frames} frames @ {self.fps:g} fps, {self.skeleton.n_joints} joints, "
                f"label={self.label!r}, source={self.source!r})")


def make_skeleton(names: Sequence[str], parents: Sequence[int], offsets: Any, rot_orders: Sequence[str] | None = None,
                  **kw: Any) -> Skeleton:
    """Convenience constructor: ``rot_orders`` defaults to ``"zyx"`` everywhere."""
    if rot_orders is None:
        rot_orders = ["zyx"] * len(names)
    return Skeleton(tuple(names), tuple(parents), np.asarray(offsets, dtype=float), tuple(rot_orders), **kw)
