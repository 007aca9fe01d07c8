"""PPO imitation policies: the streaming env against the batched env, the residual root force, the VecEnv adapter,
end-to-end training (stable-baselines3's PPO), determinism, resume, the exported policy against the model,
correction."""
from __future__ import annotations

import dataclasses

import json
import math

import numpy as np
import pytest

pytest.importorskip("mujoco")
torch = pytest.importorskip("torch")

from physaug.humanoid import Retargeter, build_humanoid
from physaug.physics.env import BatchedImitationEnv
from physaug.physics.ppo import PPOConfig, TrainConfig, correct_with_policy, load_policy, train
from physaug.physics.ppo.sources import ClipSource, IKSource, MotionPool
from physaug.physics.actuation import ACTUATION_KEYS, PPO_ACTUATION
from physaug.physics.ppo.stream import EnvSettings, StreamEnv


# -- environment -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def setup(hdm_kick):
    hum = build_humanoid(None)
    ref = Retargeter(hum, hdm_kick.skeleton).to_reference(hdm_kick, fps=30.0)
    return hum, ref


def test_stream_env_equals_batched_env(setup):
    hum, ref = setup
    n = 6
    be = BatchedImitationEnv(hum, [ref], n, nthread=2, sim_hz=120.0)
    obs_b, info = be.reset(seed=3)
    se = _stream(hum, ref, n, nthread=2)
    se.load(np.arange(n), [ref] * n)
    se.reset_idx(np.arange(n), info["frame"])
    np.testing.assert_array_equal(se.obs(), obs_b)
    rng = np.random.default_rng(0)
    for _ in range(4):
        a = 0.05 * rng.normal(size=(n, 45))
        ob, rb, tb, trb, _ = be.step(a)
        rs, ts, trs, _ = se.step(a)
        if np.any(tb | trb):
            break
        np.testing.assert_array_equal(rs, rb)
        np.testing.assert_array_equal(se.obs(), ob)
    be.close()
    se.close()


def test_stream_env_slot_swap(setup, hdm_kick):
    hum, ref = setup
    short = Retargeter(hum, hdm_kick.skeleton).to_reference(hdm_kick.slice(0, 80) if hasattr(hdm_kick, "slice")
                                                            else hdm_kick, fps=30.0)
    se = _stream(hum, short, 2, nthread=1, random_start=False)
    se.load([1], [ref])  # a longer clip grows the buffers; slot 0 keeps its own
    se.reset_idx(np.arange(2))
    assert list(se.lengths) == [short.n_frames, ref.n_frames]
    np.testing.assert_array_equal(se.sim.qpos[1], ref.qpos[0])
    assert se.obs().shape == (2, 237)
    se.close()


def test_residual_force_zero_is_identical_and_nonzero_acts(setup):
    hum, ref = setup
    a = np.zeros((2, 45))
    plain = _stream(hum, ref, 2, nthread=1, random_start=False)
    resid = _stream(hum, ref, 2, nthread=1, random_start=False, residual="learned",
                      residual_scale=100.0)
    assert resid.act_dim == 51
    for e in (plain, resid):
        e.reset_idx(np.arange(2))
    extra = np.zeros((2, 6))
    extra[1, 2] = 5.0  # 500 N upwards on env 1
    for _ in range(3):
        plain.step(a)
        resid.step(np.concatenate([a, extra], axis=1))
    np.testing.assert_array_equal(resid.sim.qpos[0], plain.sim.qpos[0])
    assert resid.sim.qpos[1, 2] > plain.sim.qpos[1, 2] + 1e-3
    plain.close()
    resid.close()


def test_ik_source_makes_new_motions(setup, hdm_kick):
    from pathlib import Path

    from physaug.augment.ik import load_spec

    hum, _ = setup
    spec = load_spec(Path(__file__).resolve().parents[1] / "configs" / "ik" / "hdm05_kickLFront1Reps.toml")
    src = IKSource(hum, [hdm_kick], spec, seed=0, batch=2)
    a = src.sample(3)
    b = src.sample(1)
    assert len(a) == 3 and len(b) == 1 and src.made == 4
    assert all(r.fps == 30.0 for r in a + b)
    assert not np.allclose(a[0].qpos, a[1].qpos)
    pool = MotionPool(src, 4, seed=0)
    first = list(pool.ids)
    pool.refresh(2)
    assert pool.ids[:2] == [4, 5] and pool.ids[2:] == first[2:]


def _kick_spec():
    from pathlib import Path

    from physaug.augment.ik import load_spec

    return load_spec(Path(__file__).resolve().parents[1] / "configs" / "ik" / "hdm05_kickLFront1Reps.toml")


def test_ppo_config_refuses_values_of_the_wrong_type(tmp_path, sample_dir):
    """A TOML string where a switch or a number belongs is one error naming the file and the key (a string
    "false" would otherwise be taken as true); ints stand in for floats; a knob that no longer exists is refused
    by name."""
    from physaug.errors import ValidationError
    from physaug.physics.ppo.train import load_config

    def cfg(text):
        p = tmp_path / "c.toml"
        p.write_text(text)
        return p

    for text, key in (('ctrl_ramp = "false"', "ctrl_ramp"), ('kv_cap = "1"', "kv_cap"), ("total_steps = 1.5", "total_steps"),
                      ("residual_force = 1", "residual_force"), ("source_speed = [0.8, 1.0]", "source_speed is no longer a knob"),
                      ('reference_feet = 1', "reference_feet"), ('[ppo]\nlr = "3e-5"', "lr"), ("[ppo]\nepochs = 2.0", "epochs"),
                      ('reward_joints = "avg"', "reward_joints"), ("reward_joints = 16", "reward_joints"),
                      ("push_force = 100.0", "push_force"), ("obs_future = [3]", "obs_future")):
        with pytest.raises(ValidationError, match=rf"c\.toml: .*{key}"):
            load_config(cfg(text))
    with pytest.raises(ValidationError, match=r"\[ppo\]: unknown keys \['lrr'\]"):
        load_config(cfg("[ppo]\nlrr = 1e-4"))
    c = load_config(cfg("kv_cap = 1\npush_force = 0.0\nobs_future = []\n[ppo]\nlr = 1"))  # removed, at no-op values
    assert c.actuation.kv_cap == 1.0 and c.ppo.lr == 1.0


# -- training --------------------------------------------------------------------------------------
def _tiny(**kw):
    """A tiny TrainConfig; ``kw`` may name actuation fields too."""
    c = TrainConfig(n_envs=8, n_steps=16, nthread=1, hidden=(32, 32), pool_size=4, refresh=1, total_steps=3 * 128,
                    eval_every=1, ckpt_every=1, warmup_steps=4, ppo=PPOConfig(epochs=2, minibatch=64))
    act = {k: kw.pop(k) for k in list(kw) if k in ACTUATION_KEYS}
    c.actuation = dataclasses.replace(c.actuation, **act)
    for k, v in kw.items():
        setattr(c, k, v)
    return c


def _stream(hum, ref, n, *, nthread=1, random_start=True, backend="auto", residual="none",
            residual_scale=100.0, assist=None, **act):
    """A StreamEnv with PPO's actuation but for ``act``; ``assist``: more EnvSettings fields."""
    settings = EnvSettings(actuation=dataclasses.replace(PPO_ACTUATION, **act), residual=residual,
                           residual_scale=residual_scale, **(assist or {}))
    return StreamEnv(hum, ref, n, settings=settings, nthread=nthread, random_start=random_start, backend=backend)


def test_training_smoke_end_to_end(setup, tmp_path):
    hum, ref = setup
    s = train(ClipSource([ref]), tmp_path, _tiny(), eval_refs=[ref], progress=False)
    assert s["iterations"] == 3 and s["env_steps"] == 384
    for k in ("pi_loss", "v_loss", "approx_kl", "reward_per_step", "eval/mean_reward"):
        assert math.isfinite(s["last"][k]), k
    for f in ("ckpt.pt", "policy.pt", "best.pt", "progress.csv", "run.json", "summary.json"):
        assert (tmp_path / f).exists(), f
    assert any((tmp_path / "tb").iterdir())  # TensorBoard event file
    lines = (tmp_path / "progress.csv").read_text().splitlines()
    assert len(lines) == 4 and "eval/mean_reward" in lines[0]
    import csv

    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert all(int(r["sim_warnings"]) >= 0 for r in rows)  # MuJoCo's warnings counted per iteration
    assert s["sim_warnings"] == s["sim_warnings_warmup"] + sum(int(r["sim_warnings"]) for r in rows)


def test_training_counts_the_warm_ups_sim_warnings(setup, tmp_path):
    """A root force of 1e9 N per unit action blows every humanoid up in the observation warm-up: MuJoCo's
    warnings are counted there too (not printed), apart from the iteration rows, and its handler is restored."""
    import csv

    import mujoco

    hum, ref = setup
    before = mujoco.get_mju_user_warning()
    s = train(ClipSource([ref]), tmp_path, _tiny(total_steps=128, warmup_steps=4, residual="learned",
                                                 residual_scale=1e9), progress=False)
    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert s["sim_warnings_warmup"] >= 8  # each of the 8 humanoids, at least once
    assert s["sim_warnings"] == s["sim_warnings_warmup"] + sum(int(r["sim_warnings"]) for r in rows)
    assert mujoco.get_mju_user_warning() is before


def _params(path):
    return torch.load(path, map_location="cpu", weights_only=False)["state_dict"]


def test_training_is_deterministic_with_a_seed(setup, tmp_path):
    """Same seed, same policy, bit for bit; another seed, another policy; held-out evaluations (the exported
    policy tracking clips every iteration) do not change the training."""
    hum, ref = setup
    for name, seed, ev in (("a", 5, None), ("b", 5, None), ("c", 6, None), ("d", 5, [ref])):
        train(ClipSource([ref], seed=seed), tmp_path / name, _tiny(seed=seed, total_steps=2 * 128), eval_refs=ev,
              progress=False, tensorboard=False)
    pa, pb, pc, pd = (_params(tmp_path / k / "policy.pt") for k in "abcd")
    for k in pa:
        assert torch.equal(pa[k], pb[k]), k
        assert torch.equal(pa[k], pd[k]), k
    assert any(not torch.equal(pa[k], pc[k]) for k in pa if k.startswith("mu."))
    assert (tmp_path / "d" / "best.pt").exists() and not (tmp_path / "a" / "best.pt").exists()


def test_resume_after_a_kill(setup, tmp_path):
    """A rerun with a larger budget carries on from the checkpoint (the run's own config otherwise): its counters,
    weights, optimiser, observation statistics and generators. Its environments restart, so it is not bit-identical
    to an uninterrupted run, but two resumptions of the same checkpoint are."""
    import shutil

    hum, ref = setup
    train(ClipSource([ref]), tmp_path / "a", _tiny(total_steps=2 * 128), progress=False, tensorboard=False)
    p2 = _params(tmp_path / "a" / "ckpt.pt")
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    s = train(ClipSource([ref]), tmp_path / "a", _tiny(total_steps=4 * 128, seed=99), progress=False,
              tensorboard=False)
    assert s["iterations"] == 4 and s["env_steps"] == 512
    p4 = _params(tmp_path / "a" / "ckpt.pt")
    assert any(not torch.equal(p2[k], p4[k]) for k in p2 if k.startswith("mu."))
    rows = (tmp_path / "a" / "progress.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["1", "2", "3", "4"]
    assert [r.split(",")[1] for r in rows[1:]] == ["128", "256", "384", "512"]
    info = json.loads((tmp_path / "a" / "run.json").read_text())
    assert info["config"]["resumed"] is True and info["config"]["train"]["seed"] == 0  # the run's own seed
    train(ClipSource([ref]), tmp_path / "b", _tiny(total_steps=4 * 128), progress=False, tensorboard=False)
    pb = _params(tmp_path / "b" / "ckpt.pt")
    for k in p4:
        assert torch.equal(p4[k], pb[k]), k
    # the model itself, optimiser and all, resumed the same way
    ca, cb = (torch.load(tmp_path / d / "ckpt.pt", weights_only=False)["sb3"] for d in "ab")
    for k in ca["policy"]:
        assert torch.equal(ca["policy"][k], cb["policy"][k]), k
    assert ca["n_updates"] == cb["n_updates"] > 0


def test_a_run_killed_after_its_last_checkpoint_resumes_without_repeating_rows(setup, tmp_path):
    """Killed after logging iteration 3 but before its checkpoint: the rerun resumes at iteration 2's checkpoint and
    writes iteration 3 again, once."""
    import csv

    hum, ref = setup
    train(ClipSource([ref]), tmp_path, _tiny(total_steps=2 * 128), progress=False, tensorboard=False)
    ck2 = (tmp_path / "ckpt.pt").read_bytes()
    train(ClipSource([ref]), tmp_path, _tiny(total_steps=3 * 128), progress=False, tensorboard=False)
    third = list(csv.DictReader(open(tmp_path / "progress.csv")))[2]
    (tmp_path / "ckpt.pt").write_bytes(ck2)  # the kill: iteration 3's row written, its checkpoint not
    s = train(ClipSource([ref]), tmp_path, _tiny(total_steps=4 * 128), progress=False, tensorboard=False)
    assert s["iterations"] == 4
    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert [r["iteration"] for r in rows] == ["1", "2", "3", "4"]
    assert rows[2]["env_steps"] == third["env_steps"] == "384"


def test_a_checkpoint_of_the_earlier_trainer_is_refused_by_name_and_its_policy_still_loads(setup, tmp_path):
    """A ``ckpt.pt`` of the earlier trainer (its own PPO: optimiser and generator, no stable-baselines3 state) is one
    error naming the file and what to do, before anything is trained; the policy it holds still loads."""
    from physaug.errors import FormatError
    from physaug.physics.ppo.correct import FORMAT
    from physaug.physics.ppo.policy import ActorCritic

    hum, ref = setup
    ac = ActorCritic(237, 45, (32, 32))
    torch.save({"format": FORMAT, "ac_config": ac.config(), "state_dict": ac.state_dict(),
                "env": EnvSettings().to_dict(), "humanoid": {"height": 1.7, "mass": 70.0}, "meta": {},
                "optim": {}, "torch_gen": torch.Generator().get_state(), "iteration": 3, "env_steps": 384,
                "config": _tiny().to_dict()}, tmp_path / "ckpt.pt")
    with pytest.raises(FormatError, match=r"ckpt\.pt.*earlier trainer.*--fresh"):
        train(ClipSource([ref]), tmp_path, _tiny(), progress=False, tensorboard=False)
    assert not (tmp_path / "progress.csv").exists()
    pol = load_policy(tmp_path / "ckpt.pt")
    for k, v in ac.state_dict().items():
        assert torch.equal(pol.ac.state_dict()[k], v), k
    s = train(ClipSource([ref]), tmp_path, _tiny(total_steps=128), resume=False, progress=False, tensorboard=False)
    assert s["iterations"] == 1


def test_vec_env_restarts_episodes_from_the_pool(setup):
    """The adapter: a finished episode reports its last observation (``terminal_observation``; a fall is a
    termination, the clip's end a truncation) and restarts in its slot at step 0 with a motion of the pool; the
    rollout figures count what happened."""
    from physaug.physics.ppo.vecenv import StreamVecEnv

    hum, ref = setup
    pool = MotionPool(ClipSource([ref], seed=1), 3, seed=2)
    env = _stream(hum, ref, 6, nthread=1)
    env.seed(0)
    venv = StreamVecEnv(env, pool)
    obs = venv.reset()
    assert obs.shape == (6, 237) and obs.dtype == np.float32 and np.all(env.steps == 0)
    assert set(env.slot_id.tolist()) <= set(pool.ids)
    rng = np.random.default_rng(0)
    dones = trunc = falls = 0
    for _ in range(40):
        before = env.obs()
        steps_before = env.steps.copy()
        obs, r, done, infos = venv.step(rng.normal(0.0, 0.8, size=(6, 45)).astype(np.float32))
        for i in np.flatnonzero(done):
            assert infos[i]["terminal_observation"].shape == (237,)
            assert not np.array_equal(infos[i]["terminal_observation"], before[i])
            assert env.steps[i] == 0
            trunc += infos[i]["TimeLimit.truncated"]
            falls += not infos[i]["TimeLimit.truncated"]
        for i in np.flatnonzero(~done):
            assert "terminal_observation" not in infos[i] and env.steps[i] == steps_before[i] + 1
        np.testing.assert_array_equal(obs, env.obs().astype(np.float32))
        dones += int(done.sum())
    st = venv.take_stats()
    assert dones > 0 and falls > 0
    assert st["steps"] == 240 and st["episodes"] == dones and st["falls"] == falls
    assert venv.take_stats()["steps"] == 0
    venv.close()


def test_vec_env_reports_the_mean_root_assist_of_its_steps(setup):
    """The adapter's rollout figures: ``assist_force_bw`` and ``assist_torque_bwh`` are the means over its steps and
    environments of the PD wrench's sizes, recomputed here from each step's starting state and reference frame
    (episodes restarted by the adapter included); 0 without an assist; a new count after each ``take_stats``."""
    from physaug.physics.ppo.vecenv import StreamVecEnv

    hum, ref = setup
    pool = MotionPool(ClipSource([ref], seed=1), 3, seed=2)
    env = _stream(hum, ref, 4, nthread=1, residual="pd", assist={"assist_scale": 0.5})
    env.seed(0)
    venv = StreamVecEnv(env, pool)
    venv.reset()
    rng = np.random.default_rng(0)
    sizes = []
    for _ in range(30):
        qpos, qvel = env.sim.qpos.copy(), env.sim.qvel.copy()
        c, f = env.clip, env.frame
        F, tau = env.root_pd.wrench(qpos, qvel, env.ref_qpos[c, f], env.ref_qvel[c, f])
        sizes.append(env.root_pd.sizes(0.5 * env.root_pd.qfrc(qpos, F, tau)))
        venv.step(rng.normal(0.0, 0.5, size=(4, 45)).astype(np.float32))
    want = np.concatenate(sizes).mean(axis=0)
    st = venv.take_stats()
    assert want[0] > 0 and want[1] > 0
    assert st["assist_force_bw"] == pytest.approx(want[0], rel=1e-9)
    assert st["assist_torque_bwh"] == pytest.approx(want[1], rel=1e-9)
    venv.step(np.zeros((4, 45), dtype=np.float32))
    assert venv.take_stats()["assist_force_bw"] == pytest.approx(float(env.last_assist[:, 0].mean()), rel=1e-12)
    venv.close()
    plain = StreamVecEnv(_stream(hum, ref, 2, nthread=1), pool)
    plain.reset()
    plain.step(np.zeros((2, 45), dtype=np.float32))
    st = plain.take_stats()
    assert st["assist_force_bw"] == 0.0 and st["assist_torque_bwh"] == 0.0
    plain.close()


def test_exported_policy_acts_as_the_model(setup):
    """Oracle: stable-baselines3's deterministic action and value on an observation (normalised by VecNormalize)
    equal the exported ActorCritic's on the raw observation (its own normaliser), after a real update."""
    from physaug.physics.ppo import sb3
    from physaug.physics.ppo.vecenv import StreamVecEnv

    hum, ref = setup
    cfg = _tiny(ppo=PPOConfig(epochs=2, minibatch=64, vf_lr=1e-3))
    pool = MotionPool(ClipSource([ref]), cfg.pool_size, seed=1)
    env = StreamEnv(hum, ref, cfg.n_envs, settings=cfg.env_settings(), nthread=1)
    env.seed(0)
    venv = sb3.normalised(StreamVecEnv(env, pool), cfg.ppo.gamma)
    model = sb3.build_model(venv, cfg)
    lrs = [g["lr"] for g in model.policy.optimizer.param_groups]
    model.learn(cfg.n_envs * cfg.n_steps, log_interval=None, reset_num_timesteps=False)
    assert [g["lr"] for g in model.policy.optimizer.param_groups] == lrs == [pytest.approx(2e-4), pytest.approx(1e-3)]
    assert venv.obs_rms.count > 100
    with torch.no_grad():
        model.policy.action_net.weight.mul_(50.0)  # actions of order 1, not the initial 0.01 gain's
    ac = sb3.export_actor(model, venv, cfg.hidden)
    raw = env.obs()
    want, _ = model.predict(venv.normalize_obs(raw.astype(np.float32)), deterministic=True)
    got = np.clip(ac.act(raw, deterministic=True)[0], -np.pi, np.pi)
    assert np.abs(want).max() > 0.1
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)
    with torch.no_grad():
        v_want = model.policy.predict_values(torch.as_tensor(venv.normalize_obs(raw.astype(np.float32)))).numpy()
        v_got = ac.value(ac.norm(torch.as_tensor(raw, dtype=torch.float32))).numpy()
    np.testing.assert_allclose(v_got, v_want[:, 0], atol=1e-5, rtol=1e-5)
    np.testing.assert_array_equal(ac.log_std.detach().numpy(), model.policy.log_std.detach().numpy())
    venv.close()


def test_cli_correct_with_a_trained_policy(setup, tmp_path, sample_dir):
    """``physaug correct --method ppo --policy`` with a policy the trainer wrote: the corrected clip, its curves
    and its manifest row (the policy named, its own mean reward) on a bundled sample clip."""
    import json as _json

    from physaug.cli import main
    from physaug.io import load_motion

    hum, ref = setup
    train(ClipSource([ref]), tmp_path / "run", _tiny(total_steps=128), progress=False, tensorboard=False)
    clip = sample_dir / "hdm05" / "HDM_bd_kickLFront1Reps_001_120.amc"
    out = tmp_path / "corr"
    rc = main(["correct", str(clip), "--method", "ppo", "--policy", str(tmp_path / "run" / "policy.pt"),
               "--out", str(out), "--quiet"])
    (row,) = [_json.loads(x) for x in (out / "manifest.jsonl").read_text().splitlines()]
    assert rc == (0 if row["success"] else 1)
    assert row["method"] == "ppo" and row["policy"] == str(tmp_path / "run" / "policy.pt")
    assert 0.0 <= row["ppo_mean_reward"] <= 1.0
    m = load_motion(out / row["output"])
    assert m.n_frames == row["output_frames"] > 1
    assert row["output_simulated"] is True and row["output_fps"] == 120.0
    assert (out / row["curves"]).is_file()


def test_correct_with_policy(setup, tmp_path, hdm_kick):
    hum, ref = setup
    train(ClipSource([ref]), tmp_path, _tiny(total_steps=128), progress=False, tensorboard=False)
    pol = load_policy(tmp_path / "policy.pt")
    res = correct_with_policy(pol, [hdm_kick, hdm_kick])
    assert len(res) == 2
    r = res[0]
    assert r.motion.skeleton is hdm_kick.skeleton
    assert r.motion.fps == hdm_kick.fps == 120.0
    # every frame a simulated state: the physics steps (240 Hz) at the 120 Hz frame times, and the control-rate
    # states among them
    nsub = round(r.track.sim_hz / 30.0)
    assert r.track.qpos_sim.shape == ((len(r.track.qpos) - 1) * nsub + 1, 67)
    np.testing.assert_array_equal(r.track.qpos_sim[::nsub], r.track.qpos)
    assert r.motion.n_frames == min(hdm_kick.n_frames, (len(r.track.qpos_sim) - 1) // (nsub // 4) + 1)
    from physaug.humanoid import Retargeter

    rt = Retargeter(hum, hdm_kick.skeleton)
    sim = rt.to_motion(r.track.qpos_sim[::nsub // 4][:r.motion.n_frames], 120.0, offset=r.reference.offset,
                       like=hdm_kick.slice(0, r.motion.n_frames))
    np.testing.assert_allclose(r.motion.positions(), sim.positions(), atol=1e-9)
    assert r.meta["method"] == "ppo" and r.meta["residual_force"] is False
    assert 0.0 <= r.track.mean_reward <= 1.0 and np.isfinite(r.track.mpjpe_mm)
    np.testing.assert_array_equal(res[0].track.qpos, res[1].track.qpos)  # deterministic, batch rows agree
    # frame 0 is the reference's first state: the back-mapped motion starts where the input does,
    # every joint (the back map keeps the source's clavicles, toes and fingers)
    np.testing.assert_allclose(r.motion.positions()[0], hdm_kick.positions()[0], atol=1e-6)


def test_reference_feet_mode_travels_with_the_policy(setup, tmp_path, hdm_kick):
    """A policy trained on contact-mode references (flat stance feet) records the mode, and correcting
    with it tracks the retargeter's own contact reference (oracle: Retargeter.to_reference)."""
    from physaug.errors import ValidationError
    from physaug.kinematics.fk import resample

    hum, _ = setup
    src = ClipSource.from_motions(hum, [hdm_kick], feet="contact")
    assert src.refs[0].meta["feet"] == "contact" and "contact" in src.refs[0].meta
    with pytest.raises(ValidationError, match="feet"):
        ClipSource.from_motions(hum, [hdm_kick], feet="flat")
    train(src, tmp_path, _tiny(total_steps=128, reference_feet="contact"), progress=False, tensorboard=False)
    pol = load_policy(tmp_path / "policy.pt")
    assert pol.env.actuation.reference_feet == "contact"
    r = correct_with_policy(pol, hdm_kick)
    r = r[0] if isinstance(r, list) else r
    want = Retargeter(hum, hdm_kick.skeleton).to_reference(resample(hdm_kick, 30.0), feet="contact")
    np.testing.assert_array_equal(r.reference.qpos, want.qpos)
    plain = Retargeter(hum, hdm_kick.skeleton).to_reference(resample(hdm_kick, 30.0))
    assert not np.allclose(r.reference.qpos, plain.qpos)


def test_ctrl_ramp_travels_with_the_policy(setup, tmp_path, hdm_kick):
    """A policy trained with ramped servo goals records it, and correcting with it ramps them: the same weights
    with the setting flipped track differently (the ramp itself is checked against the sampling corrector's in
    tests/test_actuation.py)."""
    hum, ref = setup
    train(ClipSource([ref]), tmp_path, _tiny(total_steps=128, ctrl_ramp=True, sim_hz=240.0), progress=False,
          tensorboard=False)
    pol = load_policy(tmp_path / "policy.pt")
    assert pol.env.actuation.ctrl_ramp is True
    a = correct_with_policy(pol, hdm_kick)
    a = a[0] if isinstance(a, list) else a
    pol.env = dataclasses.replace(pol.env, actuation=dataclasses.replace(pol.env.actuation, ctrl_ramp=False))
    b = correct_with_policy(pol, hdm_kick)
    b = b[0] if isinstance(b, list) else b
    n = min(a.track.qpos.shape[0], b.track.qpos.shape[0])
    np.testing.assert_array_equal(a.track.qpos[:2], b.track.qpos[:2])  # the first step holds in both
    assert np.abs(a.track.qpos[2:n] - b.track.qpos[2:n]).max() > 1e-6


def test_reward_joints_travels_with_the_policy_and_tracking_reports_both_readings(setup, tmp_path):
    """A run trained on the joint-mean reward records it, evaluates in it and logs both readings; tracking gives
    each reading of the same run, checked against the reward recomputed from the tracked states; the reading
    changes the score, not the motion."""
    import csv

    from physaug.physics.ppo.correct import track
    from physaug.physics.rewards import humanoid_reward

    hum, ref = setup
    train(ClipSource([ref]), tmp_path, _tiny(total_steps=128, reward_joints="mean"), eval_refs=[ref],
          progress=False, tensorboard=False)
    pol = load_policy(tmp_path / "policy.pt")
    assert pol.env.reward_joints == "mean"
    row = list(csv.DictReader(open(tmp_path / "progress.csv")))[-1]
    assert float(row["eval/mean_reward"]) == pytest.approx(float(row["eval/mean_reward_mean"]))
    assert float(row["eval/mean_reward_mean"]) > float(row["eval/mean_reward_sum"])
    assert float(row["eval/no_fall"]) in (0.0, 1.0)
    (a,) = track(pol.ac, hum, [ref], pol.env)
    n = a.qpos.shape[0] - 1  # steps simulated (to a fall or the end); later steps count 0
    xpos, xmat = hum.fk_mat(a.qpos[1:])
    for j in ("sum", "mean"):
        want, _ = humanoid_reward(a.qpos[1:], a.qvel[1:], hum.com(a.qpos[1:], xpos, xmat), ref.qpos[1:n + 1],
                                  ref.qvel[1:n + 1], ref.com[1:n + 1], joints=j)
        assert a.readings[j] == pytest.approx(want.sum() / (ref.n_frames - 1), rel=1e-9, abs=1e-12), j
    assert a.mean_reward == pytest.approx(a.readings["mean"], rel=1e-12) and a.row()["mean_reward_sum"] == round(a.readings["sum"], 6)
    pol.env = dataclasses.replace(pol.env, reward_joints="sum")
    (b,) = track(pol.ac, hum, [ref], pol.env)
    np.testing.assert_array_equal(a.qpos, b.qpos)
    assert b.mean_reward == pytest.approx(a.readings["sum"], rel=1e-12) and b.readings == pytest.approx(a.readings)
    # a policy saved before the option (the flat settings of older files): the sum reading, as then
    old = {**pol.env.actuation.to_dict(), "fall_tol": 0.5, "drift_tol": 0.5, "residual_force": False,
           "residual_scale": 100.0}
    (c,) = track(pol.ac, hum, [ref], EnvSettings.from_dict(old))
    assert c.mean_reward == b.mean_reward
    # the training environment rewards in the run's reading: the first rollout (the same initial policy, seed and
    # states in both runs) earns more per step in the mean reading
    train(ClipSource([ref]), tmp_path / "sum", _tiny(total_steps=128), progress=False, tensorboard=False)
    first = [list(csv.DictReader(open(d / "progress.csv")))[0] for d in (tmp_path, tmp_path / "sum")]
    assert first[0]["episodes"] == first[1]["episodes"] and first[0]["falls"] == first[1]["falls"]
    assert float(first[0]["reward_per_step"]) > float(first[1]["reward_per_step"])


def test_load_policy_rejects_other_files(tmp_path):
    from physaug.errors import PhysaugError

    p = tmp_path / "x.pt"
    torch.save({"a": 1}, p)
    with pytest.raises(PhysaugError):
        load_policy(p)
    with pytest.raises(PhysaugError):
        load_policy(tmp_path / "missing.pt")


def test_policy_settings_travel_typed_and_older_flat_files_still_load(tmp_path):
    """A policy file keeps its environment as a table with the actuation inside, read back to the same
    EnvSettings; a file of the older flat form (the actuation's fields beside the others, the removed
    observation options at their no-op values, missing fields at PPO's defaults) loads onto the same fields; a
    removed option set to something else, or an unknown setting, is one error naming the file and the key."""
    from physaug.errors import FormatError
    from physaug.physics.ppo.correct import FORMAT, save_policy
    from physaug.physics.ppo.policy import ActorCritic

    ac = ActorCritic(237, 45, (8,))
    env = EnvSettings(actuation=dataclasses.replace(PPO_ACTUATION, sim_hz=240.0, kv_cap=1.0, ctrl_ramp=True),
                      reward_joints="mean")
    save_policy(tmp_path / "new.pt", ac, env, {"height": 1.7, "mass": 70.0})
    raw = torch.load(tmp_path / "new.pt", weights_only=False)["env"]
    assert raw["actuation"]["kv_cap"] == 1.0 and "kv_cap" not in raw
    assert load_policy(tmp_path / "new.pt").env == env

    def old_file(name, **env_d):
        torch.save({"format": FORMAT, "ac_config": ac.config(), "state_dict": ac.state_dict(), "env": env_d,
                    "humanoid": {"height": 1.7, "mass": 70.0}, "meta": {}}, tmp_path / name)
        return tmp_path / name

    flat = {"control_hz": 30.0, "sim_hz": 240.0, "fall_tol": 0.5, "drift_tol": 0.5, "residual_force": False,
            "residual_scale": 100.0, "feedforward": False, "ff_clip": 0.5, "reference_feet": "source", "kv_cap": 1.0,
            "ff_support": "off", "ctrl_ramp": True, "obs_future": [], "obs_phase": True, "obs_error": False,
            "reward_joints": "mean"}
    assert load_policy(old_file("flat.pt", **flat)).env == env
    assert load_policy(old_file("oldest.pt", control_hz=30.0, sim_hz=120.0)).env == EnvSettings()
    for bad, key in (({"obs_future": [3, 6]}, "obs_future"), ({"kv_capp": 1.0}, "kv_capp"),
                     ({"ctrl_ramp": "yes"}, "ctrl_ramp")):
        with pytest.raises(FormatError, match=rf"bad\.pt.*{key}"):
            load_policy(old_file("bad.pt", **{**flat, **bad}))


def test_feedforward_offsets(setup):
    hum, ref = setup
    from physaug.physics.actuation import feedforward_targets
    from physaug.physics.env import pd_targets

    plain = _stream(hum, ref, 1, nthread=1, random_start=False)
    zero = _stream(hum, ref, 1, nthread=1, random_start=False, feedforward=True, ff_clip=0.0)
    ff = _stream(hum, ref, 1, nthread=1, random_start=False, feedforward=True)
    manual = _stream(hum, ref, 1, nthread=1, random_start=False)
    off = feedforward_targets(ff.sim.mjmodel, ref, hum.kp, hum.kd, 0.5)
    for e in (plain, zero, ff, manual):
        e.load([0], [ref])
        e.reset_idx(np.array([0]))
    a = np.zeros((1, 45))
    for t in range(3):
        plain.step(a)
        zero.step(a)
        ff.step(a)
        # the oracle: the servo goal itself moved by the offset of the frame aimed at
        manual.sim.step(pd_targets(ref.qpos[t + 1][None], a) + off[t + 1][None], manual.nsub)
    np.testing.assert_array_equal(zero.sim.qpos, plain.sim.qpos)  # clamped to 0: no change
    np.testing.assert_allclose(ff.sim.qpos, manual.sim.qpos, atol=1e-12)
    assert np.abs(ff.sim.qpos - plain.sim.qpos).max() > 1e-4


def test_feedforward_support_offsets(setup, hdm_kick):
    """ff_support: the environment steps with the supported feed-forward of the frame aimed at (the oracle:
    ``feedforward_targets`` with the reference's contact labels, the servo goals set by hand); a reference without
    contact labels is refused by name."""
    hum, ref = setup
    from physaug.errors import ValidationError
    from physaug.physics.actuation import feedforward_targets
    from physaug.physics.env import pd_targets

    cref = Retargeter(hum, hdm_kick.skeleton).to_reference(hdm_kick, fps=30.0, feet="contact")
    sup = _stream(hum, cref, 1, nthread=1, random_start=False, feedforward=True,
                    ff_support="feasible")
    manual = _stream(hum, cref, 1, nthread=1, random_start=False)
    plain = feedforward_targets(sup.sim.mjmodel, cref, hum.kp, hum.kd, 0.5)
    off = feedforward_targets(sup.sim.mjmodel, cref, hum.kp, hum.kd, 0.5, contact=cref.meta["contact"],
                              support="feasible")
    assert np.abs(off - plain).max() > 0.01
    for e in (sup, manual):
        e.load([0], [cref])
        e.reset_idx(np.array([0]))
    a = np.zeros((1, 45))
    for t in range(3):
        sup.step(a)
        manual.sim.step(pd_targets(cref.qpos[t + 1][None], a) + off[t + 1][None], manual.nsub)
    np.testing.assert_allclose(sup.sim.qpos, manual.sim.qpos, atol=1e-12)
    env = _stream(hum, cref, 1, nthread=1, random_start=False, feedforward=True, ff_support="full")
    with pytest.raises(ValidationError, match="needs the reference's contact labels"):
        env.load([0], [ref])
    env.close()
    with pytest.raises(ValidationError, match="ff_support"):
        _stream(hum, ref, 1, nthread=1, feedforward=True, ff_support="yes")


def test_ppo_tracker_gives_the_mpc_result_structure(setup, tmp_path):
    hum, ref = setup
    from physaug.physics.tracking import TrackResult as MPCTrackResult
    from physaug.physics.ppo import PPOTracker

    train(ClipSource([ref]), tmp_path, _tiny(total_steps=128, feedforward=True), progress=False, tensorboard=False)
    t = PPOTracker(tmp_path / "policy.pt", hum, nthread=1)
    r = t.track(ref)
    t.close()
    assert isinstance(r, MPCTrackResult)
    n = len(r.qpos)
    assert r.reward.shape == (n,) and r.body_error.shape == (n,) and r.qvel.shape == (n, 51)
    assert r.success == (r.failed_frame is None and n == ref.n_frames)
    assert r.info["method"] == "ppo" and r.info["residual_force"] is False and r.info["feedforward"] is True
    # the states after every physics step, the control steps among them (the runner writes from these)
    nsub = t.policy.env.actuation.nsub
    assert r.qpos_sim.shape == ((n - 1) * nsub + 1, 67) and r.sim_hz == t.policy.env.actuation.sim_hz
    np.testing.assert_array_equal(r.qpos_sim[::nsub], r.qpos)


@pytest.mark.parametrize("name", ["hdm05_kick.toml", "hdm05_kick_240hz.toml", "hdm05_kick_ramp.toml",
                                  "hdm05_kick_pd.toml"])
def test_shipped_configs_load(name):
    """The shipped PPO configs parse into TrainConfig, differ only where they say (the physics rate; the ramp
    config also the corrector's servo settings)."""
    from pathlib import Path

    from physaug.physics.ppo.train import load_config

    d = Path(__file__).resolve().parents[1] / "configs" / "ppo"
    c = load_config(d / name)
    base = load_config(d / "hdm05_kick.toml")
    assert c.actuation.sim_hz / c.actuation.control_hz == c.actuation.nsub

    def flat(cfg):
        return {**cfg.actuation.to_dict(), **{k: v for k, v in cfg.to_dict().items() if k != "actuation"}}

    a, b = flat(c), flat(base)
    ramp = {"kv_cap": 1.0, "ctrl_ramp": True, "reference_feet": "contact", "ff_support": "feasible"}
    pd = {"residual": "pd", "reward_joints": "mean", "torch_threads": 1,
          "total_steps": 8_000_000}  # the shipped kick policy's run: the PD assist at full gain
    if "pd" in name:
        assert {k for k in a if a[k] != b[k]} == {"sim_hz"} | set(ramp) | set(pd)
        assert all(a[k] == v for k, v in {**ramp, **pd}.items())
    elif "ramp" in name:
        assert {k for k in a if a[k] != b[k]} == {"sim_hz"} | set(ramp) and all(a[k] == v for k, v in ramp.items())
    else:
        assert {k for k in a if a[k] != b[k]} <= {"sim_hz"}
    assert c.actuation.sim_hz == (240.0 if ("240" in name or "ramp" in name or "pd" in name) else 120.0)


def test_train_rejects_a_source_of_the_other_feet_mode(setup, tmp_path, hdm_kick):
    """A contact-mode source with a config that says "source" (or the reverse) is refused before training."""
    from physaug.errors import ValidationError

    hum, ref = setup
    with pytest.raises(ValidationError, match="reference_feet"):
        train(ClipSource.from_motions(hum, [hdm_kick], feet="contact"), tmp_path / "a", _tiny(), progress=False)
    with pytest.raises(ValidationError, match="reference_feet"):
        train(ClipSource([ref]), tmp_path / "b", _tiny(reference_feet="contact"), progress=False)
    assert not (tmp_path / "a" / "ckpt.pt").exists() and not (tmp_path / "b" / "ckpt.pt").exists()


# -- the CVAE motion source, with a really trained (tiny) CVAE -------------------------------------
@pytest.fixture(scope="module")
def tiny_cvae(sample_dir, tmp_path_factory):
    from physaug.augment.cvae.train import load_config as cvae_config
    from physaug.augment.cvae.train import train as train_cvae
    from physaug.io.datasets import scan

    clips = scan(sample_dir / "hdm05", classes=["kickLFront1Reps"])
    return train_cvae(clips, ["kickLFront1Reps"], cvae_config("tiny"), tmp_path_factory.mktemp("cvae"),
                      progress=False)


def test_cvae_source_retargets_the_samplers_motions(setup, tiny_cvae):
    from physaug.augment.cvae.sample import generate, load_model
    from physaug.errors import ValidationError
    from physaug.physics.ppo.sources import CVAESource

    hum, _ = setup
    src = CVAESource(hum, tiny_cvae, "kickLFront1Reps", seed=3, batch=2)
    a = src.sample(3)  # two calls of the sampler: 2 + 1 motions
    assert len(a) == 3 and src.state() == {"calls": 2} and all(r.fps == 30.0 for r in a)
    assert not np.allclose(a[0].qpos, a[1].qpos) and not np.allclose(a[2].qpos, a[0].qpos)
    # oracle: the sampler itself with the documented per-call seed, retargeted by hand
    bundle = load_model(tiny_cvae)
    want = generate(bundle, "kickLFront1Reps", 2, seed=3 * 1_000_003 + 0)
    for r, m in zip(a[:2], want):
        ref = Retargeter(hum, m.skeleton).to_reference(m, fps=30.0)
        np.testing.assert_allclose(r.qpos, ref.qpos, atol=1e-12)
    # a resumed source carries on with the same stream; another seed gives other motions
    more = src.sample(1)
    again = CVAESource(hum, tiny_cvae, "kickLFront1Reps", seed=3, batch=2)
    again.set_state({"calls": 2})
    np.testing.assert_array_equal(again.sample(1)[0].qpos, more[0].qpos)
    other = CVAESource(hum, tiny_cvae, "kickLFront1Reps", seed=4, batch=2).sample(1)[0]
    assert not np.allclose(other.qpos, a[0].qpos)
    assert src.describe()["kind"] == "cvae" and src.describe()["label"] == "kickLFront1Reps"
    with pytest.raises(ValidationError, match="walk"):
        CVAESource(hum, tiny_cvae, "walk").sample(1)


_TINY_TOML = """
n_envs = 8
n_steps = 16
nthread = 1
hidden = [32, 32]
pool_size = 4
refresh = 1
total_steps = 256
eval_every = 1
ckpt_every = 1
warmup_steps = 4
[ppo]
epochs = 2
minibatch = 64
"""


def test_cli_train_policy_from_a_cvae(tmp_path, tiny_cvae, sample_dir):
    import json

    from physaug.cli import main
    from physaug.errors import ValidationError
    from physaug.physics.ppo.sources import CVAESource

    cfg = tmp_path / "tiny.toml"
    cfg.write_text(_TINY_TOML)
    kick = sample_dir / "hdm05" / "HDM_bd_kickLFront1Reps_001_120.amc"
    out = tmp_path / "run"
    args = ["train-policy", "--source", "cvae", "--cvae", str(tiny_cvae), "--label", "kickLFront1Reps",
            "--config", str(cfg), "--out", str(out), "--eval", str(kick), "--no-progress"]
    assert main(args) == 0
    for f in ("policy.pt", "best.pt", "ckpt.pt", "progress.csv", "run.json"):
        assert (out / f).is_file(), f
    info = json.loads((out / "run.json").read_text())
    src = info["config"]["source"]  # the source is recorded next to the output
    assert src["kind"] == "cvae" and src["model"] == str(tiny_cvae) and src["label"] == "kickLFront1Reps"
    rows = (out / "progress.csv").read_text().splitlines()
    assert len(rows) == 3  # header + 256 / (8 x 16) iterations
    # a missing label or model is one error, nothing trained
    assert main(["train-policy", "--source", "cvae", "--cvae", str(tiny_cvae), "--config", str(cfg),
                 "--out", str(tmp_path / "bad")]) == 1
    assert not (tmp_path / "bad" / "policy.pt").exists()
    assert main(["train-policy", "--source", "cvae", "--cvae", str(tmp_path / "nope.pt"), "--label", "x",
                 "--config", str(cfg), "--out", str(tmp_path / "bad2")]) == 1
    # a label the model was not trained on is refused before anything is written (run.json included)
    assert main(["train-policy", "--source", "cvae", "--cvae", str(tiny_cvae), "--label", "grabHighR",
                 "--config", str(cfg), "--out", str(tmp_path / "bad3")]) == 1
    assert not (tmp_path / "bad3").exists()
    with pytest.raises(ValidationError, match="grabHighR.*not one the model was trained on"):
        CVAESource(build_humanoid(None), tiny_cvae, "grabHighR")


def test_mixed_source_splits_each_call_among_its_sources(setup, tiny_cvae, sample_dir):
    """``--source ik+cvae``: each call's motions split evenly (the first source takes the remainder), each part
    what its source alone makes (oracle: fresh sources with the same seeds), the state a round trip."""
    from physaug.augment.ik import load_spec
    from physaug.errors import ValidationError
    from physaug.io import load_motion
    from physaug.physics.ppo.sources import CVAESource, IKSource, MixedSource
    from physaug.resources import find_config

    hum, _ = setup
    kick = load_motion(sample_dir / "hdm05" / "HDM_bd_kickLFront1Reps_001_120.amc")
    spec = load_spec(find_config("hdm05_kickLFront1Reps", "ik"))

    def parts():
        return [IKSource(hum, [kick], spec, seed=2), CVAESource(hum, tiny_cvae, "kickLFront1Reps", seed=2, batch=4)]

    mix = MixedSource(parts())
    got = mix.sample(5)
    ik, cv = parts()
    want = ik.sample(3) + cv.sample(2)
    assert len(got) == 5
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a.qpos, b.qpos)
    st = mix.state()
    nxt = mix.sample(2)
    again = MixedSource(parts())
    again.set_state(st)
    for a, b in zip(again.sample(2), nxt):
        np.testing.assert_array_equal(a.qpos, b.qpos)
    assert [d["kind"] for d in mix.describe()["sources"]] == ["ik", "cvae"]
    with pytest.raises(ValidationError, match="different reference feet"):
        MixedSource([IKSource(hum, [kick], spec, feet="contact"), CVAESource(hum, tiny_cvae, "kickLFront1Reps")])


def test_cli_train_policy_from_ik_and_cvae(tmp_path, tiny_cvae, sample_dir):
    import json

    from physaug.cli import main

    cfg = tmp_path / "tiny.toml"
    cfg.write_text(_TINY_TOML)
    kick = sample_dir / "hdm05" / "HDM_bd_kickLFront1Reps_001_120.amc"
    base = ["train-policy", "--source", "ik+cvae", "--spec", "hdm05_kickLFront1Reps", "--config", str(cfg), "-q"]
    assert main(base + ["--cvae", str(tiny_cvae), "--label", "kickLFront1Reps", "--out", str(tmp_path / "run"),
                        str(kick)]) == 0
    src = json.loads((tmp_path / "run" / "run.json").read_text())["config"]["source"]
    assert src["kind"] == "mixed" and [s["kind"] for s in src["sources"]] == ["ik", "cvae"]
    # either half missing is one error, nothing trained
    assert main(base + ["--out", str(tmp_path / "bad"), str(kick)]) == 1
    assert main(base + ["--cvae", str(tiny_cvae), "--label", "kickLFront1Reps", "--out", str(tmp_path / "bad2")]) == 1
    assert not (tmp_path / "bad" / "policy.pt").exists() and not (tmp_path / "bad2" / "policy.pt").exists()


def test_the_shipped_kick_policy_corrects_by_name(tmp_path, sample_dir):
    """``physaug correct --method ppo --policy hdm05_kick``: the shipped policy found by name, its assist reported
    per clip as the per-step sizes of its own tracking (oracle: the policy tracked directly), its training record
    beside it; an unknown name is one error listing the shipped ones."""
    import json as _json

    from physaug.cli import main
    from physaug.errors import ValidationError
    from physaug.resources import find_policy, models_dir

    path = find_policy("hdm05_kick")
    assert path == models_dir() / "hdm05_kick.pt"
    for f in ("hdm05_kick_run.json", "hdm05_kick_progress.csv"):  # how it was trained, beside it
        assert (models_dir() / f).is_file(), f
    assert path.stat().st_size < 8 * 2 ** 20
    pol = load_policy("hdm05_kick")
    assert pol.env.residual == "pd" and pol.env.actuation.sim_hz >= 240
    clip = sample_dir / "hdm05" / "HDM_bd_kickLFront1Reps_001_120.amc"
    out = tmp_path / "corr"
    rc = main(["correct", str(clip), "--method", "ppo", "--policy", "hdm05_kick", "--out", str(out), "--quiet"])
    (row,) = [_json.loads(x) for x in (out / "manifest.jsonl").read_text().splitlines()]
    assert rc == (0 if row["success"] else 1)
    assert row["policy"] == str(path) and row["output_simulated"] is True
    assert row["residual_forces"] == (pol.env.assist_scale > 0)
    from physaug.io import load_motion

    (tr,) = correct_with_policy(pol, [load_motion(clip)])
    assert row["residual_force_bw_mean"] == pytest.approx(float(tr.track.assist[:, 0].mean()), abs=1e-6)
    assert row["residual_force_bw_max"] == pytest.approx(float(tr.track.assist[:, 0].max()), abs=1e-6)
    with pytest.raises(ValidationError, match="shipped: hdm05_kick"):
        find_policy("hdm05_punch")


def test_a_policy_episode_that_ends_early_is_a_failure_named_so(setup, tmp_path):
    """Where the policy's environment ends the episode (its fall_tol) before the runner's criteria fail, the clip
    is not tracked to its end: ``failure`` "episode_end" at the last simulated frame, not a success."""
    from physaug.physics.ppo import PPOTracker

    hum, ref = setup
    train(ClipSource([ref]), tmp_path, _tiny(total_steps=128), progress=False, tensorboard=False)
    pol = load_policy(tmp_path / "policy.pt")
    strict = dataclasses.replace(pol, env=dataclasses.replace(pol.env, fall_tol=1e-9))  # ends at the first step
    r = PPOTracker(strict, hum, nthread=1).track(ref)
    assert len(r.qpos) == 2 < ref.n_frames
    assert r.failed_frame == 1 and r.info["failure"] == "episode_end" and not r.success
    assert float(r.body_error.max()) < 0.5  # the runner's own criteria saw no failure
    full = PPOTracker(pol, hum, nthread=1).track(ref)
    assert full.info["failure"] != "episode_end" or len(full.qpos) < ref.n_frames


def test_assisted_means_a_mode_at_a_scale_above_zero():
    """``EnvSettings.assisted`` (what sets a correction's ``residual_forces``): an assist mode and a scale > 0."""
    e = EnvSettings()
    assert not e.assisted and not e.residual_force
    for mode in ("learned", "pd", "pd_scaled", "pd_refine"):
        on = dataclasses.replace(e, residual=mode)
        assert on.assisted and on.residual_force
        off = dataclasses.replace(on, assist_scale=0.0)
        assert not off.assisted and off.residual_force  # the mode is there, its wrench is 0
