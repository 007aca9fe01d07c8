"""One actuation model for both trackers: the sampling corrector and the PPO environment drive the servos the
same way for the same ActuationConfig; the config's defaults, flat spelling and strict reading."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("mujoco")

from physaug import rotations as R
from physaug.errors import ValidationError
from physaug.humanoid import Retargeter, build_humanoid
from physaug.kinematics.fk import resample
from physaug.physics.actuation import CORRECTOR_ACTUATION, PPO_ACTUATION, ActuationConfig, feedforward_targets
from physaug.physics.env import pd_targets


def test_the_two_default_actuations():
    from physaug.physics.mpc import MPCConfig
    from physaug.physics.ppo.train import TrainConfig

    assert MPCConfig().actuation == CORRECTOR_ACTUATION == ActuationConfig()
    assert TrainConfig().actuation == PPO_ACTUATION
    c, p = CORRECTOR_ACTUATION, PPO_ACTUATION
    assert (c.sim_hz, c.feedforward, c.kv_cap, c.ctrl_ramp, c.reference_feet, c.ff_support) == (
        240.0, True, 1.0, True, "contact", "off")
    assert (p.sim_hz, p.feedforward, p.kv_cap, p.ctrl_ramp, p.reference_feet, p.ff_support) == (
        120.0, False, 0.0, False, "source", "off")
    assert c.nsub == 8 and p.nsub == 4


def test_flat_keys_map_onto_the_actuation_and_conflicts_are_refused():
    from physaug.physics.mpc import MPCConfig
    from physaug.physics.ppo.train import TrainConfig

    cfg = MPCConfig.from_dict({"sim_hz": 480.0, "samples": 4})
    assert cfg.actuation == dataclasses.replace(CORRECTOR_ACTUATION, sim_hz=480.0) and cfg.samples == 4
    assert MPCConfig.from_dict({"actuation": {"sim_hz": 480.0}, "samples": 4}) == cfg
    assert MPCConfig.from_dict(cfg.to_dict()) == cfg  # the flat record reads back to the same config
    assert cfg.replace(kv_cap=0.0).actuation.kv_cap == 0.0
    t = TrainConfig.from_dict({"sim_hz": 240.0, "n_envs": 4})
    assert t.actuation == dataclasses.replace(PPO_ACTUATION, sim_hz=240.0)
    assert TrainConfig.from_dict(t.to_dict()).actuation == t.actuation
    for bad, msg in (({"sim_hz": 250.0}, "multiple of control_hz"), ({"kv_cap": "1"}, "kv_cap must be float"),
                     ({"sim_hz": 480.0, "actuation": {"sim_hz": 240.0}}, "both flat and in the actuation table"),
                     ({"actuation": {"simhz": 240.0}}, "unknown actuation keys"), ({"ff_support": "all"}, "ff_support")):
        with pytest.raises(ValidationError, match=msg):
            MPCConfig.from_dict(bad)


def test_substep_goals_hold_or_ramp():
    ctrl = np.arange(3 * 45, dtype=float).reshape(3, 45)
    held = dataclasses.replace(CORRECTOR_ACTUATION, ctrl_ramp=False).substep_goals(ctrl)
    assert held.shape == (3, 8, 45) and np.all(held == ctrl[:, None])
    ramp = CORRECTOR_ACTUATION.substep_goals(ctrl)
    np.testing.assert_array_equal(ramp[0], np.broadcast_to(ctrl[0], (8, 45)))  # the first step holds
    np.testing.assert_allclose(ramp[1, 3], ctrl[0] + 0.5 * (ctrl[1] - ctrl[0]))  # half-way through step 1
    np.testing.assert_array_equal(ramp[:, -1], ctrl)  # each step ends on its goal


def _env_actions(ref_qpos, ctrl, ff=None):
    """``[T-1, 45]`` environment actions that reach servo goals ``ctrl [T-1, 45]`` (the inverse of
    ``pd_targets(ref(t+1), a) + ff(t+1)``)."""
    n = ctrl.shape[0]
    goal = ctrl - (0.0 if ff is None else ff[1:n + 1])
    rq = ref_qpos[1:n + 1, 7:].reshape(n, 15, 4)
    return R.to_rotvec(R.mul(R.conj(rq), R.from_rotvec(goal.reshape(n, 15, 3)))).reshape(n, 45)


@pytest.fixture(scope="module")
def kick_ref(hdm_kick):
    hum = build_humanoid(None)
    m = hdm_kick.replace(root_pos=hdm_kick.root_pos[:97], rotations=hdm_kick.rotations[:97])  # 0.8 s
    return hum, Retargeter(hum, m.skeleton).to_reference(resample(m, 30.0), feet="source")


@pytest.mark.parametrize("feedforward,kv_cap,ramp", [(True, 0.0, False), (False, 0.0, False), (True, 1.0, False),
                                                     (True, 1.0, True), (False, 0.0, True)])
def test_the_environment_replays_the_corrector_on_the_same_actuation(kick_ref, feedforward, kv_cap, ramp):
    """The oracle is the corrector's own simulated trajectory: the PPO environment with the same ActuationConfig,
    given the actions that reach the corrector's executed servo goals from its start state, must retrace it (with
    and without the feed-forward, the servos' kv capped, the goals ramped: the two trackers' servo code is
    separate, serial and mujoco.rollout backends)."""
    from physaug.physics.mpc import MPCConfig, MPCTracker
    from physaug.physics.ppo.stream import EnvSettings, StreamEnv

    hum, ref = kick_ref
    act = ActuationConfig(sim_hz=240.0, feedforward=feedforward, kv_cap=kv_cap, ctrl_ramp=ramp, reference_feet="source")
    tk = MPCTracker(hum, MPCConfig(actuation=act, samples=8, horizon=4, knots=2, start_on_floor=False))
    assert (tk.kd < hum.kd).any() == (kv_cap > 0)
    tr = tk.track(ref, seed=0)
    ff = feedforward_targets(tk.m, ref, hum.kp, tk.kd, 0.5) if feedforward else None
    tk.close()
    n = len(tr.qpos) - 1
    assert n >= 10 and tr.ctrl.shape == (n, 45)
    a = _env_actions(ref.qpos, tr.ctrl, ff)
    for nthread in ((1, 2) if ramp else (1,)):
        env = StreamEnv(hum, ref, 1, settings=EnvSettings(actuation=act, fall_tol=10.0, drift_tol=10.0),
                        nthread=nthread, random_start=False)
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
    # and a wrong convention (the goals taken as actions) does not
    assert np.abs(pd_targets(ref.qpos[1:n + 1], tr.ctrl) - tr.ctrl).max() > 1e-3


def test_ppo_tracker_scores_by_the_same_failure_criteria_as_the_mpc(kick_ref, tmp_path):
    """Oracle: MPCTracker.evaluate with the same criteria. The policy tracker's result is the tracking result type,
    its reward, body error and failed frame those of the sampling corrector's scoring of the same states."""
    import torch  # noqa: F401 - a policy file is a torch file

    from physaug.physics.mpc import MPCConfig, MPCTracker
    from physaug.physics.ppo.correct import PPOTracker, save_policy
    from physaug.physics.ppo.policy import ActorCritic
    from physaug.physics.ppo.stream import EnvSettings
    from physaug.physics.tracking import FailureCriteria, TrackResult

    hum, ref = kick_ref
    save_policy(tmp_path / "p.pt", ActorCritic(237, 45, (8,)), EnvSettings(), {"height": 1.70, "mass": 70.0})
    crit = FailureCriteria(error_limit=0.05)  # tight: the untrained policy fails somewhere
    pt = PPOTracker(tmp_path / "p.pt", hum, criteria=crit, nthread=1)
    r = pt.track(ref)
    pt.close()
    assert isinstance(r, TrackResult)
    mpc = MPCTracker(hum, MPCConfig(actuation=PPO_ACTUATION, error_limit=0.05))
    rew, err, fall = mpc.evaluate(r.qpos, r.qvel, ref)
    mpc.close()
    np.testing.assert_array_equal(r.reward, rew)
    np.testing.assert_array_equal(r.body_error, err)
    bad = fall | (err > 0.05)
    assert r.failed_frame == (int(np.argmax(bad)) if bad.any() else None) and not r.success
