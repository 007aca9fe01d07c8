"""Skeleton and Motion validation."""
import numpy as np
import pytest

from physaug import Motion, Skeleton, ValidationError
from physaug import rotations as R


def chain(n=3):
    return Skeleton(tuple(f"j{i}" for i in range(n)), (-1,) + tuple(range(n - 1)), np.eye(3)[[1] * n] * 0.5,
                    ("zyx",) * n)


def test_skeleton_ok_and_readonly():
    sk = chain()
    assert sk.n_joints == 3 and sk.index("j2") == 2
    with pytest.raises(ValueError):
        sk.offsets[0, 0] = 1.0
    assert sk.chain("j2") == [0, 1, 2]
    assert sk.end_sites == ()


@pytest.mark.parametrize("kw,msg", [
    (dict(parents=(-1, 0, 5)), "parents must precede"),
    (dict(parents=(-1, 2, 1)), "parents must precede"),
    (dict(parents=(0, 0, 1)), "must be the root"),
    (dict(joint_names=("a", "a", "b")), "duplicate"),
    (dict(offsets=np.zeros((2, 3))), "offsets shape"),
    (dict(offsets=np.full((3, 3), np.nan)), "non-finite"),
    (dict(rot_orders=("zyx", "zzx", "x")), "bad rotation order"),
])
def test_skeleton_rejects(kw, msg):
    base = dict(joint_names=("a", "b", "c"), parents=(-1, 0, 1), offsets=np.ones((3, 3)), rot_orders=("zyx",) * 3)
    base.update(kw)
    with pytest.raises(ValidationError, match=msg):
        Skeleton(**base)


def test_motion_validation():
    sk = chain()
    m = Motion(sk, 30, np.zeros((4, 3)), R.identity((4, 3)))
    assert m.n_frames == 4 and abs(m.duration - 0.1) < 1e-12
    with pytest.raises(ValidationError, match="fps"):
        Motion(sk, 0, np.zeros((4, 3)), R.identity((4, 3)))
    with pytest.raises(ValidationError, match="rotations shape"):
        Motion(sk, 30, np.zeros((4, 3)), R.identity((4, 2)))
    bad = R.identity((4, 3))
    bad[2, 1] = np.nan
    with pytest.raises(ValidationError, match="non-finite rotations at frame 2"):
        Motion(sk, 30, np.zeros((4, 3)), bad)
    bad = R.identity((4, 3)) * 2
    with pytest.raises(ValidationError, match="not a unit quaternion"):
        Motion(sk, 30, np.zeros((4, 3)), bad)


def test_motion_allclose_and_slice():
    sk = chain()
    q = R.normalize(np.random.default_rng(1).normal(size=(6, 3, 4)))
    m = Motion(sk, 120, np.arange(18.0).reshape(6, 3), q)
    assert m.allclose(m.replace(rotations=-q))  # quaternion sign does not matter
    assert not m.allclose(m.replace(root_pos=m.root_pos + 1e-3))
    s = m.slice(0, None, 2)
    assert s.n_frames == 3 and s.fps == 60
    assert not m.rotations.flags.writeable


def test_pickle_round_trip(hdm_kick):
    """Skeleton and Motion cross process boundaries (worker pools): equal, frozen and validated again."""
    import pickle

    m = hdm_kick.replace(meta={"format": "amc", "note": [1, 2]})
    again = pickle.loads(pickle.dumps(m))
    assert again.allclose(m, atol=0) and again.skeleton.allclose(m.skeleton, atol=0)
    assert dict(again.meta) == dict(m.meta) and dict(again.skeleton.meta) == dict(m.skeleton.meta)
    assert again.label == m.label and again.source == m.source and again.fps == m.fps
    assert not again.rotations.flags.writeable and not again.skeleton.offsets.flags.writeable
    with pytest.raises(TypeError):
        again.meta["x"] = 1  # still read-only
