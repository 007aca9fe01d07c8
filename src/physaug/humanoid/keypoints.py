"""Which source joints the humanoid's keypoints are, and a skeleton's rest keypoints.

The mapping itself (the ASF and cgspeed name tables, the automatic mapping of any humanoid rig, user joint maps,
the canonical rest of rigs whose zero pose is no standing figure) lives in :mod:`physaug.kinematics.bodymap`
(below the augmenters, which name body parts too) and is re-exported here. :func:`skeleton_keypoints` gives a
skeleton's rest keypoints, from which :func:`physaug.humanoid.mjcf.build_humanoid` takes the body's proportions.
"""
from __future__ import annotations

import numpy as np

from physaug.kinematics.bodymap import (ASF, CGSPEED, CONVENTIONS, Convention, MappingError,  # noqa: F401 (API)
                                        auto_keypoints, detect_convention, rest_change)
from physaug.kinematics.fk import rest_positions
from physaug.types import Skeleton


def skeleton_keypoints(skeleton: Skeleton) -> dict[str, np.ndarray]:
    """Rest keypoints (physaug frame) of a mappable skeleton (in its canonical rest where it needs one)."""
    c = detect_convention(skeleton)
    rc = rest_change(skeleton)
    p = rest_positions(skeleton if rc is None else rc.skeleton)
    return {k: p[skeleton.index(v)].copy() for k, v in c.keypoints.items()}

