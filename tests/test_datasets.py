"""Dataset tables and leave-one-actor-out splits."""
import pytest

from physaug.io.datasets import actor_folds, leave_one_actor_out, parse_name, scan, write_table


def test_parse_name():
    assert parse_name("HDM_bd_kickLFront1Reps_001_120.amc") == {
        "dataset": "hdm05", "actor": "bd", "label": "kickLFront1Reps", "fps": 120.0, "take": "001"}
    assert parse_name("HDM_dg_06-03_03_120.amc")["label"] is None
    g = parse_name("HDM_bd_kickLFront1Reps_001_120_ik003_mpc.amc")
    assert g["label"] == "kickLFront1Reps" and g["actor"] == "bd" and g["tag"] == "ik003_mpc"
    assert parse_name("07_05-walk.amc")["label"] == "walk"
    assert parse_name("35_01.amc")["actor"] == "35"
    assert parse_name("whatever.bvh")["actor"] is None


def test_scan_sample(sample_dir, tmp_path):
    clips = scan(sample_dir)
    assert len(clips) == 8
    kick = [c for c in clips if c.label == "kickLFront1Reps"]
    assert {c.actor for c in kick} == {"bd", "tr"} and all(c.skeleton_file for c in kick)
    assert {c.frames for c in clips if c.label == "walk"} == {517}
    write_table(clips, tmp_path / "t.tsv")
    assert len((tmp_path / "t.tsv").read_text().splitlines()) == 9


@pytest.mark.shared
def test_scan_hdm05_and_folds(shared_data):
    six = ["kickLFront1Reps", "jogLeftCircle4StepsRstart", "sneak2StepsLStart", "grabHighR", "depositFloorR",
           "throwBasketball"]
    clips = scan(shared_data / "hdm05/cut", classes=six)
    assert len(clips) == 29 + 17 + 16 + 29 + 32 + 14
    assert {c.actor for c in clips} == {"bd", "bk", "dg", "mm", "tr"}
    train, test = leave_one_actor_out(clips, "tr")
    assert {c.actor for c in test} == {"tr"} and "tr" not in {c.actor for c in train}
    assert len(train) + len(test) == len(clips)
    folds = actor_folds(clips)
    assert [f[0] for f in folds] == ["bd", "bk", "dg", "mm", "tr"]
    assert sum(len(f[2]) for f in folds) == len(clips)
    with pytest.raises(ValueError, match="actor 'zz'"):
        leave_one_actor_out(clips, "zz")


@pytest.mark.shared
def test_scan_cmu_with_index(shared_data):
    clips = scan(shared_data / "cmu/amc", cmu_index=shared_data / "cmu/cmu_motion_index.csv")
    lab = {c.path.split("/")[-1]: c.label for c in clips}
    assert lab["11_01.amc"].startswith("soccer") and lab["07_05-walk.amc"] == "walk"


def test_shared_data_dir_env_and_default(monkeypatch, tmp_path):
    from pathlib import Path

    from physaug.io.datasets import SHARED_ENV, shared_data_dir

    monkeypatch.setenv(SHARED_ENV, str(tmp_path))
    assert shared_data_dir() == tmp_path
    monkeypatch.delenv(SHARED_ENV)
    repo = Path(__file__).resolve().parents[1]
    assert shared_data_dir() == repo.parent / "shared" / "data"
