"""CLI smoke tests on tiny inputs."""
import json
import subprocess
import sys

import numpy as np

from physaug.cli import build_parser, main
from physaug.io import load_motion


def test_help_lists_commands(capsys):
    p = build_parser()
    text = p.format_help()
    for cmd in ("info", "convert"):
        assert cmd in text
    r = subprocess.run([sys.executable, "-m", "physaug", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "info" in r.stdout


def test_info_json(sample_dir, capsys):
    assert main(["info", "--json", str(sample_dir / "cmu/07_05-walk.amc")]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["frames"] == 517 and d["fps"] == 120 and d["joints"] == 38 and d["class"] == "walk"
    assert abs(d["duration_s"] - 516 / 120) < 1e-3


def test_info_bad_file_is_one_error(tmp_path, capsys, caplog, sample_dir):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT x\n{\n")
    rc = main(["info", str(bad), str(sample_dir / "cmu/07_05-walk.amc")])
    out = capsys.readouterr()
    errors = [r for r in caplog.records if r.levelname == "ERROR"]
    assert rc == 1 and len(errors) == 1 and "bad.bvh" in errors[0].getMessage()
    assert "07_05-walk.amc" in out.out  # the good file after the bad one is still reported


def test_convert_all_directions(tmp_path, sample_dir):
    src = sample_dir / "hdm05/HDM_bd_kickLFront1Reps_001_120.amc"
    m = load_motion(src)
    for a, b in [(src, tmp_path / "k.bvh"), (tmp_path / "k.bvh", tmp_path / "k.npz"),
                 (tmp_path / "k.npz", tmp_path / "k2.amc"), (tmp_path / "k2.amc", tmp_path / "k3.bvh")]:
        assert main(["convert", str(a), str(b)]) == 0
    back = load_motion(tmp_path / "k3.bvh")
    assert np.abs(back.positions()[:, 0] - m.positions()[:, 0]).max() < 1e-6
    assert main(["convert", str(src), str(tmp_path / "k30.npz"), "--fps", "30"]) == 0
    assert load_motion(tmp_path / "k30.npz").n_frames == (m.n_frames - 1) // 4 + 1


def test_convert_error_exit_code(tmp_path, capsys):
    assert main(["convert", str(tmp_path / "missing.amc"), str(tmp_path / "o.bvh")]) == 1
    assert "missing.amc" in capsys.readouterr().err


def test_scan_command(sample_dir, tmp_path, capsys):
    assert main(["scan", str(sample_dir), "--heldout", "tr", "--out", str(tmp_path / "t.tsv")]) == 0
    out = capsys.readouterr().out
    assert "8 clips" in out and "train 6, test 2" in out
    assert (tmp_path / "t.tsv").read_text().count("\n") == 9
