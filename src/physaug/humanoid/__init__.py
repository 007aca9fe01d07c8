"""The MuJoCo humanoid: model builder, anthropometry and retargeting (see docs/humanoid.md)."""
from physaug.humanoid.mapping import (CONVENTIONS, END_KEYPOINTS, MAPPED_KEYPOINTS, MappingError, ReferenceTrajectory, Retargeter,
                                      detect_convention, qvel_from_qpos, retarget, skeleton_keypoints)
from physaug.humanoid.mjcf import BODY_NAMES, JOINT_BODIES, NQ, NU, NV, HumanoidModel, build_humanoid

__all__ = ["build_humanoid", "HumanoidModel", "Retargeter", "ReferenceTrajectory", "retarget", "detect_convention",
           "skeleton_keypoints", "qvel_from_qpos", "MappingError", "CONVENTIONS", "MAPPED_KEYPOINTS", "END_KEYPOINTS", "BODY_NAMES",
           "JOINT_BODIES", "NQ", "NV", "NU"]
