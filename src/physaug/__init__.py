"""physaug: physics-based data augmentation for human motion prediction.

The shared language is :class:`~physaug.types.Skeleton` and
:class:`~physaug.types.Motion`; files come in and go out through
:mod:`physaug.io`; kinematics live in :mod:`physaug.kinematics`.
"""
from physaug.errors import FormatError, PhysaugError, ValidationError
from physaug.types import Motion, Skeleton

__version__ = "0.1.0"
__all__ = ["Motion", "Skeleton", "FormatError", "PhysaugError", "ValidationError", "__version__"]
