"""benchmarks/ppo_gap.py's sets: each IK kick is made from the recorded take it is scored beside.

Until 2026-12-22 the script's IK kicks were the IK source's first 8 motions, which are all made from one take (the
source draws one take for each batch of 8), so they were compared with 8 other takes. The oracle here is the
humanoid itself: the IK augmenter moves only the kicking (left) leg, so an IK kick and the take it is made from
have the same right leg in every frame, and a kick made from any other take does not.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import ppo_gap as G  # noqa: E402


@pytest.fixture(scope="module")
def gap(shared_data):
    from physaug.augment.ik import load_spec
    from physaug.humanoid import build_humanoid
    from physaug.io import load_motion

    files = sorted((shared_data / "hdm05" / "cut" / "kickLFront1Reps").glob("HDM_*.amc"))
    train = [load_motion(f) for f in files if "HDM_tr_" not in f.name]
    held = [load_motion(f) for f in files if "HDM_tr_" in f.name][:1]
    spec = load_spec(ROOT / "configs" / "ik" / "hdm05_kickLFront1Reps.toml")
    src = {"kind": "ik", "spec": spec.to_dict(), "feet": "source"}
    hum = build_humanoid(None)
    return hum, train, held, src, G.gap_sets(hum, train, held, src, ik_per_take=2, ik_seed=5)


def _rel(ref, body):
    from physaug.humanoid.mjcf import BODY_NAMES

    return ref.xpos[:, BODY_NAMES.index(body)] - ref.xpos[:, BODY_NAMES.index("pelvis")]


def test_each_ik_kick_is_paired_with_the_take_it_is_made_from(gap):
    hum, train, held, src, sets = gap
    takes = sets["train_takes"]
    assert [t.source for t in takes] == [m.source for m in G.gap_takes(train)]
    assert len({t.source for t in takes}) == 8  # two takes of each of the four training actors
    assert {Path(str(t.source)).name[4:6] for t in takes} == {"bd", "bk", "dg", "mm"}
    ik = sets["train_ik"]
    assert len(ik) == 2 * len(takes)
    for k, kick in enumerate(ik):
        take = takes[k // 2]
        assert kick.source == take.source
        assert kick.n_frames == take.n_frames
        for body in ("r_thigh", "r_shin", "r_foot"):  # the stance leg is the take's own
            np.testing.assert_allclose(_rel(kick, body), _rel(take, body), atol=1e-6)
        # ... and the kicking foot is moved, by the region's target
        assert np.max(np.linalg.norm(_rel(kick, "l_foot") - _rel(take, "l_foot"), axis=-1)) > 0.02
    # the two kicks of a take are two different targets
    assert np.max(np.abs(ik[0].xpos - ik[1].xpos)) > 0.02
    # and a kick made from another take has another stance leg: the check above can fail
    n = min(ik[0].n_frames, takes[1].n_frames)
    assert not np.allclose(_rel(ik[0], "r_shin")[:n], _rel(takes[1], "r_shin")[:n], atol=1e-3)


def test_the_gap_needs_an_ik_source(gap):
    hum, train, held, src, _ = gap
    with pytest.raises(ValueError, match="IK source"):
        G.gap_sets(hum, train, held, dict(src, kind="clips"))
