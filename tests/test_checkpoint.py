"""Checkpoints inside a clip: a track stopped anywhere and resumed from its checkpoint returns what the
uninterrupted track returns, bit for bit (the oracle is the uninterrupted run), retries and the fallback attempt
included; a checkpoint of other settings is ignored; a real SIGKILL of ``physaug correct`` resumes the clip."""
from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from physaug.correction.runner import track_motion
from physaug.io import load_motion
from physaug.physics.mpc import MPCConfig
from physaug.physics.tracking import Checkpoint

ROOT = Path(__file__).resolve().parents[1]
CLIP = ROOT / "data" / "sample" / "hdm05" / "HDM_bd_kickLFront1Reps_001_120.amc"


class Stop(Exception):
    pass


def _short(seconds: float):
    m = load_motion(CLIP)
    n = int(seconds * m.fps) + 1
    return m.replace(root_pos=m.root_pos[:n], rotations=m.rotations[:n])


def _run(motion, cfg, seed=0, checkpoint=None, stop_after=None):
    """The TrackResult of ``motion``; ``stop_after``: raise :class:`Stop` at that progress call (a kill)."""
    calls = [0]

    def progress(n):
        calls[0] += 1
        if stop_after is not None and calls[0] >= stop_after:
            raise Stop
    tr = track_motion(motion, config=cfg, seed=seed, checkpoint=checkpoint, progress=progress).track
    return tr, calls[0]


def _same(a, b):
    for k in ("qpos", "qvel", "reward", "body_error", "ctrl", "qpos_sim"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert (a.success, a.failed_frame, a.fell, a.physics_steps) == (b.success, b.failed_frame, b.fell, b.physics_steps)
    skip = {"wall_s"}
    assert {k: v for k, v in a.info.items() if k not in skip} == {k: v for k, v in b.info.items() if k not in skip}


def test_resumed_track_equals_the_uninterrupted_one(tmp_path):
    m = _short(1.5)
    cfg = MPCConfig()
    ref, calls = _run(m, cfg)
    assert calls > 10
    path = tmp_path / "clip.npz"
    for stop in (3, calls // 2, calls - 1):
        ck = Checkpoint(path, every_s=0.0)
        with pytest.raises(Stop):
            _run(m, cfg, checkpoint=ck, stop_after=stop)
        assert list(tmp_path.glob("clip*.npz"))  # the attempt's checkpoint (clip.first.npz)
        resumed, n = _run(m, cfg, checkpoint=Checkpoint(path, every_s=0.0))
        assert n < calls  # it did resume: fewer control steps were tracked again
        _same(resumed, ref)
        Checkpoint(path).clear()


def test_resume_across_retries_and_the_fallback_attempt(tmp_path):
    m = _short(1.5)
    # a tight error limit: the first attempt fails, backs up and retries, then the fallback attempt runs
    cfg = dataclasses.replace(MPCConfig(), error_limit=0.05, retries=2, fallback_after=1, backtrack_s=0.3)
    ref, calls = _run(m, cfg)
    assert ref.info["retries"] >= 1 and "fallback" in ref.info  # the paths under test are taken
    path = tmp_path / "clip.npz"
    for stop in (calls // 3, (2 * calls) // 3, calls - 2):
        with pytest.raises(Stop):
            _run(m, cfg, checkpoint=Checkpoint(path, every_s=0.0), stop_after=stop)
        resumed, _ = _run(m, cfg, checkpoint=Checkpoint(path, every_s=0.0))
        _same(resumed, ref)
        Checkpoint(path).clear()
        assert not list(tmp_path.glob("*.npz"))


def test_a_checkpoint_of_other_settings_is_ignored(tmp_path):
    m = _short(1.0)
    cfg = MPCConfig()
    path = tmp_path / "clip.npz"
    with pytest.raises(Stop):
        _run(m, cfg, seed=0, checkpoint=Checkpoint(path, every_s=0.0), stop_after=10)
    other, _ = _run(m, cfg, seed=1)
    resumed, n = _run(m, cfg, seed=1, checkpoint=Checkpoint(path, every_s=0.0))
    assert n == _run(m, cfg, seed=1)[1]  # tracked from the start
    _same(resumed, other)
    path.write_bytes(b"not an npz")  # an unreadable checkpoint: the clip starts again
    again, _ = _run(m, cfg, seed=1, checkpoint=Checkpoint(path, every_s=0.0))
    _same(again, other)


def test_checkpoint_interval_is_checked():
    with pytest.raises(ValueError, match="checkpoint interval"):
        Checkpoint("x.npz", every_s=-1)


def _trimmed_clip(tmp_path: Path, seconds: float) -> Path:
    from physaug.io import save_motion

    d = tmp_path / "in"
    d.mkdir()
    out = d / "kick.amc"
    save_motion(_short(seconds), out)
    assert (d / "kick.asf").is_file() or list(d.glob("*.asf"))
    return out


def _correct(args, **kw):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen([sys.executable, "-m", "physaug", "correct", *map(str, args), "-q"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)


def test_sigkill_mid_clip_resumes_to_the_same_file(tmp_path):
    clip = _trimmed_clip(tmp_path, 2.0)
    straight = tmp_path / "straight"
    p = _correct([clip, "--out", straight])
    assert p.wait(timeout=600) == 0, p.stderr.read().decode()
    killed = tmp_path / "killed"
    p = _correct([clip, "--out", killed, "--checkpoint-every", "0"], start_new_session=True)
    partial = killed / ".partial"
    t0 = time.monotonic()
    while not (partial.is_dir() and any(partial.glob("*.npz"))):  # wait for a checkpoint, then kill -9
        assert p.poll() is None, p.stderr.read().decode()
        assert time.monotonic() - t0 < 600
        time.sleep(0.05)
    time.sleep(1.0)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    assert not (killed / "kick.amc").exists()
    p = _correct([clip, "--out", killed, "--checkpoint-every", "0"])
    assert p.wait(timeout=600) == 0, p.stderr.read().decode()
    assert (killed / "kick.amc").read_bytes() == (straight / "kick.amc").read_bytes()
    assert not any(partial.glob("*.npz"))  # the clip's checkpoints go with its row
