"""The Python API: one function per thing a script or notebook does, exported at the top level of the package
(``physaug.load``, ``physaug.correct``, ...) and loaded on first use, so ``import physaug`` stays light.

Reference: docs/api.md. Every function here is a thin front of a module that documents the details
(:mod:`physaug.io`, :mod:`physaug.augment.ik`, :mod:`physaug.correction.runner`, :mod:`physaug.viz`).
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

from physaug.errors import ValidationError

if TYPE_CHECKING:  # pragma: no cover - for type checkers only
    import numpy as np

    from physaug.augment.ik import IKSpec
    from physaug.correction.runner import Correction
    from physaug.physics.env import ImitationEnv
    from physaug.types import Motion

__all__ = ["load", "save", "augment_ik", "correct", "show", "render_sim", "make_env", "sample_path"]


def sample_path(name: str = "") -> Path:
    """A bundled sample clip (or the samples' folder): ``sample_path("hdm05/HDM_bd_kickLFront1Reps_001_120.amc")``.

    The clips ship with the package (``data/sample`` in the repository); their terms: ``data/sample/README.md``."""
    from physaug.resources import data_dir

    d = data_dir()
    if d is None:
        raise ValidationError("the sample clips are not installed with this physaug")
    p = d / "sample" / name
    if not p.exists():
        have = sorted(str(q.relative_to(d / "sample")) for q in (d / "sample").rglob("*") if q.suffix in
                      (".amc", ".bvh", ".npz"))
        raise ValidationError(f"sample {name!r}: no such clip (bundled: {', '.join(have)})")
    return p


def load(path: str | Path, *, skeleton: str | Path | None = None, fps: float | None = None) -> Motion:
    """Read a motion file (``.amc`` with its ``.asf``, ``.bvh``, ``.npz``) into a :class:`~physaug.types.Motion`.

    ``skeleton``: for AMC, the ASF (default: found beside it); ``fps``: for AMC, the frame rate (default: from
    the HDM05 name, else 120). A bad file raises :class:`~physaug.errors.FormatError` naming the file and line."""
    from physaug.io import load_motion

    return load_motion(path, skeleton=skeleton, fps=fps)


def save(motion: Motion, path: str | Path) -> list[Path]:
    """Write ``motion`` in the format of ``path``'s suffix (``.amc`` also writes its ``.asf``, ``.bvh``, ``.npz``);
    returns the files written."""
    from physaug.io import save_motion

    return save_motion(motion, path)


def augment_ik(motion: Motion, spec: str | Path | IKSpec, n: int = 1, seed: int = 0) -> list[Motion]:
    """``n`` new motions of ``motion``'s class by IK: each bends the source towards a target drawn in the spec's
    region at the key moment (docs/ik.md).

    ``spec``: an :class:`~physaug.augment.ik.IKSpec`, an IK spec TOML, or the name of a shipped one
    (``"hdm05_kickLFront1Reps"``, see ``configs/ik``). Same ``seed``, same motions; motion ``k`` does not depend
    on ``n``. The per-motion details (keyframe, target, errors): :func:`physaug.augment.ik.augment`."""
    from physaug.augment.ik import IKSpec, augment, load_spec

    if not isinstance(spec, IKSpec):
        from physaug.resources import find_config

        spec = load_spec(find_config(spec, "ik", what="IK spec"))
    return [r.motion for r in augment(motion, spec, n=n, seed=seed)]


def correct(motion: Motion, *, seed: int = 0, method: str = "mpc", policy: str | Path | None = None,
            input_floor: float | None = None, **knobs: Any) -> Correction:
    """Correct ``motion`` by physics: the MuJoCo humanoid tracks it (the sampling MPC, or a trained PPO policy with
    ``method="ppo", policy=CKPT``) and the simulated motion is mapped back onto ``motion``'s skeleton.

    ``knobs``: settings of :class:`physaug.physics.mpc.MPCConfig` (``samples=8``, ``retries=0``, ...; docs/correct.md).
    Returns a :class:`~physaug.correction.runner.Correction`: ``.motion`` the corrected Motion at the
    source's frame rate, ``.row`` its scores (``success``, ``mean_reward``, ``mpjpe_mm``, ...), ``.track.qpos``
    the simulated states ``[T, 67]`` at the control rate, ``.before`` / ``.after`` the plausibility metrics."""
    from physaug.correction.runner import correct_motion
    from physaug.physics.mpc import MPCConfig

    cfg = MPCConfig.from_dict(dict(knobs)) if knobs else None
    return correct_motion(motion, config=cfg, seed=seed, method=method, policy=policy, input_floor=input_floor)


def show(motions: Motion | Sequence[Motion], out: str | Path | None = None, **kw: Any) -> Path | np.ndarray:
    """Draw motions as skeletons: to ``out`` (``.gif``/``.mp4``: an animation; ``.png``: a contact sheet of key
    frames), or, without ``out``, return the contact sheet as an RGB array ``[H, W, 3]`` (for a notebook's
    ``plt.imshow``). ``kw``: :class:`physaug.viz.Scene`'s (``layout="side"``, ``fps=30``, ``labels=[...]``, ...)."""
    from physaug.viz.render import contact_sheet, save_picture

    if out is None:
        return contact_sheet(motions, None, **kw)
    return save_picture(motions, out, **kw)


def render_sim(clip: str | Path, out: str | Path, *, beside_input: bool = False, fps: float = 30.0,
               size: tuple[int, int] = (480, 360)) -> Path:
    """Render the simulated humanoid of a corrected clip (written by ``physaug correct``, with its simulation in
    ``DIR/sim/NAME.npz``; or that npz) to ``out`` (``.mp4`` or ``.gif``) with MuJoCo's renderer, offscreen;
    ``beside_input`` draws the input skeleton beside it. See :func:`physaug.viz.sim.render_sim`."""
    from physaug.viz.sim import render_sim as _render_sim

    return _render_sim(clip, out, beside_input=beside_input, fps=fps, size=size)


def make_env(motion: Motion | str | Path, *, render_mode: str | None = None, **kw: Any) -> ImitationEnv:
    """The gymnasium imitation environment of one motion (as ``gymnasium.make("physaug/Imitation-v0",
    motion=...)``): a humanoid built for its skeleton tracks it; ``render_mode="rgb_array"`` renders it.
    ``kw``: :class:`physaug.physics.env.ImitationEnv`'s (``random_start``, ``fall_tol``, ...)."""
    from physaug.physics.env import make_imitation_env

    return make_imitation_env(motion, render_mode=render_mode, **kw)
