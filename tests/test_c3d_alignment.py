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


@pytest.mark.parametrize("take", ["HDM_bd_05-01_01_120", "HDM_dg_06-03_03_120", "HDM_mm_01-02_03_120"])
def test_the_hdm05_lab_floor_is_y_zero(shared_data, take):
    """`physaug correct --input-floor 0` and benchmarks/correct.py take the HDM05 lab floor to be the capture
    volume's y = 0. The markers say so: the lowest marker of each frame (on a shoe: a marker's radius and a sole
    above the floor) sits 1.8-2.4 cm up in the 1st percentile of the frames and 2.6-3.7 cm in the median (measured),
    in three actors' takes. With the floor 2 cm off either way each take fails: its median leaves (1.5, 4.5) cm
    or its 1st percentile falls below 1 cm."""
    mk = load_c3d(shared_data / f"hdm05/c3d/{take}.c3d")
    y = vicon_to_acclaim(mk.points)[..., 1]
    low = np.nanmin(np.where(np.isnan(y), np.inf, y), axis=1)
    low = low[np.isfinite(low)]
    assert len(low) > 100
    assert np.percentile(low, 1) > 0.01
    assert 0.015 < np.median(low) < 0.045


@pytest.mark.parametrize("take", ["85_02", "85_12", "135_02"])
def test_the_cmu_lab_floor_is_z_zero(shared_data, take):
    """The same for CMU (its C3D files are Z up): the median frame's lowest marker is 2.5-3.4 cm above z = 0
    (measured). (Some frames of 85_12 and 135_02 have a marker a few centimetres below it, so only the median is
    tested.)"""
    mk = load_c3d(shared_data / f"cmu/c3d/{take}.c3d")
    z = mk.points[..., 2]
    low = np.nanmin(np.where(np.isnan(z), np.inf, z), axis=1)
    low = low[np.isfinite(low)]
    assert len(low) > 100
    assert 0.015 < np.median(low) < 0.045
