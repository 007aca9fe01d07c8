"""Pictures of the simulated humanoid itself: MuJoCo's own renderer (``mujoco.Renderer``) on the humanoid's MJCF,
offscreen. Without a display it renders through EGL: ``import physaug`` sets ``MUJOCO_GL=egl`` when no display
and no backend are set (mujoco reads it when it is first imported; Mesa's EGL renders on the CPU where there is
no GPU).

:class:`SimRenderer` draws one state ``qpos [67]`` (MuJoCo frame, Z up) per call, with a camera that follows the
pelvis, and optionally extra capsules (a skeleton drawn in the same scene: ``segments [S, 2, 3]``).
"""
from __future__ import annotations

import os
from typing import Sequence

import numpy as np

from physaug.errors import ValidationError


class SimRenderer:
    """Offscreen frames of a MuJoCo model (the humanoid's MJCF text).

    Args:
        xml: the MJCF.
        width, height: pixels.
        distance, azimuth, elevation: the camera (m, degrees); it looks at the pelvis (or ``lookat``).
    """

    def __init__(self, xml: str, width: int = 480, height: int = 360, *, distance: float = 3.6,
                 azimuth: float = 120.0, elevation: float = -12.0):
        import mujoco

        if width < 16 or height < 16:
            raise ValidationError(f"render size {width}x{height}: at least 16x16 pixels")
        self._mj = mujoco
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.model.vis.global_.offwidth = max(int(self.model.vis.global_.offwidth), int(width))
        self.model.vis.global_.offheight = max(int(self.model.vis.global_.offheight), int(height))
        self.data = mujoco.MjData(self.model)
        try:
            self.renderer = mujoco.Renderer(self.model, height=int(height), width=int(width))
        except Exception as e:  # no GL context: one line, not a stack of OpenGL frames
            raise ValidationError(f"cannot render with MuJoCo (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}): "
                                  f"{type(e).__name__}: {e}; without a display set MUJOCO_GL=egl before mujoco is imported") from None
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance, self.camera.azimuth, self.camera.elevation = distance, azimuth, elevation
        self.size = (int(width), int(height))

    def frame(self, qpos: np.ndarray, *, lookat: Sequence[float] | None = None,
              segments: np.ndarray | None = None, rgba: Sequence[float] = (0.1, 0.75, 0.2, 1.0),
              radius: float = 0.02) -> np.ndarray:
        """RGB ``uint8 [height, width, 3]`` of the model at ``qpos [nq]``; ``segments [S, 2, 3]`` (MuJoCo frame)
        are drawn as capsules of ``radius`` in ``rgba``; the camera looks at ``lookat`` (default: the pelvis,
        at 0.9 m)."""
        mj = self._mj
        q = np.asarray(qpos, dtype=np.float64)
        if q.shape != (self.model.nq,):
            raise ValidationError(f"render: qpos shape {q.shape}, expected ({self.model.nq},)")
        self.data.qpos[:] = q
        mj.mj_forward(self.model, self.data)
        self.camera.lookat[:] = lookat if lookat is not None else (q[0], q[1], 0.9)
        self.renderer.update_scene(self.data, camera=self.camera)
        self.renderer.scene.flags[mj.mjtRndFlag.mjRND_REFLECTION] = 0  # the floor's mirror image: 3x the time
        if segments is not None:
            self._add_capsules(np.asarray(segments, dtype=np.float64), rgba, radius)
        return self.renderer.render().copy()

    def _add_capsules(self, segments: np.ndarray, rgba: Sequence[float], radius: float) -> None:
        mj = self._mj
        scn = self.renderer.scene
        for a, b in segments:
            if scn.ngeom >= scn.maxgeom or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
                break
            g = scn.geoms[scn.ngeom]
            mj.mjv_initGeom(g, mj.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                            np.asarray(rgba, dtype=np.float32))
            mj.mjv_connector(g, mj.mjtGeom.mjGEOM_CAPSULE, radius, a, b)
            scn.ngeom += 1

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self) -> "SimRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
