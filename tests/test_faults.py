"""Fault injection on the batch runner (physaug.io.batch): each case asserts the outcome, not only that nothing
crashed. Outputs cannot collide, the manifest is keyed on content, one writer per folder, rows that are not
successes say why, impossible inputs are rejected before simulation, exit codes count, system faults are one line,
workers die with their parent, and the readers refuse absurd or truncated files."""
from __future__ import annotations

import dataclasses
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from physaug.cli import main  # noqa: E402
from physaug.errors import FormatError, ValidationError  # noqa: E402
from physaug.io import load_motion, save_motion  # noqa: E402
from physaug.io.batch import (EXIT_NONE, EXIT_OK, EXIT_SOME, BatchError, FolderLock, InputLimits,  # noqa: E402
                              content_key, input_fault, output_names, seed_for)
from physaug.io.manifest import read_manifest  # noqa: E402
from physaug.correction import MPCConfig, correct_files  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "data/sample/hdm05/HDM_bd_kickLFront1Reps_001_120.amc"
FAST = MPCConfig(samples=8, horizon=4, knots=2)
FAST_ARGS = ["--samples", "8", "--horizon", "4", "--set", "knots=2", "--no-progress"]
ENV = dict(os.environ, PYTHONPATH=str(ROOT / "src"))


def _clip(a: int = 0, b: int = 49):
    m = load_motion(SAMPLE)
    return m.replace(root_pos=m.root_pos[a:b], rotations=m.rotations[a:b])


@pytest.fixture(scope="module")
def two_trees(tmp_path_factory):
    """``A/clip.npz`` and ``B/clip.npz``: two different clips with one name."""
    d = tmp_path_factory.mktemp("trees")
    for sub, (a, b) in (("A", (0, 49)), ("B", (8, 57))):
        (d / sub).mkdir()
        save_motion(_clip(a, b), d / sub / "clip.npz")
    return d


# ---------------------------------------------------------------- names and keys
def test_same_named_inputs_do_not_collide(two_trees, tmp_path):
    a, b = two_trees / "A" / "clip.npz", two_trees / "B" / "clip.npz"
    res = correct_files([a, b], tmp_path / "out", config=FAST, progress=False, report=False)
    assert res["written"] == 2
    rows = read_manifest(tmp_path / "out" / "manifest.jsonl")
    assert sorted(r["output"] for r in rows) == ["A/clip.npz", "B/clip.npz"]
    # oracle: each file is what correcting that input alone writes (same seed: the stem is the same)
    for sub, src in (("A", a), ("B", b)):
        alone = correct_files([src], tmp_path / f"alone{sub}", config=FAST, progress=False, report=False)
        assert alone["rows"][0]["output"] == "clip.npz"
        assert ((tmp_path / "out" / sub / "clip.npz").read_bytes()
                == (tmp_path / f"alone{sub}" / "clip.npz").read_bytes())
    assert not (tmp_path / "out" / "A" / "clip.npz").read_bytes() == (tmp_path / "out" / "B" / "clip.npz").read_bytes()
    # a moved tree keeps its names
    moved = tmp_path / "moved"
    shutil.copytree(two_trees, moved)
    assert output_names([moved / "A/clip.npz", moved / "B/clip.npz"]) == {
        str(moved / "A/clip.npz"): "A/clip.npz", str(moved / "B/clip.npz"): "B/clip.npz"}
    with pytest.raises(ValidationError, match="both be written as"):
        output_names([two_trees / "A/clip.npz", two_trees / "A/clip.bvh"], ".npz")


def test_manifest_keyed_on_content_not_spelling(tmp_path, monkeypatch):
    src = tmp_path / "in" / "A"
    src.mkdir(parents=True)
    save_motion(_clip(), src / "kick.amc")  # writes kick.asf beside it
    asf = (src / "kick.asf").read_bytes()
    (src / "kick.asf").unlink()
    out = tmp_path / "out"
    r1 = correct_files([src / "kick.amc"], out, config=FAST, progress=False, report=False)
    assert r1["rejected"] == 1 and r1["tally"].exit_code() == EXIT_NONE
    row = read_manifest(out / "manifest.jsonl")[0]
    assert row["status"] == "rejected" and row["output"] is None and "asf" in row["why"].lower()
    # the same input again: not tried again; the ASF appears: redone
    assert correct_files([src / "kick.amc"], out, config=FAST, progress=False, report=False)["skipped"] == 1
    (src / "kick.asf").write_bytes(asf)
    r3 = correct_files([src / "kick.amc"], out, config=FAST, progress=False, report=False)
    assert r3["written"] == 1 and r3["skipped"] == 0 and (out / "kick.amc").is_file()
    # re-spelled (relative, ./, absolute): nothing computed again
    monkeypatch.chdir(tmp_path)
    for spelled in ("in/A/kick.amc", "./in/A/kick.amc", str(src / "kick.amc"), "in/A/../A/kick.amc"):
        r = correct_files([spelled], out, config=FAST, progress=False, report=False)
        assert (r["written"], r["skipped"]) == (0, 1), spelled
    # the same file twice in one call is one clip
    r = correct_files(["in/A/kick.amc", str(src / "kick.amc")], out, config=FAST, progress=False, report=False)
    assert (r["written"], r["skipped"]) == (0, 1)
    assert len(read_manifest(out / "manifest.jsonl")) == 2  # the rejection, the success
    # a changed input is redone (its content, not its name, is the key)
    m = _clip(4, 53)
    save_motion(m, src / "kick.amc")
    assert correct_files([src / "kick.amc"], out, config=FAST, progress=False, report=False)["written"] == 1


def test_folders_from_before_keys_resume(two_trees, tmp_path):
    """A manifest whose rows have no ``key`` (written before them): its written clips are not computed again, and a
    success is still counted as one."""
    out = tmp_path / "out"
    files = [two_trees / "A" / "clip.npz"]
    correct_files(files, out, config=FAST, progress=False, report=False)
    man = out / "manifest.jsonl"
    rows = read_manifest(man)
    man.write_text("".join(json.dumps({k: v for k, v in r.items() if k != "key"}) + "\n" for r in rows))
    before = (out / "clip.npz").stat().st_mtime_ns
    again = correct_files(files, out, config=FAST, progress=False, report=False)
    assert (again["written"], again["skipped"]) == (0, 1) and again["tally"].exit_code() == EXIT_OK
    assert len(read_manifest(man)) == 1 and (out / "clip.npz").stat().st_mtime_ns == before


def test_content_key_oracle(tmp_path):
    """The key is a function of the bytes and the options only."""
    a, b = tmp_path / "a.bin", tmp_path / "sub" / "b.bin"
    b.parent.mkdir()
    a.write_bytes(b"motion")
    b.write_bytes(b"motion")
    assert content_key({"input": a}, {"seed": 1}) == content_key({"input": b}, {"seed": 1})
    assert content_key({"input": a}, {"seed": 1}) != content_key({"input": a}, {"seed": 2})
    b.write_bytes(b"motion!")
    assert content_key({"input": a}, {"seed": 1}) != content_key({"input": b}, {"seed": 1})
    # the one seed formula: the run seed mixed with the crc32 of the name
    import zlib

    assert seed_for(5, "clip") == (5 * 1_000_003 + zlib.crc32(b"clip")) % 2 ** 32
    assert seed_for(5, "clip", bits=31) == (5 * 1_000_003 + zlib.crc32(b"clip")) % 2 ** 31


# ---------------------------------------------------------------- the lock
def test_second_writer_fails_naming_the_holder(two_trees, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    with FolderLock(out):
        r = subprocess.run([sys.executable, "-m", "physaug.cli", "correct", str(two_trees / "A/clip.npz"), "--out",
                            str(out), *FAST_ARGS], env=ENV, capture_output=True, text=True)
        assert r.returncode == 1
        err = r.stderr.strip().splitlines()
        assert len(err) == 1 and f"process {os.getpid()}" in err[0] and str(out) in err[0], r.stderr
        assert not (out / "manifest.jsonl").exists() and not (out / "run.json").exists()
        with pytest.raises(BatchError, match=str(os.getpid())):
            FolderLock(out).__enter__()
    # released: the next writer gets it; --wait blocks until the holder is done, then goes on
    got = threading.Event()
    holder = FolderLock(out).__enter__()

    def waiter():
        with FolderLock(out, wait=True):
            got.set()

    t = threading.Thread(target=waiter)
    t.start()
    t.join(0.3)
    held_while_locked = got.is_set()
    holder.__exit__(None, None, None)
    t.join()
    assert not held_while_locked and got.is_set()


# ---------------------------------------------------------------- why, input checks, failed names, exit codes
def _spinning(m):
    """The clip with its root turning 90 degrees about the vertical per frame."""
    from physaug import rotations as R

    ang = np.arange(m.n_frames) * (np.pi / 2)
    spin = R.from_axis_angle(np.array([0.0, 1.0, 0.0]), ang)
    rot = np.array(m.rotations)
    rot[:, 0] = R.mul(spin, rot[:, 0])
    return m.replace(rotations=rot)


def test_impossible_inputs_are_rejected_before_simulation(tmp_path):
    m = _clip()
    far, jump = np.array(m.root_pos), np.array(m.root_pos)
    far[:, 0] += 2000.0
    jump[20:, 0] += 5.0  # 5 m in 1/120 s
    cases = {"far": (m.replace(root_pos=far), "root out of range"),
             "jump": (m.replace(root_pos=jump), "discontinuous input: root moves 5 m in one frame"),
             "spin": (_spinning(m), "discontinuous input: root 'root' turns at")}
    files = []
    for name, (mo, _) in cases.items():
        save_motion(mo, tmp_path / "in" / f"{name}.npz")
        files.append(tmp_path / "in" / f"{name}.npz")
    # the oracle for what is real: every sample clip passes
    for f in sorted((ROOT / "data/sample").rglob("*.amc")):
        assert input_fault(load_motion(f)) is None, f
    out = tmp_path / "out"
    res = correct_files(files, out, config=FAST, progress=False, report=False)
    assert res["rejected"] == 3 and res["written"] == 0 and res["tally"].exit_code() == EXIT_NONE
    rows = {Path(r["source"]).stem: r for r in read_manifest(out / "manifest.jsonl")}
    for name, (_, why) in cases.items():
        assert rows[name]["status"] == "rejected" and rows[name]["why"].startswith(why), rows[name]["why"]
        assert "wall_s" not in rows[name]  # never simulated
    assert not list(out.glob("*.npz"))
    # the limits are options: under other limits the rejections are checked again (no simulation), and a looser
    # one lets the jump through
    loose = InputLimits(max_root_speed_m_s=1000.0)
    r2 = correct_files(files, out, config=FAST, progress=False, report=False, limits=loose)
    assert (r2["written"], r2["rejected"], r2["skipped"]) == (1, 2, 0)
    row = r2["rows"][0]  # simulated now (a 5 m jump is not one a body can track: it may fail)
    assert row["source"] == str(files[1]) and row["output"] in ("jump.npz", "jump.failed.npz")
    assert (out / row["output"]).is_file() and row["success"] == (row["output"] == "jump.npz")
    with pytest.raises(ValidationError, match="max_root_speed_m_s"):
        InputLimits(max_root_speed_m_s=-1.0).validate()
    # the CLI's defaults are InputLimits's
    from physaug.cli import build_parser

    a = build_parser().parse_args(["correct", "x.npz", "--out", "o"])
    d = InputLimits()
    assert (a.max_root_distance, a.max_root_speed, a.max_joint_speed, a.max_fast_fraction) == (
        d.max_root_distance_m, d.max_root_speed_m_s, d.max_joint_speed_rad_s, d.max_fast_fraction)


def test_non_finite_and_scrambled_inputs(tmp_path):
    m = _clip()
    bvh = tmp_path / "nan.bvh"
    save_motion(m, bvh)
    lines = bvh.read_text().splitlines()
    k = next(i for i, l in enumerate(lines) if l.startswith("Frame Time")) + 5
    vals = lines[k].split()
    vals[0] = "1e400"  # overflows to inf
    lines[k] = " ".join(vals)
    bvh.write_text("\n".join(lines) + "\n")
    rng = np.random.default_rng(0)
    q = rng.normal(size=np.shape(m.rotations))
    save_motion(m.replace(rotations=q / np.linalg.norm(q, axis=-1, keepdims=True)), tmp_path / "noise.npz")
    res = correct_files([bvh, tmp_path / "noise.npz"], tmp_path / "out", config=FAST, progress=False, report=False)
    rows = {Path(r["source"]).stem: r for r in read_manifest(tmp_path / "out" / "manifest.jsonl")}
    assert res["rejected"] == 2
    assert "non-finite" in rows["nan"]["why"] and "nan.bvh" in rows["nan"]["error"]
    assert rows["noise"]["why"].startswith("discontinuous input: ")


def test_failed_clips_say_why_and_are_named_so(tmp_path):
    save_motion(_clip(), tmp_path / "in" / "kick.npz")
    strict = dataclasses.replace(FAST, error_limit=1e-4, retries=0, fallback=None)
    res = correct_files([tmp_path / "in" / "kick.npz"], tmp_path / "out", config=strict, progress=False)
    row = res["rows"][0]
    assert not row["success"] and row["why"] == row["failure"] and row["why"]
    assert row["output"] == "kick.failed.npz" and (tmp_path / "out" / "kick.failed.npz").is_file()
    assert not (tmp_path / "out" / "kick.npz").exists()  # nothing a later run would take for a success
    assert res["tally"].exit_code() == EXIT_NONE
    # a rerun does not redo it, and says the same
    again = correct_files([tmp_path / "in" / "kick.npz"], tmp_path / "out", config=strict, progress=False)
    assert again["skipped"] == 1 and again["tally"].exit_code() == EXIT_NONE
    # or not written at all
    drop = correct_files([tmp_path / "in" / "kick.npz"], tmp_path / "drop", config=strict, progress=False,
                         report=False, drop_failed=True)
    assert drop["rows"][0]["output"] is None and not list((tmp_path / "drop").glob("*.npz"))
    assert (tmp_path / "drop" / "curves" / "kick.npz").is_file()  # its curves say how it failed


def test_exit_codes_and_last_line(tmp_path, capsys):
    save_motion(_clip(), tmp_path / "in" / "good.npz")
    (tmp_path / "in" / "bad.npz").write_text("not a motion\n")
    good, bad = str(tmp_path / "in" / "good.npz"), str(tmp_path / "in" / "bad.npz")
    assert main(["correct", good, "--out", str(tmp_path / "o1"), *FAST_ARGS]) == EXIT_OK
    assert capsys.readouterr().out.strip().splitlines()[-1].startswith("correct: 1 of 1 succeeded, 0 failed, 0 rej")
    assert main(["correct", bad, "--out", str(tmp_path / "o2"), *FAST_ARGS]) == EXIT_NONE
    assert "0 of 1 succeeded, 0 failed, 1 rejected" in capsys.readouterr().out.strip().splitlines()[-1]
    assert main(["correct", good, bad, "--out", str(tmp_path / "o3"), *FAST_ARGS]) == EXIT_SOME == 3
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert "1 of 2 succeeded, 0 failed, 1 rejected (0 done by an earlier run)" in last
    # a rerun that has nothing left to do reports the whole folder, with the same code
    assert main(["correct", good, bad, "--out", str(tmp_path / "o3"), *FAST_ARGS]) == EXIT_SOME
    assert "1 of 2 succeeded, 0 failed, 1 rejected (2 done by an earlier run)" in capsys.readouterr().out
    # the npz reader names the fault in its own words
    with pytest.raises(FormatError, match="not an npz file") as e:
        load_motion(bad)
    assert "pickle" not in str(e.value)


# ---------------------------------------------------------------- system faults: one line naming path and fault
def _one_line(r):
    err = [l for l in r.stderr.strip().splitlines() if l.strip()]
    assert r.returncode == 1 and len(err) == 1 and "Traceback" not in r.stderr, r.stderr
    return err[0]


def test_os_errors_are_one_line(two_trees, tmp_path):
    src = str(two_trees / "A" / "clip.npz")

    def run(out, *extra, **kw):
        return subprocess.run([sys.executable, "-m", "physaug.cli", "correct", src, "--out", str(out), *FAST_ARGS,
                               *extra], env=ENV, capture_output=True, text=True, **kw)

    f = tmp_path / "a_file"
    f.write_text("x")
    line = _one_line(run(f))
    assert str(f) in line and "not a folder" in line
    line = _one_line(run(f / "sub"))
    assert str(f / "sub") in line and "folder" in line
    line = _one_line(run("/proc/physaug_out"))
    assert "/proc/physaug_out" in line
    # a file where an output folder is needed, found while writing
    out = tmp_path / "blocked"
    out.mkdir()
    (out / "curves").write_text("in the way")
    line = _one_line(run(out))
    assert "curves" in line and "folder" in line
    assert not read_manifest(out / "manifest.jsonl")  # no row for what was not written
    # a write that the system refuses part way (a file-size limit: EFBIG, as a full disk gives ENOSPC)

    def small_files():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (8192, 8192))

    out = tmp_path / "small"
    line = _one_line(run(out, preexec_fn=small_files))
    assert "too large" in line.lower() and str(out) in line
    assert not [p for p in out.rglob("*.npz") if p.parent == out]  # no partial clip under its name
    assert not list(out.rglob(".*.tmp*"))


def test_a_full_disk_is_one_line_and_resumes(two_trees, tmp_path):
    """ENOSPC for real: a small tmpfs, nearly filled; the run fails with one line naming the path, writes no row
    for the clip, and once there is room again a rerun corrects it."""
    disk = tmp_path / "disk"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(disk)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        out = disk / "out"
        filler = disk / "filler"
        with open(filler, "wb") as f:  # leave about 24 KiB: run.json and the lock fit, the clip's files do not
            f.write(b"\0" * (256 - 24) * 1024)
        src = str(two_trees / "A" / "clip.npz")
        r = subprocess.run([sys.executable, "-m", "physaug.cli", "correct", src, "--out", str(out), *FAST_ARGS],
                           env=ENV, capture_output=True, text=True)
        line = _one_line(r)
        assert "no space left on device" in line.lower() and str(out) in line
        assert not [row for row in read_manifest(out / "manifest.jsonl") if row.get("success")]
        assert not list(out.rglob(".*.tmp*"))
        filler.unlink()
        r = subprocess.run([sys.executable, "-m", "physaug.cli", "correct", src, "--out", str(out), *FAST_ARGS],
                           env=ENV, capture_output=True, text=True)
        assert r.returncode in (EXIT_OK, EXIT_SOME, EXIT_NONE) and "Traceback" not in r.stderr, r.stderr
        rows = read_manifest(out / "manifest.jsonl")
        assert len(rows) == 1 and rows[0]["output"] and (out / rows[0]["output"]).is_file()
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True)


def test_absurd_headers_are_refused(tmp_path):
    m = _clip()
    bvh = tmp_path / "slow.bvh"
    save_motion(m, bvh)
    text = bvh.read_text()
    k = text.index("Frame Time:")
    e = text.index("\n", k)
    (tmp_path / "slow.bvh").write_text(text[:k] + "Frame Time: 100000" + text[e:])
    with pytest.raises(FormatError, match=r"slow.bvh:\d+: Frame Time 100000 s is outside"):
        load_motion(tmp_path / "slow.bvh")
    k = text.index("Frames:")
    e = text.index("\n", k)
    (tmp_path / "many.bvh").write_text(text[:k] + "Frames: 1000000000000" + text[e:])
    with pytest.raises(FormatError, match=r"many.bvh:\d+: declares 1000000000000 frames but has 49"):
        load_motion(tmp_path / "many.bvh")


def test_truncated_c3d_is_refused(shared_data, tmp_path):
    from physaug.io.c3d import load_c3d

    src = next(iter(sorted(shared_data.rglob("*.c3d"))), None)
    if src is None:
        pytest.skip("no C3D in the shared data")
    whole = load_c3d(src)
    raw = src.read_bytes()
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(raw[: len(raw) // 3])
    with pytest.raises(FormatError, match=rf"cut.c3d: its header declares {whole.points.shape[0]} frames but the file "
                                          r"holds \d+"):
        load_c3d(cut)


def test_stale_temp_files_are_removed_on_resume(two_trees, tmp_path):
    out = tmp_path / "out"
    (out / "curves").mkdir(parents=True)
    stale = [out / ".clip.npz.k2j3.tmp.npz", out / "curves" / ".clip.npz.x9.tmp.npz"]
    for p in stale:
        p.write_bytes(b"")  # what a kill between mkstemp and the first write leaves
    correct_files([two_trees / "A" / "clip.npz"], out, config=FAST, progress=False, report=False)
    assert not any(p.exists() for p in stale) and (out / "clip.npz").is_file()


# ---------------------------------------------------------------- orphans
def _children(pid: int) -> set[int]:
    kids = set()
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                kids.add(int(d.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_workers_die_with_their_parent(tmp_path, sample_dir):
    """kill -9 of ``correct --workers 2`` mid-clip: the workers (and the resource tracker) go with it, long before
    the clips they were on (seconds each at the default knobs) could have ended and let them see the closed pipe."""
    files = [str(f) for f in sorted(sample_dir.rglob("*.amc"))][:4]
    p = subprocess.Popen([sys.executable, "-m", "physaug.cli", "correct", *files, "--out", str(tmp_path / "out"),
                          "--workers", "2", "--no-progress"], env=ENV, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    kids: set[int] = set()
    t0 = time.time()
    while time.time() - t0 < 120 and p.poll() is None:  # until both workers (and the tracker) have started
        kids = _children(p.pid)
        if len(kids) >= 3:
            break
        time.sleep(0.05)
    assert p.poll() is None and len(kids) >= 2, "the run ended before its workers could be seen"
    time.sleep(1.0)  # let the workers take their first clips
    p.send_signal(signal.SIGKILL)
    p.wait()
    t0 = time.time()
    while time.time() - t0 < 10 and any(_alive(k) for k in kids):
        time.sleep(0.1)
    left = [k for k in kids if _alive(k)]
    for k in left:  # leave nothing behind, then fail
        os.kill(k, signal.SIGKILL)
    assert not left, "workers outlived their parent"
    assert not (tmp_path / "out" / "manifest.jsonl").exists() or len(read_manifest(tmp_path / "out" / "manifest.jsonl")) < 4


def test_generators_refuse_two_sources_of_one_name(tmp_path, sample_dir):
    """The pipeline names IK motions by class and stem: two sources of one stem in two folders are refused before
    anything is written, not written over each other."""
    from physaug.batch import ik_jobs
    from physaug.augment.ik import load_spec
    from physaug.io.batch import open_batch, run_jobs

    src = sample_dir / "hdm05" / "HDM_bd_kickLFront1Reps_001_120.amc"
    for sub in ("A", "B"):
        (tmp_path / sub).mkdir()
        shutil.copy(src, tmp_path / sub / src.name)
        shutil.copy(sample_dir / "hdm05" / "HDM_bd.asf", tmp_path / sub / "HDM_bd.asf")
    m = load_motion(tmp_path / "B" / src.name)
    save_motion(m.replace(root_pos=m.root_pos + 0.01), tmp_path / "B" / src.name)  # B's differs
    spec = load_spec(ROOT / "configs/ik/hdm05_kickLFront1Reps.toml")
    jobs = ik_jobs([(str(tmp_path / s / src.name), 1) for s in ("A", "B")], lambda s: spec,
                   lambda s, k: f"kick/{Path(s).stem}_ik{k:03d}.amc", seed=0, options={})
    with open_batch(tmp_path / "out") as batch:
        with pytest.raises(ValidationError, match="would both be written as"):
            run_jobs(batch, jobs, progress=False)
    assert not list((tmp_path / "out").rglob("*.amc"))


def test_a_joint_map_enters_the_resume_key(tmp_path, monkeypatch):
    """Adding or changing a joint map beside an input changes its manifest key (its clips are redone); the same map
    spelled through --map (the environment variable) gives the same key as the file beside it."""
    from physaug.io.batch import content_key, input_files
    from physaug.io.jointmap import ENV

    monkeypatch.delenv(ENV, raising=False)
    src = tmp_path / "clip.bvh"
    src.write_text("HIERARCHY\n")
    k0 = content_key(input_files(src), {"seed": 0})
    jm = tmp_path / "clip.map.toml"
    jm.write_text('[map]\npelvis = "Hips"\n')
    k1 = content_key(input_files(src), {"seed": 0})
    jm.write_text('[map]\npelvis = "Root"\n')
    k2 = content_key(input_files(src), {"seed": 0})
    assert len({k0, k1, k2}) == 3
    other = tmp_path / "m.toml"
    other.write_text('[map]\npelvis = "Root"\n')
    monkeypatch.setenv(ENV, str(other))
    assert content_key(input_files(src), {"seed": 0}) == k2
