"""Class and actor labels from a manifest (CSV or TOML), the file name, or the parent folder; scan says which."""
import shutil

import pytest

from physaug.errors import FormatError
from physaug.io.datasets import scan
from physaug.io.labels import read_label_manifest
from rigs import write_rig


@pytest.fixture()
def folder(tmp_path, sample_dir):
    d = tmp_path / "data"
    write_rig(d / "walk" / "take_01.bvh", "mixamo", frames=5)
    write_rig(d / "walk" / "take_02.bvh", "mixamo", frames=5)
    write_rig(d / "jump" / "j1.bvh", "smpl", frames=5)
    (d / "hdm").mkdir()
    shutil.copy(sample_dir / "hdm05" / "HDM_bd_kickLFront1Reps_001_120.amc", d / "hdm")
    return d


def _by_name(clips):
    return {c.path.split("/")[-1]: (c.label, c.actor, c.label_source) for c in clips}


def test_names_then_nothing_without_manifest(folder):
    got = _by_name(scan(folder))
    assert got["HDM_bd_kickLFront1Reps_001_120.amc"] == ("kickLFront1Reps", "bd", "name")
    assert got["take_01.bvh"] == (None, None, None)


def test_folder_labels(folder):
    got = _by_name(scan(folder, folder_labels=True))
    assert got["take_02.bvh"] == ("walk", None, "folder") and got["j1.bvh"] == ("jump", None, "folder")
    assert got["HDM_bd_kickLFront1Reps_001_120.amc"][2] == "name"  # the name comes first


def test_csv_manifest_found_and_first(folder):
    (folder / "labels.csv").write_text("path,label,actor\nwalk/take_01.bvh,stroll,anna\nj1.bvh,hop,\n"
                                       "hdm/HDM_bd_kickLFront1Reps_001_120.amc,kick,bob\n")
    got = _by_name(scan(folder, folder_labels=True))
    assert got["take_01.bvh"] == ("stroll", "anna", "manifest")
    assert got["j1.bvh"] == ("hop", None, "manifest")  # a bare file name matches anywhere below
    assert got["take_02.bvh"] == ("walk", None, "folder")
    assert got["HDM_bd_kickLFront1Reps_001_120.amc"] == ("kick", "bob", "manifest")
    assert {c.label for c in scan(folder, classes=["stroll"])} == {"stroll"}


def test_toml_manifest(folder, tmp_path):
    m = tmp_path / "elsewhere.toml"
    m.write_text(f'[[clip]]\npath = "{folder / "walk" / "take_02.bvh"}"\nlabel = "walk"\nactor = "cy"\n')
    got = _by_name(scan(folder, labels=m))
    assert got["take_02.bvh"] == ("walk", "cy", "manifest") and got["take_01.bvh"][0] is None


def test_bad_manifests_name_file_and_row(tmp_path):
    p = tmp_path / "labels.csv"
    p.write_text("file,class\na.bvh,walk\n")
    with pytest.raises(FormatError, match="labels.csv.*path and label"):
        read_label_manifest(p)
    p.write_text("path,label\n,walk\n")
    with pytest.raises(FormatError, match=r"labels.csv:2: a row without a path"):
        read_label_manifest(p)
    t = tmp_path / "l.toml"
    t.write_text('[[clip]]\npath = "a.bvh"\nlabel = 3\n')
    with pytest.raises(FormatError, match="l.toml.*label must be"):
        read_label_manifest(t)


def test_scan_command_shows_label_source(folder, capsys):
    from physaug.cli import main

    (folder / "labels.csv").write_text("path,label,actor\nwalk/take_01.bvh,stroll,anna\n")
    assert main(["scan", str(folder), "--folder-labels"]) == 0
    rows = {ln.split("\t")[0].split("/")[-1]: ln.split("\t") for ln in capsys.readouterr().out.splitlines() if "\t" in ln}
    assert rows["take_01.bvh"][1] == "stroll" and rows["take_01.bvh"][-1] == "manifest"
    assert rows["take_02.bvh"][1] == "walk" and rows["take_02.bvh"][-1] == "folder"
