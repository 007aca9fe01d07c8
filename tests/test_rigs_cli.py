"""Every rig family through the commands a user runs on their own files: info, map, augment-ik with a body-part
spec, and (for a named Z-up rig with a top node and an unnamed one whose zero pose is no figure) correct, each
written back on the input's own skeleton and channel layout."""
import json

import numpy as np
import pytest

from physaug.cli import main
from physaug.io import load_bvh
from rigs import FAMILIES, write_rig

KICK = "configs/ik/hdm05_kickLFront1Reps.toml"


@pytest.fixture(autouse=True)
def _no_joint_map(monkeypatch):
    monkeypatch.setenv("PHYSAUG_JOINT_MAP", "")


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_info_map_augment_ik(tmp_path, family, capsys):
    rig = write_rig(tmp_path / f"{family}.bvh", family, "all6" if family != "smpl" else "top", "ZXY", "cm",
                    "z" if family in ("unreal", "opaque") else "y", family in ("iclone", "opaque"))
    assert main(["info", str(rig.path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["joints"] == len(rig.names)
    assert main(["map", str(rig.path), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert {r["keypoint"]: r["joint"] for r in d["rows"]}["toe_end_l"] == rig.parts["toe_end_l"]
    out = tmp_path / "ik"
    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    assert main(["augment-ik", str(rig.path), "--spec", str(root / KICK), "--n", "2", "--out", str(out),
                 "--no-progress"]) == 0
    rows = [json.loads(ln) for ln in (out / "manifest.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and all(r["key_error_written_mm"] < 1.0 for r in rows)
    back = load_bvh(out / rows[0]["output"])
    src = load_bvh(rig.path)
    assert back.skeleton.joint_names == src.skeleton.joint_names
    assert back.skeleton.meta["bvh_channels"] == src.skeleton.meta["bvh_channels"]
    assert back.skeleton.meta["bvh_up"] == src.skeleton.meta["bvh_up"]


def _correct(tmp_path, rig, name):
    out = tmp_path / name
    assert main(["correct", str(rig.path), "--out", str(out), "--no-progress", "--samples", "16",
                 "--retries", "1"]) == 0
    row = json.loads((out / "manifest.jsonl").read_text().splitlines()[-1])
    assert row["success"], row.get("failure")
    back = load_bvh(out / row["output"])
    src = load_bvh(rig.path)
    assert back.skeleton.joint_names == src.skeleton.joint_names
    assert back.skeleton.meta["bvh_channels"] == src.skeleton.meta["bvh_channels"]
    assert back.skeleton.meta["bvh_up"] == src.skeleton.meta["bvh_up"]
    n = min(back.n_frames, src.n_frames)
    return float(np.linalg.norm(back.positions()[:n] - src.positions()[:n], axis=-1).mean())


@pytest.mark.slow
@pytest.mark.parametrize("family,layout,up", [("mixamo", "top", "z"), ("opaque", "root6", "y")])
def test_correct_on_own_skeleton(tmp_path, family, layout, up):
    """Corrected and written back on the rig's own skeleton and layout; a rig whose zero pose is no figure (bones
    in their own frames) corrects as the same motion on a standing rest does (the synthetic motion's feet slide,
    so physics moves it by several cm either way)."""
    err = {}
    for bone_local in (False, True):
        rig = write_rig(tmp_path / f"{int(bone_local)}" / "r.bvh", family, layout, "ZXY", "cm", up, bone_local,
                        frames=45, amp_deg=4.0, speed=0.2)
        err[bone_local] = _correct(tmp_path, rig, f"c{int(bone_local)}")
    assert max(err.values()) < 0.15, err
    assert abs(err[True] - err[False]) < 0.03, err


@pytest.mark.shared
@pytest.mark.slow
def test_iclone_clip_end_to_end(shared_data, tmp_path, capsys):
    """A real iClone CC_Base clip (2.5 s of CMU 02_01, a walk): map, augment-ik with a body-part spec, correct;
    the judge's global MPJPE of the corrected clip (7.6 cm when this test was written) stays below 12 cm."""
    import sys

    from physaug.io import save_motion

    cut = tmp_path / "002_01_cut.bvh"
    save_motion(load_bvh(shared_data / "cmu/bvh_iclone_ccbase/002/002_01.bvh").slice(10, 160), cut)
    assert main(["map", str(cut)]) == 0
    assert "CC_Base_L_Thigh" in capsys.readouterr().out
    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    assert main(["augment-ik", str(cut), "--spec", str(root / KICK), "--n", "1", "--out", str(tmp_path / "ik"),
                 "--no-progress"]) == 0
    out = tmp_path / "c"
    assert main(["correct", str(cut), "--out", str(out), "--no-progress"]) == 0
    row = json.loads((out / "manifest.jsonl").read_text().splitlines()[-1])
    assert row["success"]
    sys.path.insert(0, str(shared_data.parent / "tools"))
    import judge

    a, b = judge.load(str(cut)), judge.load(str(out / row["output"]))
    assert a["names"] == b["names"]
    n = min(len(a["pos"]), len(b["pos"]))
    assert np.linalg.norm(a["pos"][:n] - b["pos"][:n], axis=-1).mean() < 0.12
