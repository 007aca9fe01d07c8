# Types of the package's top level: the API's names are loaded lazily at run time (physaug/__init__.py).
from physaug.api import augment_ik as augment_ik
from physaug.api import correct as correct
from physaug.api import load as load
from physaug.api import make_env as make_env
from physaug.api import render_sim as render_sim
from physaug.api import sample_path as sample_path
from physaug.api import save as save
from physaug.api import show as show
from physaug.errors import FormatError as FormatError
from physaug.errors import PhysaugError as PhysaugError
from physaug.errors import ValidationError as ValidationError
from physaug.types import Motion as Motion
from physaug.types import Skeleton as Skeleton

__version__: str
PORTABLE_NUMERICS: dict[str, str]
NUMERICS_ENV: tuple[str, ...]
__all__: list[str]
