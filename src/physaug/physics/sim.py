"""A small batched simulator interface over MuJoCo: N copies of one model, stepped together.

Everything above it (the imitation environments, the MPC corrector, PPO) talks
to :class:`Simulator` only: ``set_state``, ``step(ctrl, nsub)`` and the ``qpos`` /
``qvel`` arrays. Two backends give bit-identical results:

* ``"serial"``: ``mujoco.mj_step(m, d, nsub)`` on each ``MjData`` in turn;
* ``"rollout"``: one ``mujoco.rollout`` call on a persistent thread pool
  (``nthread`` threads, the GIL released) for the whole batch.

:class:`OffsetSimulator` adds per-environment servo-goal offsets (the feed-forward); :class:`ResidualSimulator` also
holds a generalised force on the free root over each step (``qfrc_applied[:6]``, the root assist of
:mod:`physaug.physics.assist`).

Each control interval starts from the physics state alone: the solver
warm-start is cleared (``rollout`` does not return it), so a rollout from a
stored state is reproducible bit for bit, whichever backend and batch size.
"""
from __future__ import annotations

import numpy as np

from physaug.errors import ValidationError


class MujocoWarnings:
    """Context manager: MuJoCo's warnings are counted instead of printed while it is active.

    MuJoCo prints each warning (e.g. "Nan, Inf or huge value in QACC ... The simulation is unstable", after which
    it resets that ``MjData``) to stdout; during PPO training that is hundreds of lines over the progress bar.
    Inside the block they go to ``count`` and ``last`` (the latest message); on exit the previous handler (or
    MuJoCo's default) is restored. The handler is process-wide; ``mujoco.rollout``'s threads call it too."""

    def __init__(self):
        self.count = 0
        self.last: str | None = None
        self._prev = None

    def _on_warning(self, msg: str) -> None:
        self.count += 1
        self.last = msg

    def __enter__(self) -> "MujocoWarnings":
        import mujoco

        self._prev = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(self._on_warning)
        return self

    def __exit__(self, *exc) -> None:
        import mujoco

        mujoco.set_mju_user_warning(self._prev)


class RolloutPoolOwner:
    """Owns a ``mujoco.rollout.Rollout`` thread pool in ``self._pool`` (or None) and closes it."""

    _pool = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def __del__(self):  # pragma: no cover
        try:
            self.close()
        except Exception:
            pass


class Simulator(RolloutPoolOwner):
    """``n`` humanoids (or any MuJoCo model) stepped with held controls, or ramped ones.

    Args:
        model: a :class:`~physaug.humanoid.mjcf.HumanoidModel` or a ``mujoco.MjModel``.
        n: batch size.
        nthread: threads for the ``rollout`` backend.
        backend: ``"serial"``, ``"rollout"`` or ``"auto"`` (rollout when ``nthread > 1``).
        timestep: override of the physics step (s).
        ctrl_ramp: over the ``nsub`` physics steps of a :meth:`step` the control moves linearly from the previous
            step's control to the new one (reaching it at the last substep), as the sampling corrector's
            ``ActuationConfig.ctrl_ramp``; the first step after :meth:`set_state` holds its control. Default: held.
    """

    def __init__(self, model, n: int = 1, *, nthread: int = 1, backend: str = "auto", timestep: float | None = None,
                 ctrl_ramp: bool = False):
        import mujoco

        self._mj = mujoco
        self.mjmodel = model.compile() if hasattr(model, "compile") else model
        if timestep is not None:
            self.mjmodel.opt.timestep = float(timestep)
        if n < 1:
            raise ValidationError(f"Simulator: n must be >= 1, got {n}")
        if backend == "auto":
            backend = "rollout" if nthread > 1 else "serial"
        if backend not in ("serial", "rollout"):
            raise ValidationError(f"Simulator: unknown backend {backend!r} (serial, rollout)")
        self.backend = backend
        self.n = int(n)
        self.nthread = max(1, int(nthread))
        m = self.mjmodel
        self.nq, self.nv, self.nu = m.nq, m.nv, m.nu
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.nstate = mujoco.mj_stateSize(m, self._spec)
        d0 = mujoco.MjData(m)
        s0 = np.empty(self.nstate)
        mujoco.mj_getState(m, d0, s0, self._spec)
        self.state = np.tile(s0, (self.n, 1))  #: [n, nstate] (time, qpos, qvel, ...)
        self._q = slice(1, 1 + self.nq)
        self._v = slice(1 + self.nq, 1 + self.nq + self.nv)
        if backend == "serial":
            self._datas = [mujoco.MjData(m) for _ in range(self.n)]
            self._pool = None
        else:
            from mujoco import rollout

            self._datas = [mujoco.MjData(m) for _ in range(self.nthread)]
            self._pool = rollout.Rollout(nthread=self.nthread)
        self._out: np.ndarray | None = None  #: [n, nsub, nstate] the last step's substep states
        self.ctrl_ramp = bool(ctrl_ramp)
        self._prev = np.zeros((self.n, self.nu))  # the last step's control (the ramp's start)
        self._hold = np.ones(self.n, dtype=bool)  # no previous control since the last set_state: hold

    @property
    def dt(self) -> float:
        return float(self.mjmodel.opt.timestep)

    @property
    def qpos(self) -> np.ndarray:
        """``[n, nq]`` (a view of the state; do not write)."""
        return self.state[:, self._q]

    @property
    def qvel(self) -> np.ndarray:
        return self.state[:, self._v]

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray, idx=None) -> None:
        """Set ``qpos [k, nq]``, ``qvel [k, nv]`` of environments ``idx`` (default all); time to 0."""
        idx = np.arange(self.n) if idx is None else np.asarray(idx)
        self.state[idx, 0] = 0.0
        self.state[idx, self._q] = qpos
        self.state[idx, self._v] = qvel
        if self.nstate > 1 + self.nq + self.nv:
            self.state[idx, 1 + self.nq + self.nv:] = 0.0
        self._hold[idx] = True

    def substep_controls(self, ctrl: np.ndarray, nsub: int) -> np.ndarray:
        """The controls of the next :meth:`step`'s substeps for ``ctrl [n, nu]``: ``[n, 1, nu]`` held, or with
        ``ctrl_ramp`` ``[n, nsub, nu]`` from the previous step's control (substep k at ``(k + 1) / nsub`` of the
        way). Records ``ctrl`` as the next ramp's start."""
        if not self.ctrl_ramp:
            return np.ascontiguousarray(ctrl)[:, None]
        start = np.where(self._hold[:, None], ctrl, self._prev)
        w = (np.arange(1, nsub + 1) / nsub)[None, :, None]
        out = start[:, None] + w * (ctrl - start)[:, None]
        self._prev[:] = ctrl
        self._hold[:] = False
        return out

    def _step_serial(self, sub: np.ndarray, nsub: int, prepare=None) -> None:
        """The serial backend: each environment's ``nsub`` physics steps with the substep controls ``sub``
        (:meth:`substep_controls`), each substep's state kept in ``_out``; ``prepare(i, d)`` sets anything else
        on environment ``i``'s data first."""
        mj, m, spec = self._mj, self.mjmodel, self._spec
        for i, d in enumerate(self._datas):
            mj.mj_setState(m, d, self.state[i], spec)
            d.qacc_warmstart[:] = 0.0
            if prepare is not None:
                prepare(i, d)
            for k in range(nsub):
                d.ctrl[:] = sub[i, min(k, sub.shape[1] - 1)]
                mj.mj_step(m, d)
                mj.mj_getState(m, d, self._out[i, k], spec)

    def _advance(self, sub: np.ndarray, nsub: int, *, control=None, control_spec=None, prepare=None) -> None:
        """``nsub`` physics steps of every environment with the substep controls ``sub``; ``control``: the
        rollout's control array instead of ``sub`` (read with ``control_spec``), ``prepare(i, d)`` its serial
        counterpart. Every substep's state is kept (:meth:`substep_qpos`)."""
        if self._out is None or self._out.shape[1] != nsub:
            self._out = np.empty((self.n, nsub, self.nstate))
        if self.backend == "serial":
            self._step_serial(sub, nsub, prepare)
        else:
            kw = {} if control_spec is None else {"control_spec": control_spec}
            self._pool.rollout([self.mjmodel] * self.n, self._datas, self.state, sub if control is None else control,
                               nstep=nsub, state=self._out, **kw)
        self.state[:] = self._out[:, -1]

    def substep_qpos(self) -> np.ndarray:
        """``[n, nsub, nq]``: the positions after each physics step of the last :meth:`step` (the last one is
        :attr:`qpos`)."""
        if self._out is None:
            raise ValidationError("Simulator.substep_qpos: no step taken yet")
        return self._out[:, :, self._q]

    def step(self, ctrl: np.ndarray, nsub: int) -> None:
        """Hold ``ctrl [n, nu]`` (or ramp to it: ``ctrl_ramp``) for ``nsub`` physics steps in every environment."""
        ctrl = np.asarray(ctrl, dtype=np.float64)
        if ctrl.shape != (self.n, self.nu):
            raise ValidationError(f"Simulator.step: ctrl shape {ctrl.shape}, expected {(self.n, self.nu)}")
        self._advance(self.substep_controls(ctrl, nsub), nsub)


RESIDUAL_DIM = 6  #: the free root joint's generalised force components (qfrc_applied[:6])


class OffsetSimulator(Simulator):
    """:class:`Simulator` that adds ``ctrl_offset [n, nu]`` (feed-forward servo-goal offsets) to every
    control it is given."""

    def __init__(self, model, n: int = 1, **kw):
        super().__init__(model, n, **kw)
        self.ctrl_offset = np.zeros((self.n, self.nu))

    def step(self, ctrl: np.ndarray, nsub: int) -> None:
        super().step(np.asarray(ctrl, dtype=np.float64) + self.ctrl_offset, nsub)


class ResidualSimulator(OffsetSimulator):
    """:class:`OffsetSimulator` that also applies generalised forces on the free root (``qfrc_applied[:6]``)."""

    def __init__(self, model, n: int = 1, **kw):
        super().__init__(model, n, **kw)
        import mujoco

        self.qfrc_root = np.zeros((self.n, RESIDUAL_DIM))
        self._cspec = int(mujoco.mjtState.mjSTATE_CTRL) | int(mujoco.mjtState.mjSTATE_QFRC_APPLIED)
        self._ctrl2 = np.zeros((self.n, 1, self.nu + self.nv))

    def step(self, ctrl: np.ndarray, nsub: int) -> None:
        ctrl = np.asarray(ctrl, dtype=np.float64) + self.ctrl_offset
        sub = self.substep_controls(ctrl, nsub)  # [n, 1 or nsub, nu]

        def root_force(i, d):
            d.qfrc_applied[:] = 0.0
            d.qfrc_applied[:RESIDUAL_DIM] = self.qfrc_root[i]

        if self._ctrl2.shape[1] != sub.shape[1]:
            self._ctrl2 = np.zeros((self.n, sub.shape[1], self.nu + self.nv))
        self._ctrl2[:, :, :self.nu] = sub
        self._ctrl2[:, :, self.nu:self.nu + RESIDUAL_DIM] = self.qfrc_root[:, None]
        self._advance(sub, nsub, control=self._ctrl2, control_spec=self._cspec, prepare=root_force)
