"""The imitation environments: API, determinism, batching, termination."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
gym = pytest.importorskip("gymnasium")

from physaug import rotations as R
from physaug.errors import PhysaugError
from physaug.humanoid import Retargeter, build_humanoid
from physaug.physics.env import OBS_DIM, BatchedImitationEnv, ImitationEnv, pd_targets
from physaug.physics.sim import Simulator


@pytest.fixture(scope="module")
def setup(hdm_kick):
    hum = build_humanoid(hdm_kick.skeleton)
    ref = Retargeter(hum, hdm_kick.skeleton).to_reference(hdm_kick, fps=30.0)
    return hum, ref


def _rollout(env, seed, n=25):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(0.1 * rng.normal(size=45))
        out.append(np.r_[obs, r, term, trunc])
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs)
    return np.concatenate(out)


def test_spaces_and_reset_state(setup):
    hum, ref = setup
    env = ImitationEnv(hum, ref)
    assert env.observation_space.shape == (OBS_DIM,) and env.action_space.shape == (45,)
    obs, info = env.reset(seed=3)
    assert obs.shape == (OBS_DIM,)
    # the episode starts from the reference state at the chosen frame
    f = info["frame"]
    assert np.array_equal(env.qpos, ref.qpos[f]) and np.array_equal(env.qvel, ref.qvel[f])
    assert 0 <= f < ref.n_frames - 1
    assert env.core.nsub == 8


def test_same_seed_same_rollout_bit_for_bit(setup):
    hum, ref = setup
    a = _rollout(ImitationEnv(hum, ref), 7)
    b = _rollout(ImitationEnv(hum, ref), 7)
    c = _rollout(ImitationEnv(hum, ref), 8)
    assert np.array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_batched_matches_single_and_backends_agree(setup):
    hum, ref = setup
    N = 4
    rng = np.random.default_rng(0)
    acts = 0.1 * rng.normal(size=(6, N, 45))
    outs = []
    for nthread, backend in ((1, "serial"), (2, "rollout")):
        env = BatchedImitationEnv(hum, ref, N, nthread=nthread, backend=backend, random_start=False,
                                  max_episode_steps=100)
        obs, _ = env.reset(seed=1)
        rec = [obs]
        for a in acts:
            obs, r, term, trunc, info = env.step(a)
            rec += [obs, r[:, None]]
        env.close()
        outs.append(np.concatenate(rec, axis=1))
    assert np.array_equal(outs[0], outs[1])
    # each batch row equals the single environment fed the same actions
    single = ImitationEnv(hum, ref, random_start=False)
    single.reset(seed=1)
    for a in acts[:, 2]:
        obs, r, *_ = single.step(a)
    assert np.array_equal(obs, outs[0][2, -OBS_DIM - 1:-1])


def test_zero_action_tracks_reference_pose(setup):
    hum, ref = setup
    env = ImitationEnv(hum, ref, random_start=False)
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.zeros(45))
    assert r > 0.3 and not term
    # PD targets are the reference joint rotations for zero actions
    tgt = pd_targets(ref.qpos[1], np.zeros(45)).reshape(15, 3)
    assert np.allclose(R.from_rotvec(tgt) * np.sign(R.from_rotvec(tgt)[:, :1]),
                       ref.qpos[1, 7:].reshape(15, 4) * np.sign(ref.qpos[1, 7:].reshape(15, 4)[:, :1]), atol=1e-12)


def test_fall_terminates(setup):
    hum, ref = setup
    env = ImitationEnv(hum, ref, random_start=False, fall_tol=0.3)
    env.reset(seed=0)
    # knock the humanoid over: large constant actions
    for _ in range(60):
        obs, r, term, trunc, info = env.step(np.full(45, 1.5))
        if term or trunc:
            break
    assert term and (info["fell"] or info["drifted"])


def test_bad_config(setup):
    hum, ref = setup
    with pytest.raises(PhysaugError):
        ImitationEnv(hum, ref, control_hz=25.0, sim_hz=240.0)
    with pytest.raises(PhysaugError, match="fps"):
        ImitationEnv(hum, ref, control_hz=60.0, sim_hz=240.0)
    env = ImitationEnv(hum, ref)
    env.reset(seed=0)
    with pytest.raises(PhysaugError):
        env.step(np.full(45, np.nan))


def test_simulator_interface(setup):
    hum, _ = setup
    sim = Simulator(hum, 3)
    q0 = np.tile(hum.standing_qpos(), (3, 1))
    sim.set_state(q0, np.zeros((3, 51)))
    ctrl = np.tile(R.to_rotvec(q0[0, 7:].reshape(15, 4)).reshape(-1), (3, 1))
    sim.step(ctrl, 10)
    assert sim.qpos.shape == (3, 67) and np.allclose(sim.qpos[0], sim.qpos[2])
    assert sim.state[0, 0] == pytest.approx(10 * sim.dt)


def test_mujoco_warnings_are_counted_not_printed_and_the_handler_restored():
    import mujoco
    from mujoco import rollout

    from physaug.physics.sim import MujocoWarnings

    # a lone free ball, every copy started at an absurd speed: MuJoCo warns once per copy (bad qacc), resets it
    # to rest, and the ball then falls quietly: 8 copies, exactly 8 warnings
    m = mujoco.MjModel.from_xml_string('<mujoco><option timestep="0.01"/><worldbody><body><freejoint/>'
                                       '<geom size="0.1" mass="1"/></body></worldbody></mujoco>')
    d = mujoco.MjData(m)
    d.qvel[:] = 1e30
    kind = mujoco.mjtState.mjSTATE_FULLPHYSICS
    st = np.zeros(mujoco.mj_stateSize(m, kind))
    mujoco.mj_getState(m, d, st, kind)
    seen = []
    mujoco.set_mju_user_warning(seen.append)  # an outer handler, to be restored
    try:
        with MujocoWarnings() as w:
            with rollout.Rollout(nthread=2) as pool:
                pool.rollout([m] * 8, [mujoco.MjData(m) for _ in range(2)], np.tile(st, (8, 1)), None, nstep=5)
        assert w.count == 8 and "unstable" in w.last.lower()
        assert seen == []  # nothing reached the outer handler inside the block
        d2 = mujoco.MjData(m)
        d2.qvel[:] = 1e30
        mujoco.mj_step(m, d2)  # after the block the outer handler gets the warning again
        assert len(seen) == 1 and w.count == 8
    finally:
        mujoco.set_mju_user_warning(None)
