"""Augmenters: new motions from recorded ones. :mod:`physaug.augment.ik` is the IK augmenter."""
from physaug.augment.ik import (Box, Cone, IKResult, IKSpec, Region, Shell, augment, blend_weights, body_frame,
                                find_keyframe, load_spec, project_to_dofs)

__all__ = ["augment", "load_spec", "IKSpec", "IKResult", "Region", "Cone", "Box", "Shell", "find_keyframe",
           "blend_weights", "body_frame", "project_to_dofs"]
