"""Behaviour cloning from the sampling corrector: the expert actions reproduce its servo goals and,
replayed in the imitation environment, its trajectory; cloning fits the demonstrations."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
torch = pytest.importorskip("torch")

from physaug import rotations as R
from physaug.errors import ValidationError
from physaug.humanoid import Retargeter, build_humanoid
from physaug.kinematics.fk import resample
from physaug.physics.env import pd_targets


def test_expert_actions_invert_the_environment_targets():
    from physaug.physics.ppo.bc import expert_actions

    rng = np.random.default_rng(0)
    T = 6
    ref = np.zeros((T, 67))
    ref[:, 3] = 1.0
    ref[:, 7:] = R.from_rotvec(rng.normal(size=(T, 15, 3)) * 0.6).reshape(T, 60)
    ctrl = rng.normal(size=(T - 1, 45)) * 0.7
    ff = rng.normal(size=(T, 45)) * 0.2
    for f in (None, ff):
        a = expert_actions(ref, ctrl, f)
        goal = pd_targets(ref[1:], a) + (0.0 if f is None else f[1:])
        np.testing.assert_allclose(goal, ctrl, atol=1e-12)
    with pytest.raises(ValidationError):
        expert_actions(ref[:3], ctrl)


@pytest.fixture(scope="module")
def kick_ref(hdm_kick):
    hum = build_humanoid(None)
    m = hdm_kick.replace(root_pos=hdm_kick.root_pos[:97], rotations=hdm_kick.rotations[:97])  # 0.8 s
    return hum, Retargeter(hum, m.skeleton).to_reference(resample(m, 30.0), feet="source")


@pytest.mark.parametrize("feedforward,kv_cap,ramp", [(True, 0.0, False), (False, 0.0, False), (True, 1.0, False),
                                                     (True, 1.0, True), (False, 0.0, True)])
def test_replayed_expert_actions_reproduce_the_corrector(kick_ref, feedforward, kv_cap, ramp):
    """The oracle is the corrector's own simulated trajectory: the environment, given the expert
    actions from the corrector's start state, must retrace it (also with the servos' kv capped in both, and
    with the servo goals ramped over each control step in both: the corrector's ramp and the environment's are
    separate code, serial and mujoco.rollout backends)."""
    from physaug.physics.correct.mpc import MPCTracker, feedforward_targets
    from physaug.physics.ppo.bc import expert_actions, mpc_config_for
    from physaug.physics.ppo.stream import StreamEnv

    hum, ref = kick_ref
    env_cfg = {"control_hz": 30.0, "sim_hz": 240.0, "ff_clip": 0.5, "feedforward": feedforward,
               "reference_feet": "source", "kv_cap": kv_cap, "ctrl_ramp": ramp}
    tk = MPCTracker(hum, mpc_config_for(env_cfg, samples=8, horizon=4, knots=2))
    assert (tk.kd < hum.kd).any() == (kv_cap > 0)
    tr = tk.track(ref, seed=0)
    ff = feedforward_targets(tk.m, ref, hum.kp, tk.kd, 0.5) if feedforward else None
    tk.close()
    n = len(tr.qpos) - 1
    assert n >= 10 and tr.ctrl.shape == (n, 45)
    a = expert_actions(ref.qpos, tr.ctrl, ff)
    for nthread in ((1, 2) if ramp else (1,)):
        env = StreamEnv(hum, ref, 1, control_hz=30.0, sim_hz=240.0, nthread=nthread, random_start=False,
                        feedforward=feedforward, fall_tol=10.0, drift_tol=10.0, kv_cap=kv_cap, ctrl_ramp=ramp)
        assert env.sim.backend == ("serial" if nthread == 1 else "rollout")
        env.load([0], [ref])
        env.reset_idx(np.array([0]), start=np.array([0]))
        err = []
        for t in range(10):
            env.step(a[t:t + 1])
            err.append(np.abs(env.sim.qpos[0] - tr.qpos[t + 1]).max())
        # a new episode starts afresh: its first goal is held, not ramped from the last episode's
        env.reset_idx(np.array([0]), start=np.array([0]))
        for t in range(3):
            env.step(a[t:t + 1])
            err.append(np.abs(env.sim.qpos[0] - tr.qpos[t + 1]).max())
        env.close()
        assert max(err) < 1e-6, nthread
    # the expert's servo goals are held or ramped as the environment's, and the other way is refused
    assert tk.cfg.ctrl_ramp is ramp
    with pytest.raises(ValidationError, match="ctrl_ramp"):
        mpc_config_for(env_cfg, ctrl_ramp=not ramp)
    assert tk.cfg.ff_support == env_cfg.get("ff_support", "off") == "off"
    with pytest.raises(ValidationError, match="ff_support 'feasible' differs from the environment's 'off'"):
        mpc_config_for(env_cfg, ff_support="feasible")
    # and a wrong convention (the goals taken as actions) does not
    assert np.abs(pd_targets(ref.qpos[1:n + 1], tr.ctrl) - tr.ctrl).max() > 1e-3


def test_collect_and_clone_fit_the_demonstrations(kick_ref):
    from physaug.physics.env import OBS_DIM
    from physaug.physics.ppo.bc import clone, collect
    from physaug.physics.ppo.policy import ActorCritic

    hum, ref = kick_ref
    env_cfg = {"control_hz": 30.0, "sim_hz": 240.0, "ff_clip": 0.5, "feedforward": True, "reference_feet": "source"}
    d = collect(hum, [ref], env_cfg, mpc_overrides={"samples": 8, "horizon": 4, "knots": 2})
    assert d.obs.shape[1] == OBS_DIM and d.obs.shape[0] == d.act.shape[0] == d.reward.shape[0] > 10
    assert d.summary()["motions"] == 1
    torch.manual_seed(0)
    ac = ActorCritic(OBS_DIM, 45, (64, 64))

    def mse():
        with torch.no_grad():
            return float(torch.mean((ac.mu(ac.norm(torch.as_tensor(d.obs))) - torch.as_tensor(d.act)) ** 2))

    before = mse()
    st = clone(ac, d, epochs=40, lr=3e-3, batch=64)
    after = mse()
    assert after < 0.5 * before and abs(after - st["loss_last"]) < 0.5 * st["loss_last"] + 1e-3
    # the normaliser was fitted on the demonstrations
    assert np.allclose(ac.norm.mean.numpy(), d.obs.mean(0), atol=1e-3)
    with pytest.raises(ValidationError):
        collect(hum, [ref], {**env_cfg, "residual_force": True})


# -- DAgger ---------------------------------------------------------------------------------------
_ENV = {"control_hz": 30.0, "sim_hz": 240.0, "ff_clip": 0.5, "feedforward": True, "reference_feet": "source"}
_SMALL = {"samples": 8, "horizon": 4, "knots": 2}


def test_max_steps_is_the_head_of_the_full_run(kick_ref):
    """The oracle: the uncut run with the same seed; its first k steps, bit for bit."""
    from physaug.physics.correct.mpc import MPCTracker
    from physaug.physics.ppo.bc import mpc_config_for

    hum, ref = kick_ref
    tk = MPCTracker(hum, mpc_config_for(_ENV, retries=0, fallback=None, **_SMALL))
    full = tk.track(ref, seed=5)
    head = tk.track(ref, seed=5, max_steps=4)
    tk.close()
    assert full.failed_frame is None or full.failed_frame > 4
    assert head.qpos.shape[0] == 5 and head.ctrl.shape == (4, 45) and not head.success
    np.testing.assert_array_equal(head.qpos, full.qpos[:5])
    np.testing.assert_array_equal(head.ctrl, full.ctrl[:4])
    assert head.physics_steps < full.physics_steps


def test_relabelled_actions_replay_the_corrector_from_a_visited_state(kick_ref):
    """The corrector plans from an off-reference state (the reference's frame-6 state with the pelvis
    turned 0.1 rad and pushed 3 cm); its label, stepped in the environment from that same state,
    must retrace the corrector's step, and the observation must be the environment's own."""
    from physaug.physics.ppo.bc import relabel, start_at
    from physaug.physics.ppo.stream import StreamEnv

    hum, ref = kick_ref
    t = 6
    q = ref.qpos[t].copy()
    q[0] += 0.03
    q[3:7] = R.mul(q[3:7], R.from_rotvec(np.array([0.0, 0.0, 0.1])))
    v = ref.qvel[t].copy()
    cut = start_at(ref, t, q, v)
    assert cut.n_frames == ref.n_frames - t
    np.testing.assert_array_equal(cut.qpos[0], q)
    np.testing.assert_array_equal(cut.qpos[1:], ref.qpos[t + 1:])
    assert len(cut.meta.get("contact", [])) in (0, cut.n_frames)
    with pytest.raises(ValidationError):
        start_at(ref, ref.n_frames - 1, q, v)
    upside = q.copy()
    upside[3:7] = R.mul(q[3:7], R.from_rotvec(np.array([np.pi / 2, 0.0, 0.0])))  # tipped over: fails at once
    d = relabel(hum, [ref], [(0, t, q, v), (0, t, upside, v)], _ENV, steps=2, mpc_overrides=_SMALL)
    assert d.act.shape == (2, 45) and d.obs.shape[0] == 2  # the tipped-over visit gives no pair
    assert (d.motions, d.successes) == (2, 1)
    env = StreamEnv(hum, ref, 1, control_hz=30.0, sim_hz=240.0, nthread=1, random_start=False,
                    feedforward=True, fall_tol=10.0, drift_tol=10.0)
    env.load([0], [ref])
    env.reset_idx(np.array([0]), start=np.array([t]))
    env.sim.set_state(q[None], v[None])
    np.testing.assert_allclose(env.obs()[0], d.obs[0], atol=1e-5)
    env.step(d.act[:1].astype(np.float64))
    np.testing.assert_allclose(env.obs()[0], d.obs[1], atol=1e-4)
    env.close()


def test_visited_states_stop_before_the_fall():
    from types import SimpleNamespace

    from physaug.physics.ppo.bc import visited_states

    q = np.arange(20 * 67, dtype=float).reshape(20, 67)
    v = np.zeros((20, 51))
    runs = [SimpleNamespace(qpos=q[:8], qvel=v[:8], fell_at=7), SimpleNamespace(qpos=q, qvel=v, fell_at=None)]
    vis = visited_states(runs, every=3)
    assert [(i, t) for i, t, _, _ in vis] == [(0, 0), (0, 3), (0, 6), (1, 0), (1, 3), (1, 6), (1, 9), (1, 12),
                                              (1, 15), (1, 18)]
    np.testing.assert_array_equal(vis[1][2], q[3])


def test_dagger_adds_the_policys_states_and_refits(kick_ref):
    from physaug.physics.env import OBS_DIM
    from physaug.physics.ppo.bc import collect, dagger
    from physaug.physics.ppo.policy import ActorCritic

    hum, ref = kick_ref
    d0 = collect(hum, [ref], _ENV, mpc_overrides=_SMALL)

    def make_ac():
        torch.manual_seed(0)
        return ActorCritic(OBS_DIM, 45, (32, 32))

    rows = []
    best, data, out = dagger(make_ac, hum, [ref], _ENV, demos=d0, rounds=1, every=4, steps=2, epochs=3,
                             mpc_overrides=_SMALL, eval_refs=[ref], report=rows.append)
    assert out == rows and [r["round"] for r in rows] == [0, 1]
    assert rows[0]["pairs"] == len(d0.act) < rows[1]["pairs"] == len(data.act)
    assert all(np.isfinite(r["heldout_mean_reward"]) for r in rows)
    assert best is not None


def test_environment_servo_cap_is_the_correctors(kick_ref):
    """The PPO environment's kv_cap gives its model the sampling corrector's servos at the same physics rate
    (kp untouched), the policy's environment settings record it, and a negative cap is refused."""
    from physaug.physics.correct.mpc import MPCConfig, MPCTracker
    from physaug.physics.ppo.stream import StreamEnv
    from physaug.physics.ppo.train import TrainConfig

    hum, ref = kick_ref
    tk = MPCTracker(hum, MPCConfig(samples=2, sim_hz=240.0, kv_cap=1.0))
    env = StreamEnv(hum, ref, 2, sim_hz=240.0, nthread=1, kv_cap=1.0)
    plain = StreamEnv(hum, ref, 2, sim_hz=240.0, nthread=1)
    try:
        np.testing.assert_allclose(env.sim.mjmodel.actuator_biasprm, tk.m.actuator_biasprm, rtol=1e-12)
        np.testing.assert_allclose(env.kd, tk.kd, rtol=1e-12)
        assert (env.kd < hum.kd).any()
        np.testing.assert_array_equal(env.sim.mjmodel.actuator_gainprm, plain.sim.mjmodel.actuator_gainprm)
        np.testing.assert_array_equal(plain.kd, hum.kd)  # 0 (the default): the model's servos
    finally:
        tk.close()
        env.close()
        plain.close()
    assert TrainConfig(kv_cap=1.0).env_dict()["kv_cap"] == 1.0
    with pytest.raises(ValidationError, match="kv_cap"):
        StreamEnv(hum, ref, 1, nthread=1, kv_cap=-1.0)
