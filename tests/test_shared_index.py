"""Every file listed in ../shared/data/INDEX.tsv loads, with constant bone lengths and sane units."""
import csv
import re

import numpy as np
import pytest

from physaug.io import load_amc, load_asf, load_bvh
from physaug.io.c3d import load_c3d

pytestmark = pytest.mark.shared


def rows(shared_data):
    with open(shared_data / "INDEX.tsv", newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f, delimiter="\t"))


def test_index_every_file_loads(shared_data):
    counts = {"amc": 0, "bvh": 0, "c3d": 0}
    worst = 0.0
    asf_cache = {}
    for r in rows(shared_data):
        path = shared_data / r["path"]
        n = int(r["frames"])
        suf = path.suffix.lower()
        if suf == ".amc":
            m = re.search(r"asf=(\S+?);?(\s|$)", r["notes"])
            asf = shared_data / m.group(1).rstrip(";")
            sk = asf_cache.get(asf) or asf_cache.setdefault(asf, load_asf(asf))
            mo = load_amc(path, sk)
        elif suf == ".bvh":
            mo = load_bvh(path)
        elif suf == ".c3d":
            mk = load_c3d(path)
            assert mk.points.shape[0] == n and mk.rate == float(r["fps"])
            counts["c3d"] += 1
            continue
        else:
            pytest.fail(f"unexpected file type {path}")
        assert mo.n_frames == n, path
        p = mo.positions()
        par = list(mo.skeleton.parents[1:])
        L = np.linalg.norm(p[:, 1:] - p[:, par], axis=-1)
        worst = max(worst, float(np.ptp(L, axis=0).max()))
        counts[suf[1:]] += 1
    assert counts == {"amc": 363, "bvh": 27, "c3d": 6}
    assert worst < 1e-9, worst


@pytest.mark.parametrize("actor", ["bd", "bk", "dg", "mm", "tr"])
def test_hdm05_actor_height_in_metres(shared_data, actor):
    """Joint height (toe tip to the tip of the head bone) is a few cm short of stature:
    measured 1.59 (bd), 1.76 (bk), 1.66 (dg), 1.60 (mm), 1.65 (tr) m."""
    sk = load_asf(shared_data / f"hdm05/asf/HDM_{actor}.asf")
    assert 1.55 < sk.rest_height() < 1.9


def test_hdm05_marker_stature(shared_data):
    """The C3D markers of the same person (dg) stand 1.6-1.9 m tall once in metres."""
    mk = load_c3d(shared_data / "hdm05/c3d/HDM_dg_06-03_03_120.c3d")
    top = np.nanmax(mk.points[..., 2], axis=1)
    assert 1.6 < np.median(top) < 1.9
