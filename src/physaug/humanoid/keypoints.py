"""Which source joints the humanoid's keypoints are: the naming conventions of the supported skeletons.

* :data:`ASF`: the Acclaim skeletons of HDM05 and CMU;
* :data:`CGSPEED`: the cgspeed BVH conversion of CMU.

:func:`detect_convention` picks the convention a skeleton follows (or raises :class:`MappingError` naming
the joints it lacks); :func:`skeleton_keypoints` gives its rest keypoints, from which
:func:`physaug.humanoid.mjcf.build_humanoid` takes the body's proportions.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from physaug.errors import PhysaugError
from physaug.kinematics.fk import rest_positions
from physaug.types import Skeleton


class MappingError(PhysaugError, ValueError):
    """A skeleton cannot be mapped onto the humanoid."""


@dataclass(frozen=True)
class Convention:
    name: str
    keypoints: Mapping[str, str]  #: humanoid keypoint -> source joint name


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


def detect_convention(skeleton: Skeleton) -> Convention:
    """The naming convention a skeleton follows; raises :class:`MappingError` naming missing joints."""
    names = set(skeleton.joint_names)
    best, best_missing = None, None
    for c in CONVENTIONS:
        missing = [v for v in c.keypoints.values() if v not in names]
        if not missing:
            return c
        if best_missing is None or len(missing) < len(best_missing):
            best, best_missing = c, missing
    raise MappingError(
        f"skeleton {skeleton.name!r} cannot be mapped onto the humanoid: closest convention {best.name!r} "
        f"lacks joints {best_missing} (supported: " + ", ".join(c.name for c in CONVENTIONS) + ")")


def skeleton_keypoints(skeleton: Skeleton) -> dict[str, np.ndarray]:
    """Rest keypoints (physaug frame) of a mappable skeleton."""
    c = detect_convention(skeleton)
    p = rest_positions(skeleton)
    return {k: p[skeleton.index(v)].copy() for k, v in c.keypoints.items()}
