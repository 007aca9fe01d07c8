"""Which source joints the humanoid's keypoints are.

* :data:`ASF`: the Acclaim skeletons of HDM05 and CMU; :data:`CGSPEED`: the cgspeed BVH conversion of CMU
  (exact name tables, used when a skeleton has every joint they name);
* any other humanoid rig: :func:`physaug.humanoid.automap.auto_keypoints` (names, then topology and rest
  geometry; a user joint map in ``skeleton.meta["joint_map"]`` overrides both and the tables).

:func:`detect_convention` gives a skeleton's :class:`Convention` (or raises :class:`MappingError` naming what
is missing); :func:`skeleton_keypoints` its rest keypoints, from which
:func:`physaug.humanoid.mjcf.build_humanoid` takes the body's proportions. A rig whose rest pose is no standing
figure (:func:`physaug.humanoid.rest.is_standing`) is measured in its canonical rest (:func:`rest_change`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from physaug.humanoid.automap import MappingError, auto_keypoints  # noqa: F401 (API)
from physaug.kinematics.fk import rest_positions
from physaug.types import Skeleton


@dataclass(frozen=True)
class Convention:
    name: str
    keypoints: Mapping[str, str]  #: humanoid keypoint -> source joint name
    how: Mapping[str, str] = field(default_factory=dict)  #: keypoint -> "table", "names", "topology", "user", "stand-in"
    stand_ins: Mapping[str, str] = field(default_factory=dict)  #: keypoint -> why a stand-in joint is used


def _sided(table_l: dict[str, str], left: str, right: str) -> dict[str, str]:
    out = {}
    for k, v in table_l.items():
        out[f"{k}_l"] = v.format(s=left)
        out[f"{k}_r"] = v.format(s=right)
    return out


ASF = Convention("asf", {
    "pelvis": "root", "abdomen": "lowerback", "chest": "thorax", "neck": "lowerneck", "head_top": "head_end",
    **_sided({"hip": "{s}femur", "knee": "{s}tibia", "ankle": "{s}foot", "toe": "{s}toes", "toe_end": "{s}toes_end",
              "shoulder": "{s}humerus", "elbow": "{s}radius", "wrist": "{s}hand", "hand_end": "{s}fingers_end"},
             "l", "r"),
})
CGSPEED = Convention("cgspeed_bvh", {
    "pelvis": "Hips", "abdomen": "LowerBack", "chest": "Spine1", "neck": "Neck", "head_top": "Head_end",
    **_sided({"hip": "{s}UpLeg", "knee": "{s}Leg", "ankle": "{s}Foot", "toe": "{s}ToeBase",
              "toe_end": "{s}ToeBase_end", "shoulder": "{s}Arm", "elbow": "{s}ForeArm", "wrist": "{s}Hand",
              "hand_end": "{s}HandIndex1_end"}, "Left", "Right"),
})
CONVENTIONS: tuple[Convention, ...] = (ASF, CGSPEED)


_CACHE: dict[int, tuple[Skeleton, Convention]] = {}


def detect_convention(skeleton: Skeleton) -> Convention:
    """The mapping of a skeleton onto the humanoid: an exact name table (:data:`CONVENTIONS`) where the skeleton
    has all its joints and no user joint map, else the automatic mapping; raises :class:`MappingError` naming
    what is missing."""
    hit = _CACHE.get(id(skeleton))
    if hit is not None and hit[0] is skeleton:
        return hit[1]
    conv = _detect(skeleton)
    if len(_CACHE) > 256:
        _CACHE.clear()
    _CACHE[id(skeleton)] = (skeleton, conv)
    return conv


def _detect(skeleton: Skeleton) -> Convention:
    names = set(skeleton.joint_names)
    best, best_missing = None, None
    for c in CONVENTIONS:
        missing = [v for v in c.keypoints.values() if v not in names]
        if not missing and not skeleton.meta.get("joint_map"):
            return c
        if best_missing is None or len(missing) < len(best_missing):
            best, best_missing = c, missing
    try:
        am = auto_keypoints(skeleton)
    except MappingError as e:
        raise MappingError(f"{e}; the closest name table, {best.name!r}, lacks joints {best_missing} "
                           "(tables: " + ", ".join(c.name for c in CONVENTIONS) + ")") from None
    return Convention(am.method, am.keypoints, am.how, am.stand_ins)


def rest_change(skeleton: Skeleton):
    """The :class:`~physaug.humanoid.rest.RestChange` to a canonical standing rest for a skeleton whose rest
    pose is no standing figure, else ``None`` (the rest pose is used as it is)."""
    hit = _REST.get(id(skeleton))
    if hit is not None and hit[0] is skeleton:
        return hit[1]
    from physaug.humanoid.rest import canonical_rest, is_standing

    c = detect_convention(skeleton)
    p = rest_positions(skeleton)
    kp = {k: p[skeleton.index(v)] for k, v in c.keypoints.items()}
    rc = None
    if not is_standing(kp):
        hint = skeleton.meta.get("pose_hint")
        start = np.asarray(hint, dtype=float) if hint is not None else None
        if start is not None and start.shape != (skeleton.n_joints, 4):
            start = None
        rc = canonical_rest(skeleton, c.keypoints, start)
    if len(_REST) > 256:
        _REST.clear()
    _REST[id(skeleton)] = (skeleton, rc)
    return rc


_REST: dict[int, tuple[Skeleton, object]] = {}


def skeleton_keypoints(skeleton: Skeleton) -> dict[str, np.ndarray]:
    """Rest keypoints (physaug frame) of a mappable skeleton (in its canonical rest where it needs one)."""
    c = detect_convention(skeleton)
    rc = rest_change(skeleton)
    p = rest_positions(skeleton if rc is None else rc.skeleton)
    return {k: p[skeleton.index(v)].copy() for k, v in c.keypoints.items()}

