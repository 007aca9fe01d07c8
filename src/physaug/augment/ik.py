"""IK augmentation (Maeda & Ukita, MotionAug, CVPR 2022, Sec. 3.1).

A person states, per action class, where one joint (the *effector*) may go at
the class's key moment: a *target region* in a body-fixed frame. Each new
motion draws a key target ``p_key`` uniformly over the region's volume and
bends the source towards it, fading the displacement in and out:

    p_t = FK(x_t, j) + (p_key - FK(x_key, j)) * f(key, t)
    f(key, t) = t / key              for t <= key
              = (n - t) / (n - key)  for t >  key          (n = last frame index)

then solves IK (:mod:`physaug.kinematics.fabrik`) for every frame, all frames
of all new motions in one vectorised solve.

Body-fixed frames (``frame`` in a region): axes ``X`` = the body's left,
``Y`` = up, ``Z`` = forward; origin at the region's ``origin`` joint (plus
``offset``), all taken from the *source* pose at the keyframe:

* ``heading``: the root's heading only (a yaw about +Y; "pelvis heading").
* ``root``: the root's full orientation (tilts with the pelvis).
* ``world``: the world axes (Y up), origin still at the joint.

Unreachable targets: every frame's target is clamped radially about the
chain root into ``[min(inner + (1 - m) outer, d_t), max(m outer, d_t)]`` where ``outer`` is the
summed segment length, ``inner`` the closest a chain can fold to its root and
``m = solver.reach_margin`` (0.99: FABRIK converges slowly on a nearly straight
chain and a locked knee or elbow is not part of any class) and ``d_t`` the
source's own root-to-effector distance at that frame (so a frame the source
already holds nearly straight is never pulled in, and targets stay continuous). A clamped ``p_key``
is flagged (``clamped``) and both the drawn and the used target are reported.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from physaug import rotations as R
from physaug.errors import ValidationError
from physaug.kinematics.fabrik import chain_indices, chain_reach, fabrik, ik_skeleton, pivot_swings
from physaug.kinematics.fk import fk, heading, heading_quat, rest_forward
from physaug.types import Motion, Skeleton

FRAMES = ("heading", "root", "world")


# ---------------------------------------------------------------------------
# regions
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Region:
    """Base of the target regions. Coordinates are in the body frame (X left, Y up, Z forward),
    relative to ``origin`` joint + ``offset``."""

    origin: str
    frame: str = "heading"
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    kind = "region"

    @property
    def axis(self) -> np.ndarray:  # pragma: no cover - overridden
        raise NotImplementedError

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``[n, 3]`` points uniform over the region's volume (body frame, origin-relative)."""
        raise NotImplementedError

    def contains(self, x: np.ndarray, atol: float = 1e-9) -> np.ndarray:
        raise NotImplementedError

    def volume(self) -> float:
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        raise NotImplementedError

    def _base(self) -> dict[str, Any]:
        return {"type": self.kind, "origin": self.origin, "frame": self.frame, "offset": list(self.offset)}


def _unit(v: Sequence[float], what: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    n = float(np.linalg.norm(a))
    if a.shape != (3,) or not n > 0:
        raise ValidationError(f"{what}: needs a non-zero 3-vector, got {v!r}")
    return a / n


def _basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``axis`` to a right-handed orthonormal frame."""
    alt = np.array([0.0, 1.0, 0.0]) if abs(axis[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(alt, axis)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


@dataclass(frozen=True)
class Cone(Region):
    """Points within ``half_angle`` of ``axis_dir`` and ``r_min..r_max`` metres from the apex."""

    axis_dir: tuple[float, float, float] = (0.0, 0.0, 1.0)
    half_angle: float = math.pi / 4
    r_min: float = 0.0
    r_max: float = 1.0
    kind = "cone"

    @property
    def axis(self) -> np.ndarray:
        return _unit(self.axis_dir, "cone axis")

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        u = rng.random((n, 3))
        r = np.cbrt(self.r_min ** 3 + u[:, 0] * (self.r_max ** 3 - self.r_min ** 3))
        cos_t = 1.0 - u[:, 1] * (1.0 - math.cos(self.half_angle))
        sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t ** 2))
        phi = 2 * math.pi * u[:, 2]
        a = self.axis
        e1, e2 = _basis(a)
        d = cos_t[:, None] * a + (sin_t * np.cos(phi))[:, None] * e1 + (sin_t * np.sin(phi))[:, None] * e2
        return r[:, None] * d

    def contains(self, x: np.ndarray, atol: float = 1e-9) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        r = np.linalg.norm(x, axis=-1)
        c = x @ self.axis / np.maximum(r, 1e-300)
        return (r >= self.r_min - atol) & (r <= self.r_max + atol) & (c >= math.cos(self.half_angle) - atol)

    def volume(self) -> float:
        return 2 * math.pi / 3 * (1 - math.cos(self.half_angle)) * (self.r_max ** 3 - self.r_min ** 3)

    def to_dict(self) -> dict[str, Any]:
        return {**self._base(), "axis": list(self.axis_dir), "apex_angle_deg": math.degrees(2 * self.half_angle),
                "distance_m": [self.r_min, self.r_max]}


@dataclass(frozen=True)
class Box(Region):
    """An axis-aligned box (in the body frame) from ``lo`` to ``hi`` (metres, origin-relative)."""

    lo: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hi: tuple[float, float, float] = (0.1, 0.1, 0.1)
    axis_dir: tuple[float, float, float] | None = None
    kind = "box"

    @property
    def axis(self) -> np.ndarray:
        if self.axis_dir is not None:
            return _unit(self.axis_dir, "box axis")
        return _unit((np.asarray(self.lo) + np.asarray(self.hi)) / 2, "box axis (from the origin to its centre)")

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        lo, hi = np.asarray(self.lo), np.asarray(self.hi)
        return lo + rng.random((n, 3)) * (hi - lo)

    def contains(self, x: np.ndarray, atol: float = 1e-9) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        return np.all((x >= np.asarray(self.lo) - atol) & (x <= np.asarray(self.hi) + atol), axis=-1)

    def volume(self) -> float:
        return float(np.prod(np.asarray(self.hi) - np.asarray(self.lo)))

    def to_dict(self) -> dict[str, Any]:
        d = {**self._base(), "min_m": list(self.lo), "max_m": list(self.hi)}
        if self.axis_dir is not None:
            d["axis"] = list(self.axis_dir)
        return d


@dataclass(frozen=True)
class Shell(Region):
    """A spherical shell ``r_min..r_max`` about the origin, optionally cut to an
    azimuth range (degrees about +Y, 0 = forward +Z, +90 = left +X) and an
    elevation range (degrees above the horizontal plane)."""

    r_min: float = 0.0
    r_max: float = 1.0
    azimuth: tuple[float, float] = (-math.pi, math.pi)
    elevation: tuple[float, float] = (-math.pi / 2, math.pi / 2)
    axis_dir: tuple[float, float, float] | None = None
    kind = "shell"

    @property
    def axis(self) -> np.ndarray:
        if self.axis_dir is not None:
            return _unit(self.axis_dir, "shell axis")
        az = 0.5 * (self.azimuth[0] + self.azimuth[1])
        el = 0.5 * (self.elevation[0] + self.elevation[1])
        return np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        u = rng.random((n, 3))
        r = np.cbrt(self.r_min ** 3 + u[:, 0] * (self.r_max ** 3 - self.r_min ** 3))
        s0, s1 = math.sin(self.elevation[0]), math.sin(self.elevation[1])
        s = s0 + u[:, 1] * (s1 - s0)
        c = np.sqrt(np.maximum(0.0, 1 - s * s))
        az = self.azimuth[0] + u[:, 2] * (self.azimuth[1] - self.azimuth[0])
        return r[:, None] * np.stack([c * np.sin(az), s, c * np.cos(az)], axis=-1)

    def contains(self, x: np.ndarray, atol: float = 1e-9) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        r = np.linalg.norm(x, axis=-1)
        el = np.arcsin(np.clip(x[..., 1] / np.maximum(r, 1e-300), -1, 1))
        az = np.arctan2(x[..., 0], x[..., 2])
        a0, a1 = self.azimuth
        # azimuth test modulo a full turn
        in_az = ((az - a0) % (2 * math.pi) <= (a1 - a0) + atol) | (a1 - a0 >= 2 * math.pi - 1e-12)
        return ((r >= self.r_min - atol) & (r <= self.r_max + atol) & in_az
                & (el >= self.elevation[0] - atol) & (el <= self.elevation[1] + atol))

    def volume(self) -> float:
        return ((self.r_max ** 3 - self.r_min ** 3) / 3 * (self.azimuth[1] - self.azimuth[0])
                * (math.sin(self.elevation[1]) - math.sin(self.elevation[0])))

    def to_dict(self) -> dict[str, Any]:
        d = {**self._base(), "distance_m": [self.r_min, self.r_max],
             "azimuth_deg": [math.degrees(a) for a in self.azimuth],
             "elevation_deg": [math.degrees(a) for a in self.elevation]}
        if self.axis_dir is not None:
            d["axis"] = list(self.axis_dir)
        return d


def body_frame(skeleton: Skeleton, root_global: np.ndarray, frame: str) -> np.ndarray:
    """``[..., 4]`` rotations taking body-frame vectors (X left, Y up, Z forward) to the world."""
    root_global = np.asarray(root_global, dtype=np.float64)
    if frame == "heading":
        return heading_quat(heading(skeleton, root_global))
    if frame == "root":
        f = rest_forward(skeleton)
        align = heading_quat(np.arctan2(f[0], f[2]))  # body +Z -> the rest pose's forward, in the root frame
        return R.mul(root_global, np.broadcast_to(align, root_global.shape))
    if frame == "world":
        return R.identity(root_global.shape[:-1])
    raise ValidationError(f"unknown body frame {frame!r} (choose from {', '.join(FRAMES)})")


# ---------------------------------------------------------------------------
# specs
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class KeyframeRule:
    """``auto``: the frame where the effector reaches furthest along the region's axis
    (from the region origin, in the body frame of each frame); ``explicit``: a frame
    (0-based index) per file stem, with ``fallback`` ("auto" or "error") for other files."""

    rule: str = "auto"
    frames: Mapping[str, int] = field(default_factory=dict)
    fallback: str = "auto"

    def to_dict(self) -> dict[str, Any]:
        return {"rule": self.rule, "frames": dict(self.frames), "fallback": self.fallback}


@dataclass(frozen=True)
class IKSpec:
    """One class's IK augmentation setting (see ``configs/ik/*.toml`` and docs/ik.md)."""

    name: str
    effector: str
    chain_root: str
    region: Region
    keyframe: KeyframeRule = KeyframeRule()
    pivots: tuple[str, ...] | None = None
    max_iter: int = 256
    tol_m: float = 1e-5
    reach_margin: float = 0.99
    rotation_rule: str = "swing"
    label: str | None = None
    dataset: str | None = None
    path: str | None = None

    def chain(self, skeleton: Skeleton) -> tuple[list[int], list[int]]:
        """``(chain joints, pivot joints)`` on ``skeleton``; default pivots: the chain root,
        every joint between it and the effector that has rotational dofs, and the effector. Body-part names
        are resolved on ``skeleton`` (:meth:`resolve`)."""
        self = self.resolve(skeleton)
        try:
            chain = skeleton.chain(self.effector, self.chain_root)
        except KeyError as e:
            raise ValidationError(f"IK spec {self.name!r}: {e.args[0]} (skeleton {skeleton.name!r})") from None
        if self.pivots is None:
            piv = [chain[0]] + [c for c in chain[1:-1] if skeleton.rot_orders[c]] + [chain[-1]]
        else:
            try:
                _, piv = chain_indices(skeleton, self.pivots)
            except (KeyError, ValueError) as e:
                raise ValidationError(f"IK spec {self.name!r}: {e.args[0]}") from None
            if piv[0] != chain[0] or piv[-1] != chain[-1]:
                raise ValidationError(f"IK spec {self.name!r}: pivots must start at the chain root "
                                      f"{self.chain_root!r} and end at the effector {self.effector!r}")
        return chain, piv

    def resolve(self, skeleton: Skeleton) -> "IKSpec":
        """The spec with every body-part name (``left_toe_tip``, ``right_hip``, ``pelvis``, or a humanoid
        keypoint such as ``wrist_r``) replaced by the joint it is on ``skeleton``, through the humanoid mapping
        (:func:`physaug.kinematics.bodymap.detect_convention`; where the rig lacks the part, the mapping's stand-in).
        Names that are joints of ``skeleton`` stay as they are."""
        names = [self.effector, self.chain_root, self.region.origin, *(self.pivots or ())]
        if all(n in skeleton.joint_names for n in names):
            return self
        res = {n: _resolve_part(self, skeleton, n) for n in names}
        piv = None
        if self.pivots:
            piv = []
            for n in self.pivots:
                if not piv or piv[-1] != res[n]:  # two parts on one stand-in joint: once
                    piv.append(res[n])
        region = dataclasses.replace(self.region, origin=res[self.region.origin])
        return dataclasses.replace(self, effector=res[self.effector], chain_root=res[self.chain_root],
                                   region=region, pivots=tuple(piv) if piv else None)

    def to_dict(self) -> dict[str, Any]:
        d = {"name": self.name, "label": self.label, "dataset": self.dataset, "effector": self.effector,
             "chain_root": self.chain_root, "pivots": list(self.pivots) if self.pivots else None,
             "region": self.region.to_dict(), "keyframe": self.keyframe.to_dict(),
             "solver": {"max_iter": self.max_iter, "tol_m": self.tol_m, "reach_margin": self.reach_margin,
                        "rotation_rule": self.rotation_rule},
             "path": self.path}
        return d


def _resolve_part(spec: IKSpec, skeleton: Skeleton, name: str) -> str:
    """The joint of ``skeleton`` that ``name`` (a joint or a body part) names."""
    if name in skeleton.joint_names:
        return name
    from physaug.kinematics.bodymap import KEYPOINTS, MappingError, keypoint_of
    from physaug.kinematics.bodymap import detect_convention

    kp = name if name in KEYPOINTS else keypoint_of(name)
    if kp is None:
        raise ValidationError(f"IK spec {spec.name!r}: {name!r} is neither a joint of skeleton {skeleton.name!r} "
                              f"nor a body part (e.g. left_toe_tip, right_wrist, pelvis; keypoints: "
                              f"{', '.join(KEYPOINTS)})")
    try:
        return detect_convention(skeleton).keypoints[kp]
    except MappingError as e:
        raise ValidationError(f"IK spec {spec.name!r}: body part {name!r}: {e}") from None


def _get(d: Mapping[str, Any], key: str, where: str, kind: type | tuple[type, ...], default: Any = ...) -> Any:
    if key not in d:
        if default is ...:
            raise ValidationError(f"{where}: missing '{key}'")
        return default
    v = d[key]
    if isinstance(kind, tuple) and float in kind and isinstance(v, int) and not isinstance(v, bool):
        v = float(v)
    if kind is float and isinstance(v, int) and not isinstance(v, bool):
        v = float(v)
    if not isinstance(v, kind):
        raise ValidationError(f"{where}: '{key}' must be {getattr(kind, '__name__', kind)}, got {v!r}")
    return v


def _vec3(d: Mapping[str, Any], key: str, where: str, default: Any = ...) -> tuple[float, float, float] | None:
    v = _get(d, key, where, (list, type(None)), default)
    if v is None:
        return None
    if len(v) != 3 or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise ValidationError(f"{where}: '{key}' must be 3 numbers, got {v!r}")
    return tuple(float(x) for x in v)  # type: ignore[return-value]


def _pair(d: Mapping[str, Any], key: str, where: str, default: Any = ...) -> tuple[float, float]:
    v = _get(d, key, where, list, default)
    if len(v) != 2 or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v) or v[0] > v[1]:
        raise ValidationError(f"{where}: '{key}' must be [low, high] with low <= high, got {v!r}")
    return float(v[0]), float(v[1])


def region_from_dict(d: Mapping[str, Any], where: str = "region") -> Region:
    """Build a region from its TOML table (see docs/ik.md for the keys)."""
    kind = _get(d, "type", where, str)
    origin = _get(d, "origin", where, str)
    frame = _get(d, "frame", where, str, "heading")
    if frame not in FRAMES:
        raise ValidationError(f"{where}: frame {frame!r} is not one of {', '.join(FRAMES)}")
    offset = _vec3(d, "offset", where, [0.0, 0.0, 0.0])
    base = dict(origin=origin, frame=frame, offset=offset)
    known = {"type", "origin", "frame", "offset"}
    if kind == "cone":
        known |= {"axis", "apex_angle_deg", "distance_m"}
        apex = _get(d, "apex_angle_deg", where, float)
        if not 0 < apex <= 360:
            raise ValidationError(f"{where}: apex_angle_deg must be in (0, 360], got {apex}")
        r0, r1 = _pair(d, "distance_m", where)
        if r0 < 0 or r1 <= 0:
            raise ValidationError(f"{where}: distance_m must be non-negative with max > 0, got {[r0, r1]}")
        axis = _vec3(d, "axis", where, [0.0, 0.0, 1.0])
        _unit(axis, f"{where}: axis")
        reg: Region = Cone(**base, axis_dir=axis, half_angle=math.radians(apex) / 2, r_min=r0, r_max=r1)
    elif kind == "box":
        known |= {"min_m", "max_m", "axis"}
        lo = _vec3(d, "min_m", where)
        hi = _vec3(d, "max_m", where)
        if any(a >= b for a, b in zip(lo, hi)):
            raise ValidationError(f"{where}: min_m {lo} must be below max_m {hi} on every axis")
        axis = _vec3(d, "axis", where, None)
        reg = Box(**base, lo=lo, hi=hi, axis_dir=axis)
    elif kind == "shell":
        known |= {"distance_m", "azimuth_deg", "elevation_deg", "axis"}
        r0, r1 = _pair(d, "distance_m", where)
        if r0 < 0 or r1 <= 0:
            raise ValidationError(f"{where}: distance_m must be non-negative with max > 0, got {[r0, r1]}")
        az = _pair(d, "azimuth_deg", where, [-180.0, 180.0])
        el = _pair(d, "elevation_deg", where, [-90.0, 90.0])
        if az[1] - az[0] > 360 or el[0] < -90 or el[1] > 90:
            raise ValidationError(f"{where}: azimuth_deg spans at most 360 and elevation_deg lies in [-90, 90]")
        axis = _vec3(d, "axis", where, None)
        reg = Shell(**base, r_min=r0, r_max=r1, azimuth=(math.radians(az[0]), math.radians(az[1])),
                    elevation=(math.radians(el[0]), math.radians(el[1])), axis_dir=axis)
    else:
        raise ValidationError(f"{where}: unknown region type {kind!r} (cone, box, shell)")
    extra = sorted(set(d) - known)
    if extra:
        raise ValidationError(f"{where}: unknown keys {extra} for a {kind} region")
    return reg


def spec_from_dict(d: Mapping[str, Any], where: str = "IK spec", path: str | None = None) -> IKSpec:
    extra = sorted(set(d) - {"name", "label", "dataset", "effector", "chain_root", "pivots", "region", "keyframe",
                             "solver", "description"})
    if extra:
        raise ValidationError(f"{where}: unknown keys {extra}")
    name = _get(d, "name", where, str)
    eff = _get(d, "effector", where, str)
    root = _get(d, "chain_root", where, str)
    piv = _get(d, "pivots", where, (list, type(None)), None)
    if piv is not None and not all(isinstance(p, str) for p in piv):
        raise ValidationError(f"{where}: pivots must be joint names")
    region = region_from_dict(_get(d, "region", where, dict), f"{where} [region]")
    kd = _get(d, "keyframe", where, dict, {})
    rule = _get(kd, "rule", f"{where} [keyframe]", str, "auto")
    if rule not in ("auto", "explicit"):
        raise ValidationError(f"{where} [keyframe]: rule must be 'auto' or 'explicit', got {rule!r}")
    frames = _get(kd, "frames", f"{where} [keyframe]", dict, {})
    for k, v in frames.items():
        if not isinstance(v, int) or isinstance(v, bool) or v < 0:
            raise ValidationError(f"{where} [keyframe]: frame for {k!r} must be a non-negative integer, got {v!r}")
    fb = _get(kd, "fallback", f"{where} [keyframe]", str, "auto")
    if fb not in ("auto", "error"):
        raise ValidationError(f"{where} [keyframe]: fallback must be 'auto' or 'error', got {fb!r}")
    sd = _get(d, "solver", where, dict, {})
    max_iter = _get(sd, "max_iter", f"{where} [solver]", int, 256)
    tol = _get(sd, "tol_m", f"{where} [solver]", float, 1e-5)
    margin = _get(sd, "reach_margin", f"{where} [solver]", float, 0.99)
    rule_r = _get(sd, "rotation_rule", f"{where} [solver]", str, "swing")
    if rule_r not in ("swing", "plane"):
        raise ValidationError(f"{where} [solver]: rotation_rule must be 'swing' or 'plane', got {rule_r!r}")
    if not (max_iter >= 1 and 0 < tol < 1e-3 and 0.5 <= margin <= 1.0):
        raise ValidationError(f"{where} [solver]: need max_iter >= 1, 0 < tol_m < 1e-3, 0.5 <= reach_margin <= 1")
    return IKSpec(name=name, effector=eff, chain_root=root, region=region,
                  keyframe=KeyframeRule(rule, dict(frames), fb), pivots=tuple(piv) if piv else None,
                  max_iter=max_iter, tol_m=tol, reach_margin=margin, rotation_rule=rule_r, label=d.get("label"),
                  dataset=d.get("dataset"), path=path)


def load_spec(path: str | Path) -> IKSpec:
    """Read an IK class spec (TOML). Raises :class:`ValidationError` naming the file and key."""
    from physaug.io.tomlfile import read_toml

    p = Path(path)
    return spec_from_dict(read_toml(p, "IK spec"), where=str(p), path=str(p))


# ---------------------------------------------------------------------------
# keyframes, targets, blending
# ---------------------------------------------------------------------------
def _origin_and_frame(spec: IKSpec, skeleton: Skeleton, pos: np.ndarray, glob: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(origin [T, 3], frame rotation [T, 4])`` of the region at every frame."""
    try:
        o = skeleton.index(spec.region.origin)
    except KeyError as e:
        raise ValidationError(f"IK spec {spec.name!r}: region origin: {e.args[0]}") from None
    q = body_frame(skeleton, glob[:, 0], spec.region.frame)
    origin = pos[:, o] + R.apply(q, np.broadcast_to(np.asarray(spec.region.offset), pos[:, o].shape))
    return origin, q


def reach_along_axis(spec: IKSpec, motion: Motion, pos: np.ndarray | None = None,
                     glob: np.ndarray | None = None) -> np.ndarray:
    """``[T]`` how far (m) the effector is along the region's axis from its origin, per frame."""
    spec = spec.resolve(motion.skeleton)
    if pos is None or glob is None:
        pos, glob = fk(motion.skeleton, motion.rotations, motion.root_pos)
    origin, q = _origin_and_frame(spec, motion.skeleton, pos, glob)
    axis = R.apply(q, np.broadcast_to(spec.region.axis, origin.shape))
    e = pos[:, motion.skeleton.index(spec.effector)]
    return np.einsum("ti,ti->t", e - origin, axis)


def find_keyframe(spec: IKSpec, motion: Motion, pos: np.ndarray | None = None, glob: np.ndarray | None = None) -> int:
    """The keyframe (0-based) of ``motion`` by the spec's rule; never the first or last frame."""
    T = motion.n_frames
    if T < 3:
        raise ValidationError(f"{motion.source or 'motion'}: {T} frames; IK augmentation needs at least 3")
    kr = spec.keyframe
    if kr.rule == "explicit":
        stem = Path(motion.source).stem if motion.source else None
        names = [n for n in (stem, Path(motion.source).name if motion.source else None) if n]
        for n in names:
            if n in kr.frames:
                k = int(kr.frames[n])
                if not 0 < k < T - 1:
                    raise ValidationError(f"IK spec {spec.name!r}: keyframe {k} for {n!r} must lie in 1..{T - 2}")
                return k
        if kr.fallback == "error":
            raise ValidationError(f"IK spec {spec.name!r}: no explicit keyframe for {stem!r} "
                                  f"(listed: {', '.join(sorted(kr.frames)) or 'none'})")
    a = reach_along_axis(spec, motion, pos, glob)
    return int(np.argmax(a[1:-1])) + 1


def blend_weights(n_frames: int, key: int) -> np.ndarray:
    """``[T]`` the paper's f(key, t): ``t/key`` up to the keyframe, ``(n-t)/(n-key)`` after (n = T-1)."""
    n = n_frames - 1
    if not 0 < key < n:
        raise ValidationError(f"keyframe {key} must lie strictly inside 0..{n}")
    t = np.arange(n_frames, dtype=np.float64)
    return np.where(t <= key, t / key, (n - t) / (n - key))


def sample_targets(spec: IKSpec, rngs: Sequence[np.random.Generator]) -> np.ndarray:
    """``[B, 3]`` body-frame targets (origin-relative), one per generator."""
    return np.concatenate([spec.region.sample(g, 1) for g in rngs], axis=0) if len(rngs) else np.zeros((0, 3))


def motion_rng(seed: int, k: int, stream: int = 0) -> np.random.Generator:
    """The generator of new motion ``k`` (seeded by ``seed`` and the source's ``stream``)."""
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, int(stream) & 0xFFFFFFFF, int(k)])


# ---------------------------------------------------------------------------
# the augmenter
# ---------------------------------------------------------------------------
@dataclass
class IKResult:
    """One new motion and what it was made from.

    Attributes:
        motion: the new Motion (on the IK skeleton: see :func:`physaug.kinematics.fabrik.ik_skeleton`).
        index: ``k``, the motion's number for its source.
        keyframe: the keyframe (0-based).
        p_key: ``[3]`` world target used at the keyframe (after clamping).
        p_key_drawn: ``[3]`` world target as drawn from the region.
        p_key_local: ``[3]`` the drawn target in the body frame (origin-relative).
        clamped: whether ``p_key`` had to be clamped to the chain's reach.
        clamped_frames: how many frames' targets were clamped.
        key_error_m: effector distance to ``p_key`` at the keyframe (from FK of the result).
        max_error_m: largest effector-to-target distance over all frames.
        effector_shift_m: ``|p_key - FK(x_key, j)|``, how far the key pose moved the effector.
    """

    motion: Motion
    index: int
    keyframe: int
    p_key: np.ndarray
    p_key_drawn: np.ndarray
    p_key_local: np.ndarray
    clamped: bool
    clamped_frames: int
    key_error_m: float
    max_error_m: float
    effector_shift_m: float

    def row(self) -> dict[str, Any]:
        return {"index": self.index, "keyframe": self.keyframe, "p_key": [round(float(v), 6) for v in self.p_key],
                "p_key_drawn": [round(float(v), 6) for v in self.p_key_drawn],
                "p_key_local": [round(float(v), 6) for v in self.p_key_local], "clamped": bool(self.clamped),
                "clamped_frames": int(self.clamped_frames), "key_error_mm": round(self.key_error_m * 1e3, 6),
                "max_error_mm": round(self.max_error_m * 1e3, 6),
                "effector_shift_m": round(self.effector_shift_m, 6)}


def _clamp_radial(target: np.ndarray, root: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    v = target - root
    d = np.linalg.norm(v, axis=-1)
    dc = np.clip(d, lo, hi)
    moved = np.abs(dc - d) > 1e-12
    dc = np.where(moved, dc, d)
    scale = np.where(d > 1e-12, dc / np.where(d > 1e-12, d, 1.0), 1.0)
    return root + v * scale[..., None], moved


def _rest_change(skeleton: Skeleton):
    """The humanoid mapping's canonical rest for a rig whose zero pose is no standing figure (else ``None``;
    also for a skeleton the mapping cannot place, which IK by joint names does not need)."""
    from physaug.kinematics.bodymap import MappingError
    from physaug.kinematics.bodymap import rest_change

    try:
        return rest_change(skeleton)
    except MappingError:
        return None


def augment(motion: Motion, spec: IKSpec, n: int = 1, seed: int = 0, *, stream: int = 0,
            indices: Sequence[int] | None = None, keyframe: int | None = None,
            targets_local: np.ndarray | None = None) -> list[IKResult]:
    """``n`` new motions from ``motion`` by the class spec, in one batched IK solve.

    Args:
        n: how many (motions ``0 .. n-1``), unless ``indices`` names them.
        seed, stream: new motion ``k`` draws its target from
            :func:`motion_rng(seed, k, stream) <motion_rng>`, so a motion does
            not depend on how many others are made with it.
        keyframe: override the spec's keyframe rule.
        targets_local: ``[n, 3]`` body-frame targets to use instead of drawing them.
    """
    spec = spec.resolve(motion.skeleton)
    rc = _rest_change(motion.skeleton)
    if rc is not None:  # a rig whose zero pose is no standing figure: body frames from its canonical rest
        _, piv = spec.chain(motion.skeleton)
        out_sk = ik_skeleton(motion.skeleton, piv)
        res = augment(rc.forward(motion), spec, n, seed, stream=stream, indices=indices, keyframe=keyframe,
                      targets_local=targets_local)
        return [dataclasses.replace(r, motion=rc.backward(r.motion.replace(skeleton=rc.skeleton)).replace(
            skeleton=out_sk)) for r in res]
    sk = motion.skeleton
    T = motion.n_frames
    chain, piv = spec.chain(sk)
    eff = piv[-1]
    pos, glob = fk(sk, motion.rotations, motion.root_pos)
    key = find_keyframe(spec, motion, pos, glob) if keyframe is None else int(keyframe)
    w = blend_weights(T, key)
    origin, q = _origin_and_frame(spec, sk, pos, glob)
    idx = list(range(n)) if indices is None else [int(k) for k in indices]
    n = len(idx)
    if targets_local is None:
        local = sample_targets(spec, [motion_rng(seed, k, stream) for k in idx])
    else:
        local = np.asarray(targets_local, dtype=np.float64).reshape(n, 3)
    drawn = origin[key] + R.apply(np.broadcast_to(q[key], (n, 4)), local)  # [n, 3]

    # segment lengths per frame and the radial band every target is clamped into
    P_src = pos[:, piv]  # [T, K, 3]
    L = np.linalg.norm(np.diff(P_src, axis=1), axis=-1)  # [T, K-1]
    inner, outer = chain_reach(L)
    m = spec.reach_margin
    d_src = np.linalg.norm(P_src[:, -1] - P_src[:, 0], axis=-1)
    # the band never excludes the source's own distance, so a frame the source already has
    # nearly straight (a stance leg) is not pulled in: targets stay continuous where f -> 0
    lo = np.minimum(inner + (1.0 - m) * outer, d_src)
    hi = np.maximum(m * outer, d_src)
    p_key, key_clamped = _clamp_radial(drawn, P_src[key, 0], lo[key], hi[key])

    # the paper's blend: p_t = FK(x_t, j) + (p_key - FK(x_key, j)) f(key, t)
    disp = p_key - pos[key, eff]  # [n, 3]
    tgt = pos[None, :, eff] + disp[:, None, :] * w[None, :, None]  # [n, T, 3]
    tgt, moved = _clamp_radial(tgt, P_src[None, :, 0], lo[None], hi[None])
    # a key target already clamped is not clamped again (same band), so p_key is met exactly
    live = w > 0  # f = 0 (first and last frames): the source frame, unchanged

    new_rot = np.broadcast_to(motion.rotations, (n, T, sk.n_joints, 4)).copy()
    err = np.zeros((n, T))
    if np.any(live):
        ti = np.nonzero(live)[0]
        Pn = np.broadcast_to(P_src[ti], (n,) + P_src[ti].shape).reshape(-1, len(piv), 3)
        Ln = np.broadcast_to(L[ti], (n,) + L[ti].shape).reshape(-1, len(piv) - 1)
        res = fabrik(Pn, tgt[:, ti].reshape(-1, 3), lengths=Ln, max_iter=spec.max_iter, tol=spec.tol_m)
        gp = glob[ti][:, piv[:-1]]
        gpar = glob[ti][:, [sk.parents[a] for a in piv[:-1]]]
        sw = pivot_swings(P_src[ti], gp, gpar, res.positions.reshape(n, ti.size, len(piv), 3),
                          rule=spec.rotation_rule)
        sub = new_rot[:, ti]
        sub[:, :, piv[:-1]] = sw
        new_rot[:, ti] = sub
    out_sk = ik_skeleton(sk, piv)
    # check by forward kinematics of the result (not the solver's own positions), on the
    # effector's ancestors only: the same numbers as full FK, at a fraction of the cost
    path = sk.chain(eff)
    sub = out_sk.replace(joint_names=tuple(out_sk.joint_names[j] for j in path),
                         parents=tuple(range(-1, len(path) - 1)), offsets=out_sk.offsets[path],
                         rot_orders=tuple(out_sk.rot_orders[j] for j in path), axes=out_sk.axes[path],
                         limits=tuple(out_sk.limits[j] for j in path))
    p_out, _ = fk(sub, new_rot[:, :, path], np.broadcast_to(motion.root_pos, (n, T, 3)))
    err = np.linalg.norm(p_out[:, :, -1] - tgt, axis=-1)
    results = []
    for b in range(n):
        meta = dict(motion.meta)
        meta.update({"ik_spec": spec.name, "ik_index": idx[b], "ik_keyframe": key, "ik_seed": seed,
                     "ik_p_key": [float(v) for v in p_key[b]], "ik_source": motion.source})
        mo = Motion(out_sk, motion.fps, motion.root_pos, new_rot[b], label=motion.label, actor=motion.actor,
                    source=motion.source, meta=meta)
        results.append(IKResult(
            motion=mo, index=idx[b], keyframe=key, p_key=p_key[b], p_key_drawn=drawn[b], p_key_local=local[b],
            clamped=bool(key_clamped[b]), clamped_frames=int(moved[b].sum()), key_error_m=float(err[b, key]),
            max_error_m=float(err[b].max()), effector_shift_m=float(np.linalg.norm(disp[b]))))
    return results


def project_to_dofs(motion: Motion, skeleton: Skeleton) -> Motion:
    """``motion`` on ``skeleton`` (same joints, possibly fewer dofs), each rotation projected
    onto that joint's dofs the way the AMC writer does (lossy where the rotation leaves them)."""
    from physaug.io.asfamc import local_to_dofs

    rot = np.array(motion.rotations, copy=True)
    dofs = local_to_dofs(skeleton, rot)
    for j, o in enumerate(skeleton.rot_orders):
        if j == 0 or len(o) == 3 or not o:
            if not o and j > 0:
                rot[:, j] = R.identity((motion.n_frames,))
            continue
        c = skeleton.axes[j]
        rot[:, j] = R.mul(R.mul(c, R.from_euler(dofs[j], o)), R.conj(c))
    return motion.replace(skeleton=skeleton, rotations=rot)


def off_dof_angle(motion: Motion, skeleton: Skeleton) -> dict[str, float]:
    """Per joint whose dofs ``skeleton`` restricts, the largest angle (rad) by which
    ``motion``'s rotation leaves those dofs (what :func:`project_to_dofs` throws away)."""
    proj = project_to_dofs(motion, skeleton)
    out = {}
    for j, o in enumerate(skeleton.rot_orders):
        if j > 0 and 0 < len(o) < 3 and o != motion.skeleton.rot_orders[j]:
            out[skeleton.joint_names[j]] = float(R.angle_between(proj.rotations[:, j], motion.rotations[:, j]).max())
    return out
