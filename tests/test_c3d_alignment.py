"""Units and axes against reality: FK of the HDM05 AMC lies in the marker cloud of the same take.

HDM_dg_06-03_03_120 exists as AMC (an excerpt) and as C3D markers (202 frames each). After the
documented conversions (ASF length unit 1/0.45 inch -> m; VICON lab axes -> ASF axes), every FK
joint lies near the markers. Measured: median joint-to-nearest-marker distance 0.070 m, 95th
percentile 0.175 m, max 0.206 m (joints sit inside the body, markers on the skin; the pelvis and
back joints are deepest). With the Euler order read the wrong way (R = Rx Ry Rz) the same figures
are 0.160 / 0.361 / 0.452 m: the markers tell the two apart.
"""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from physaug import rotations as R
from physaug.io import load_motion
from physaug.io.asfamc import _conjugate_by, local_to_dofs
from physaug.io.c3d import load_c3d, vicon_to_acclaim

pytestmark = pytest.mark.shared


def distances(motion, markers):
    p = motion.positions()
    out = []
    for t in range(motion.n_frames):
        q = markers[t][~np.isnan(markers[t]).any(1)]
        out.append(cKDTree(q).query(p[t])[0])
    return np.array(out)


@pytest.fixture(scope="module")
def take(shared_data):
    m = load_motion(shared_data / "hdm05/full/HDM_dg_06-03_03_120.amc")
    mk = load_c3d(shared_data / "hdm05/c3d/HDM_dg_06-03_03_120.c3d")
    assert mk.units == "mm" and mk.rate == 120 and mk.points.shape[0] == m.n_frames
    return m, vicon_to_acclaim(mk.points)


def test_fk_joints_lie_in_marker_cloud(take):
    m, pts = take
    d = distances(m, pts)
    assert np.median(d) < 0.09
    assert np.percentile(d, 95) < 0.20
    assert d.max() < 0.25
    # distal joints are near skin markers
    for j in ("lfoot", "rfoot", "lradius", "rradius", "head"):
        assert d[:, m.skeleton.index(j)].mean() < 0.08, j


def test_wrong_euler_order_is_caught(take):
    m, pts = take
    sk = m.skeleton
    rot = np.array(m.rotations)
    for j, v in local_to_dofs(sk, m.rotations).items():
        o = sk.rot_orders[j]
        rot[:, j] = _conjugate_by(sk.axes[j], R.from_euler(v[:, ::-1], o[::-1]))
    d_wrong = distances(m.replace(rotations=rot), pts)
    d_right = distances(m, pts)
    assert np.median(d_wrong) > 1.8 * np.median(d_right)
    assert d_wrong.max() > 0.35
