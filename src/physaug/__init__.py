"""physaug: physics-based data augmentation for human motion prediction.

The shared language is :class:`~physaug.types.Skeleton` and
:class:`~physaug.types.Motion`; files come in and go out through
:mod:`physaug.io`; kinematics live in :mod:`physaug.kinematics`.

The Python API (docs/api.md) is exported here and loaded on first use (:mod:`physaug.api`)::

    import physaug
    m = physaug.load("data/sample/hdm05/HDM_bd_kickLFront1Reps_001_120.amc")
    new = physaug.augment_ik(m, "hdm05_kickLFront1Reps", n=2)
    fixed = physaug.correct(new[0]).motion
"""
import os as _os

#: Portable CPU numerics, opt-in: with ``PHYSAUG_PORTABLE_NUMERICS=1`` in the environment, ``import physaug`` sets
#: these (as defaults) before torch loads MKL and oneDNN. Both libraries pick their kernels by the host's
#: instruction set, and an AVX-512 kernel rounds differently from an AVX2 one, so the same seed trains a different
#: network on another CPU (measured: two epochs of the CVAE already give other weights). With them an AVX-512 host
#: computes what an AVX2 host does, bit for bit, at AVX2 speed (``benchmarks/portable_numerics.py``: CVAE epochs
#: 1.5-1.9x slower on an AVX-512 host), so they are off by default; on one host the same seed gives the same
#: output either way. :func:`physaug.io.manifest.versions` records what was in effect.
#: MKL is held by ``MKL_ENABLE_INSTRUCTIONS``, not by its reproducibility mode ``MKL_CBWR=AVX2``: on a non-Intel
#: CPU MKL runs that mode on its AUTO branch (Intel's oneMKL guide says so, and on an AMD EPYC with AVX-512 it
#: trained other weights than an AVX2 host; docs/pipeline.md). A ``MKL_CBWR`` set by the user still takes precedence
#: in MKL, so it is recorded too.
PORTABLE_NUMERICS = {"MKL_ENABLE_INSTRUCTIONS": "AVX2", "ONEDNN_MAX_CPU_ISA": "AVX2"}
#: the environment variables that decide the numerics (what ``versions()`` records)
NUMERICS_ENV = ("PHYSAUG_PORTABLE_NUMERICS", "MKL_CBWR", *PORTABLE_NUMERICS)
if _os.environ.get("PHYSAUG_PORTABLE_NUMERICS", "").strip().lower() in ("1", "true", "yes", "on"):
    for _k, _v in PORTABLE_NUMERICS.items():
        _os.environ.setdefault(_k, _v)

#: MuJoCo's offscreen rendering (the humanoid's pictures, ``physaug render-sim``) without a display: EGL, unless a
#: backend is chosen. mujoco reads ``MUJOCO_GL`` when it is first imported, so it is set here, before that.
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"

from physaug.errors import FormatError, PhysaugError, ValidationError  # noqa: E402
from physaug.types import Motion, Skeleton  # noqa: E402

__version__ = "0.1.0"

#: the API's names, each loaded from :mod:`physaug.api` when first used (``physaug/__init__.pyi`` types them)
_API = ("load", "save", "augment_ik", "correct", "show", "render_sim", "make_env", "sample_path")
__all__ = ["Motion", "Skeleton", "FormatError", "PhysaugError", "ValidationError", "__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        import importlib

        value = getattr(importlib.import_module("physaug.api"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'physaug' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))


def _register_gymnasium_env() -> None:
    """Register ``physaug/Imitation-v0`` with gymnasium (a core dependency; about 0.1 s of import), so that
    ``gymnasium.make("physaug/Imitation-v0", motion=PATH)`` works after ``import physaug``, or with the id
    ``"physaug:physaug/Imitation-v0"`` alone. The environment itself loads on ``make``."""
    try:
        import gymnasium
    except ImportError:  # pragma: no cover - a broken install; the env's users get the import error there
        return
    if "physaug/Imitation-v0" not in gymnasium.envs.registry:
        gymnasium.register(id="physaug/Imitation-v0", entry_point="physaug.physics.env:make_imitation_env")


_register_gymnasium_env()
