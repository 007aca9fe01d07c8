"""The root assist of the imitation environment (physaug.physics.assist): MotionAug's PD wrench against its closed
form and MuJoCo's own force application, a dropped humanoid held up by it, scale 0 as the physics of no assist, the
reward term, the schedule in training, the policy tracker's assist and the older ``residual_force`` spelling."""
from __future__ import annotations

import csv
import dataclasses

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from physaug import rotations as R
from physaug.errors import ValidationError
from physaug.humanoid import Retargeter, build_humanoid
from physaug.humanoid.mapping import ReferenceTrajectory
from physaug.physics.assist import AssistSchedule, assist_stats, map_residual_force
from physaug.physics.actuation import PPO_ACTUATION
from physaug.physics.env import ImitationEnv, pd_targets
from physaug.physics.ppo.stream import EnvSettings, StreamEnv

G = 9.81


@pytest.fixture(scope="module")
def hum():
    return build_humanoid(None)


@pytest.fixture(scope="module")
def kick_ref(hum, hdm_kick):
    return Retargeter(hum, hdm_kick.skeleton).to_reference(hdm_kick, fps=30.0)


def _env(hum, ref, n=1, *, nthread=1, **settings):
    env = StreamEnv(hum, ref, n, settings=EnvSettings(**settings), nthread=nthread, random_start=False)
    env.load(np.arange(n), [ref] * n)
    env.reset_idx(np.arange(n), np.zeros(n, dtype=int))
    return env


def _standing_ref(hum, frames=40) -> ReferenceTrajectory:
    q = np.repeat(hum.standing_qpos()[None], frames, axis=0)
    xpos, xquat = hum.fk(q)
    return ReferenceTrajectory(qpos=q, qvel=np.zeros((frames, 51)), fps=30.0, com=hum.com(q), xpos=xpos, xquat=xquat,
                               scale=1.0, offset=np.zeros(3))


def _displaced(ref, f=5):
    """The reference state at frame ``f`` with its root moved, turned and pushed."""
    q, v = ref.qpos[f].copy(), ref.qvel[f].copy()
    q[:3] += [0.12, -0.07, 0.05]
    q[3:7] = R.mul(R.from_rotvec(np.array([0.2, -0.35, 0.5])), q[3:7])
    v[:3] += [0.4, 0.3, -0.2]
    v[3:6] += [1.0, -0.5, 0.7]
    return q, v


def _mujoco_oracle(hum, m, qpos, qvel, rq, rv):
    """The root's generalised force of MotionAug's wrench by MuJoCo's own maths: its quaternion functions for the
    orientation error and angular velocities, ``mj_applyFT`` at the root body's centre of mass."""
    mass, h = float(hum.body_mass.sum()), float(hum.standing_qpos()[2])
    sf, st = mass / 45.0, mass * h * h / (45.0 * 0.87 ** 2)
    F = 200 * sf * (rq[:3] - qpos[:3]) + 100 * sf * (rv[:3] - qvel[:3])
    inv, err, ang = np.zeros(4), np.zeros(4), np.zeros(3)
    mujoco.mju_negQuat(inv, qpos[3:7])
    mujoco.mju_mulQuat(err, rq[3:7], inv)
    if err[0] < 0:
        err = -err
    mujoco.mju_quat2Vel(ang, err, 1.0)
    w, rw = np.zeros(3), np.zeros(3)
    mujoco.mju_rotVecQuat(w, qvel[3:6], qpos[3:7])
    mujoco.mju_rotVecQuat(rw, rv[3:6], rq[3:7])
    tau = 100 * st * ang + 10 * st * (rw - w)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(m, d)  # the body poses and the dofs' motion axes the Jacobian reads
    qfrc = np.zeros(m.nv)
    mujoco.mj_applyFT(m, d, F, tau, d.xipos[1].copy(), 1, qfrc)
    return qfrc, F, tau


def test_pd_wrench_is_the_closed_form_and_mujocos_applied_force(hum, kick_ref):
    """On a displaced root the applied generalised force is MotionAug's wrench (gains scaled by mass and by mass
    times pelvis height squared) as mj_applyFT puts it on the free joint; one control step with it is MuJoCo's step
    with the same wrench in xfrc_applied (the world force and torque at the root body's centre of mass); the sizes
    are |F| / (m g) and |tau| / (m g h); on the reference's own state the wrench is zero."""
    env = _env(hum, kick_ref, residual="pd")
    f = 5
    env.reset_idx(np.array([0]), np.array([f]))
    q, v = _displaced(kick_ref, f)
    env.sim.set_state(q[None], v[None], np.array([0]))
    m = env.sim.mjmodel
    want, F, tau = _mujoco_oracle(hum, m, q, v, kick_ref.qpos[f], kick_ref.qvel[f])
    assert np.abs(want[6:]).max() == 0.0  # only the root's dofs
    _, _, _, info = env.step(np.zeros((1, 45)))
    np.testing.assert_allclose(env.sim.qfrc_root[0], want[:6], rtol=1e-10, atol=1e-9)
    mass, h = float(hum.body_mass.sum()), float(hum.standing_qpos()[2])
    assert info["assist_force_bw"][0] == pytest.approx(np.linalg.norm(want[:3]) / (mass * G), rel=1e-9)
    assert info["assist_torque_bwh"][0] == pytest.approx(np.linalg.norm(want[3:6]) / (mass * G * h), rel=1e-9)
    np.testing.assert_array_equal(env.last_assist[0], [info["assist_force_bw"][0], info["assist_torque_bwh"][0]])
    assert info["assist_force_bw"][0] > 0.05  # a real pull
    # physics: with one physics step per control step, the step is MuJoCo's with the wrench in xfrc_applied
    one = _env(hum, kick_ref, residual="pd", actuation=dataclasses.replace(PPO_ACTUATION, sim_hz=30.0))
    one.reset_idx(np.array([0]), np.array([f]))
    one.sim.set_state(q[None], v[None], np.array([0]))
    one.step(np.zeros((1, 45)))
    m1 = one.sim.mjmodel
    d = mujoco.MjData(m1)
    d.qpos[:], d.qvel[:] = q, v
    d.ctrl[:] = pd_targets(kick_ref.qpos[f + 1], np.zeros(45))
    d.xfrc_applied[1] = np.concatenate([F, tau])
    mujoco.mj_step(m1, d)
    np.testing.assert_allclose(one.sim.qvel[0], d.qvel, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(one.sim.qpos[0], d.qpos, rtol=1e-9, atol=1e-11)
    one.close()
    # no error, no wrench
    env.reset_idx(np.array([0]), np.array([f]))
    env.step(np.zeros((1, 45)))
    np.testing.assert_allclose(env.sim.qfrc_root[0], 0.0, atol=1e-9)
    assert env.last_assist[0].max() < 1e-10
    env.close()


def test_pd_assist_holds_a_dropped_humanoid_up_and_none_lets_it_fall(hum):
    """A humanoid dropped from 15 cm above its standing reference, tilted 17 degrees forward, with the servos on
    the standing pose: without assist it falls (pelvis below 0.4 m within 1 s); with the PD assist its pelvis stays
    within 15 cm of the reference's height from 0.2 s on."""
    ref = _standing_ref(hum)
    h0 = ref.qpos[0, 2]
    heights = {}
    for mode in ("none", "pd"):
        env = _env(hum, ref, residual=mode)
        q = ref.qpos[0].copy()
        q[2] += 0.15
        q[3:7] = R.mul(R.from_rotvec(np.array([0.0, 0.3, 0.0])), q[3:7])
        env.sim.set_state(q[None], np.zeros((1, 51)), np.array([0]))
        hs = []
        for _ in range(30):
            env.step(np.zeros((1, env.act_dim)))
            hs.append(env.sim.qpos[0, 2])
        heights[mode] = np.array(hs)
        env.close()
    assert heights["none"].min() < 0.4
    assert np.abs(heights["pd"][6:] - h0).max() < 0.15


@pytest.mark.parametrize("mode,backend", [("pd", "serial"), ("pd", "rollout"), ("pd_scaled", "rollout"),
                                          ("pd_refine", "serial"), ("learned", "rollout")])
def test_scale_zero_is_the_physics_of_no_assist(hum, kick_ref, mode, backend):
    """At assist scale 0 every mode gives exactly the states of residual "none" for the same joint actions
    (whatever its own action components say); at scale 0.5 the applied force is half that at scale 1."""
    n = 3
    rng = np.random.default_rng(1)
    nthread = 2 if backend == "rollout" else 1
    plain = _env(hum, kick_ref, n, nthread=nthread)
    env = _env(hum, kick_ref, n, nthread=nthread, residual=mode, assist_scale=0.7)
    assert env.sim.backend == plain.sim.backend == backend
    env.set_assist_scale(0.0)
    extra = env.act_dim - 45
    for _ in range(8):
        a = 0.1 * rng.normal(size=(n, 45))
        plain.step(a)
        env.step(np.concatenate([a, rng.normal(size=(n, extra))], axis=1))
        np.testing.assert_array_equal(env.sim.state, plain.sim.state)
    assert env.last_assist.max() == 0.0
    one = _env(hum, kick_ref, n, residual=mode)
    half = _env(hum, kick_ref, n, residual=mode, assist_scale=0.5)
    q, v = _displaced(kick_ref, 0)
    a = np.concatenate([np.zeros((n, 45)), np.ones((n, extra))], axis=1)
    for e in (one, half):
        e.sim.set_state(np.repeat(q[None], n, 0), np.repeat(v[None], n, 0))
        e.step(a)
    np.testing.assert_allclose(half.sim.qfrc_root, 0.5 * one.sim.qfrc_root, rtol=1e-12)
    assert np.abs(one.sim.qfrc_root).max() > 1.0
    with pytest.raises(ValidationError, match="assist scale"):
        env.set_assist_scale(-1.0)
    for e in (plain, env, one, half):
        e.close()


def test_pd_scaled_coefficient_and_the_reward_term(hum, kick_ref):
    """pd_scaled's one extra action ``a`` scales the PD wrench by ``coef_max (1 + tanh a) / 2``; the reward is
    ``(1 - w) r_imitation + w exp(-0.01 |f|)`` with ``f`` the wrench in the units of MotionAug's 45 kg, 0.87 m
    humanoid, ``w`` 0.1 by default in the PD modes; "none" and "learned" keep the imitation reward alone."""
    q, v = _displaced(kick_ref, 0)
    mass, h = float(hum.body_mass.sum()), float(hum.standing_qpos()[2])
    out = {}
    for key, mode, kw, extra in (("pd", "pd", {}, []), ("w0", "pd", {"residual_reward_weight": 0.0}, []),
                                 ("scaled", "pd_scaled", {"residual_coef_max": 2.0}, [0.3]),
                                 ("none", "none", {}, []), ("learned", "learned", {}, [0.0] * 6)):
        e = _env(hum, kick_ref, residual=mode, **kw)
        e.sim.set_state(q[None], v[None], np.array([0]))
        r, _, _, _ = e.step(np.array([[0.0] * 45 + extra]))
        out[key] = (r[0], e.sim.qfrc_root[0].copy() if mode != "none" else None, e.sim.qpos[0].copy())
        e.close()
    np.testing.assert_allclose(out["scaled"][1], 2.0 * 0.5 * (1 + np.tanh(0.3)) * out["pd"][1], rtol=1e-12)
    f = out["pd"][1]
    fs = np.concatenate([f[:3] * 45.0 / mass, f[3:] * 45.0 * 0.87 ** 2 / (mass * h * h)])
    r_res = np.exp(-0.01 * np.linalg.norm(fs))
    assert 0.0 < r_res < 1.0
    assert out["pd"][0] == pytest.approx(0.9 * out["w0"][0] + 0.1 * r_res, rel=1e-12)
    np.testing.assert_array_equal(out["none"][2], out["learned"][2])  # a zero learned wrench: the same step
    assert out["none"][0] == out["learned"][0]


def test_imitation_env_takes_the_assist_too(hum, kick_ref):
    """The gymnasium env: its action space grows by the mode's components; the step's info carries the sizes."""
    env = ImitationEnv(hum, [kick_ref], residual="pd_refine", random_start=False)
    assert env.action_space.shape == (51,)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(51))
    assert info["assist_force_bw"] >= 0.0 and "assist_torque_bwh" in info
    assert ImitationEnv(hum, [kick_ref]).action_space.shape == (45,)


def test_assist_schedule_parses_and_interpolates():
    s = AssistSchedule.parse("linear:1:0")
    assert [s.scale(f) for f in (0.0, 0.25, 1.0, 2.0)] == [1.0, 0.75, 0.0, 0.0]
    assert AssistSchedule.parse("constant").scale(0.4) == 1.0 and AssistSchedule.parse("constant:0.3").scale(1) == 0.3
    for bad in ("linear:1", "ramp:1:0", "linear:a:0", "constant:-1", "linear:1:inf"):
        with pytest.raises(ValidationError, match="assist_schedule"):
            AssistSchedule.parse(bad)
    assert assist_stats(None) == {"residual_force_bw_mean": 0.0, "residual_force_bw_max": 0.0,
                                  "residual_torque_bwh_mean": 0.0, "residual_torque_bwh_max": 0.0}
    st = assist_stats(np.array([[0.1, 0.2], [0.3, 0.0]]))
    assert st["residual_force_bw_mean"] == pytest.approx(0.2) and st["residual_torque_bwh_max"] == 0.2


def test_training_applies_the_schedule_and_logs_the_assist(hum, kick_ref, hdm_kick, tmp_path):
    """A tiny run with the PD assist on a linear schedule 1 -> 0: each iteration's row has the scale the env ran
    under and the mean assist sizes; the policy file records the last scale, the tracker runs with it, and the
    correction's manifest row reports it."""
    from physaug.physics.ppo import PPOConfig, PPOTracker, TrainConfig, load_policy, train
    from physaug.physics.ppo.sources import ClipSource

    cfg = TrainConfig(n_envs=8, n_steps=16, nthread=1, hidden=(32, 32), pool_size=4, refresh=1, total_steps=3 * 128,
                      eval_every=10, ckpt_every=10, warmup_steps=2, ppo=PPOConfig(epochs=1, minibatch=64),
                      residual="pd", assist_schedule="linear:1:0",
                      actuation=dataclasses.replace(PPO_ACTUATION, sim_hz=240.0))
    train(ClipSource([kick_ref]), tmp_path, cfg, progress=False, tensorboard=False)
    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert [float(r["assist_scale"]) for r in rows] == pytest.approx([1.0, 2 / 3, 1 / 3])
    fb = [float(r["assist_force_bw"]) for r in rows]
    assert all(x > 0 for x in fb) and all(float(r["assist_torque_bwh"]) > 0 for r in rows)
    pol = load_policy(tmp_path / "policy.pt")
    assert pol.env.residual == "pd" and pol.env.assist_scale == pytest.approx(1 / 3)
    assert pol.env.residual_reward_weight is None and pol.ac.act_dim == 45
    t = PPOTracker(pol, hum, nthread=1)
    r = t.track(kick_ref)
    row = r.assist_row()
    assert r.info["residual"] == "pd" and r.info["assist_scale"] == pytest.approx(1 / 3)
    assert r.assist.shape == (len(r.qpos) - 1, 2)
    assert 0 < row["residual_force_bw_mean"] <= row["residual_force_bw_max"]
    # the same policy with its assist at 0 tracks exactly as without one
    t0 = PPOTracker(dataclasses.replace(pol, env=dataclasses.replace(pol.env, assist_scale=0.0)), hum, nthread=1)
    tn = PPOTracker(dataclasses.replace(pol, env=dataclasses.replace(pol.env, residual="none")), hum, nthread=1)
    a, b = t0.track(kick_ref), tn.track(kick_ref)
    np.testing.assert_array_equal(a.qpos, b.qpos)
    assert a.assist_row()["residual_force_bw_max"] == 0.0
    # physaug correct --method ppo: the row reports the policy's assist
    from physaug.correction.runner import correct_motion

    c = correct_motion(hdm_kick, method="ppo", policy=tmp_path / "policy.pt")
    assert c.row["residual_forces"] is True
    assert 0 < c.row["residual_force_bw_mean"] <= c.row["residual_force_bw_max"]
    assert 0 < c.row["residual_torque_bwh_mean"] <= c.row["residual_torque_bwh_max"]


def test_older_residual_force_spelling_still_loads(tmp_path):
    """``residual_force = true`` (configs and policy files before the modes) is residual "learned", false is "none";
    given beside a residual that disagrees, or not a bool, it is refused by name."""
    from physaug.physics.ppo.train import load_config

    def cfg(text):
        p = tmp_path / "c.toml"
        p.write_text(text)
        return load_config(p)

    assert cfg("residual_force = true\nresidual_scale = 50.0").residual == "learned"
    assert cfg("residual_force = false").residual == "none"
    assert cfg('residual = "pd_scaled"\nsim_hz = 240.0\nassist_schedule = "linear:1:0.2"').env_settings().assist_scale == 1.0
    for text, key in (('residual_force = true\nresidual = "pd"', "disagree"), ('residual = "pid"', "residual"),
                      ('assist_schedule = "down"', "assist_schedule")):
        with pytest.raises(ValidationError, match=rf"c\.toml: .*{key}"):
            cfg(text)
    s = EnvSettings.from_dict({"control_hz": 30.0, "sim_hz": 120.0, "residual_force": True, "residual_scale": 100.0})
    assert s.residual == "learned" and s.residual_force and s.to_dict()["residual"] == "learned"
    assert EnvSettings.from_dict(s.to_dict()) == s
    assert map_residual_force({"residual_force": False, "residual": "none"}, "x") == {"residual": "none"}
    with pytest.raises(ValidationError, match="residual_force must be bool"):
        EnvSettings.from_dict({"residual_force": 1})


def test_the_pd_modes_are_refused_below_240_hz(tmp_path, kick_ref):
    """The PD wrench is unstable at the 120-Hz physics of the default PPO config (benchmarks/assist_stability.py):
    a config, the API and train-policy refuse it in one line naming the rate, before anything is written."""
    import subprocess
    import sys
    from pathlib import Path

    from physaug.physics.ppo import TrainConfig, train
    from physaug.physics.ppo.sources import ClipSource
    from physaug.physics.ppo.train import load_config

    p = tmp_path / "c.toml"
    p.write_text('residual = "pd"\n')
    with pytest.raises(ValidationError, match=r"c\.toml: .*'pd' needs sim_hz >= 240 \(got 120"):
        load_config(p)
    p.write_text('residual = "pd"\nsim_hz = 240.0\n')
    assert load_config(p).residual == "pd"
    with pytest.raises(ValidationError, match="PPO config: residual 'pd_refine' needs sim_hz >= 240"):
        train(ClipSource([kick_ref]), tmp_path / "run", TrainConfig(residual="pd_refine"), progress=False)
    assert not (tmp_path / "run").exists()
    root = Path(__file__).resolve().parents[1]
    code = "import sys; from physaug.cli import main; sys.exit(main(sys.argv[1:]))"
    r = subprocess.run([sys.executable, "-c", code, "train-policy", "--source", "clips",
                        "data/sample/hdm05/HDM_bd_kickLFront1Reps_001_120.amc", "--residual", "pd",
                        "--out", str(tmp_path / "cli")], capture_output=True, text=True, cwd=root)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "needs sim_hz >= 240" in r.stderr and not (tmp_path / "cli").exists()
    assert load_config("hdm05_kick_240hz").actuation.sim_hz == 240.0  # the config the error names, by its name
