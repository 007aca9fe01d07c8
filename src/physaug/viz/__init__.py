"""Pictures of motions: animations (GIF/MP4) and contact sheets (PNG). See docs/pictures.md."""
from physaug.viz.render import (ANIMATION_SUFFIXES, CORRECTED, GENERATED, NAMED_COLORS, ORIGINAL, PALETTE,
                                PICTURE_SUFFIXES, Camera, Scene, contact_sheet, joint_side, parse_color,
                                render_frames, save_animation, save_picture)

__all__ = ["ORIGINAL", "GENERATED", "CORRECTED", "PALETTE", "NAMED_COLORS", "parse_color", "joint_side", "Camera",
           "Scene", "render_frames", "save_animation", "contact_sheet", "save_picture", "ANIMATION_SUFFIXES",
           "PICTURE_SUFFIXES"]
