"""Pictures: physaug.viz.render and `physaug show`. Properties checked on the pixels read back."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from physaug.errors import FormatError, PhysaugError, ValidationError
from physaug.kinematics import resample
from physaug.viz import (CORRECTED, GENERATED, ORIGINAL, Scene, contact_sheet, joint_side, parse_color,
                         render_frames, save_animation, save_picture)

SMALL = (200, 150)


def hue_mask(img: np.ndarray, channel: int, margin: int = 30) -> np.ndarray:
    """Pixels where ``channel`` (0 red, 1 green, 2 blue) exceeds both others by ``margin``."""
    a = img.astype(int)
    others = [c for c in range(3) if c != channel]
    return (a[..., channel] - np.maximum(a[..., others[0]], a[..., others[1]])) > margin


RED, GREEN, BLUE = 0, 1, 2


@pytest.fixture(scope="module")
def walk1(cmu_walk):
    return cmu_walk.slice(0, 121)  # 1 s at 120 fps


@pytest.fixture(scope="module")
def kick1(cmu_kick):
    return cmu_kick.slice(0, 121)


# ---------------------------------------------------------------------------
# colours and names
# ---------------------------------------------------------------------------
def test_parse_color_names_hex_and_errors():
    assert parse_color("original") == parse_color(ORIGINAL) == parse_color("green")
    assert parse_color("generated") == parse_color("blue") == parse_color(GENERATED)
    assert parse_color("corrected") == parse_color("red") == parse_color(CORRECTED)
    assert parse_color("ff0000") == (1.0, 0.0, 0.0)
    assert parse_color("#00ff00") == (0.0, 1.0, 0.0)
    assert parse_color((0, 0, 1)) == (0.0, 0.0, 1.0)
    with pytest.raises(ValidationError, match="purpleish"):
        parse_color("purpleish")


def test_joint_sides():
    assert [joint_side(n) for n in ("lfemur", "rtibia", "lowerback", "lowerneck", "LeftUpLeg", "RightHand",
                                    "CC_Base_L_Thigh", "head", "ltoes_end", "root")] == [1, -1, 0, 0, 1, -1, 1, 0,
                                                                                         1, 0]


# ---------------------------------------------------------------------------
# frames
# ---------------------------------------------------------------------------
def test_gif_frame_count_and_size(tmp_path, walk1):
    out = tmp_path / "w.gif"
    save_animation([walk1], out, fps=30, size=SMALL)
    import imageio.v3 as iio

    frames = iio.imread(out)
    # 1 s at 120 fps resampled to 30 fps: frames at 0, 1/30, ..., 1 s
    assert frames.shape == (31, SMALL[1], SMALL[0], 3)
    assert not list(tmp_path.glob(".*tmp*"))  # atomic write left no temporary
    # the palette keeps the colours: the frame read back is close to the frame drawn
    drawn = Scene([walk1], fps=30, size=SMALL).frame(15)
    assert np.abs(frames[15].astype(int) - drawn.astype(int)).mean() < 3


def test_mp4_frame_count_and_size(tmp_path, walk1):
    out = tmp_path / "w.mp4"
    save_animation([walk1], out, fps=30, size=(161, 121))  # odd sizes are made even for H.264
    import imageio.v2 as iio2

    r = iio2.get_reader(str(out))
    n = r.count_frames()
    f0 = r.get_data(0)
    r.close()
    assert n == 31
    assert f0.shape == (120, 160, 3)


def test_single_green_motion_has_green_not_red(walk1):
    f = next(iter(render_frames([walk1], fps=30, size=SMALL)))
    assert f.shape == (SMALL[1], SMALL[0], 3) and f.dtype == np.uint8
    assert hue_mask(f, GREEN).sum() > 100
    assert hue_mask(f, RED).sum() == 0
    assert hue_mask(f, BLUE).sum() == 0


def test_overlay_has_both_colours(walk1, kick1):
    s = Scene([walk1, kick1], colors=["original", "corrected"], fps=30, size=(320, 240))
    f = s.frame(10)
    assert hue_mask(f, GREEN).sum() > 100
    assert hue_mask(f, RED).sum() > 100
    assert hue_mask(f, BLUE).sum() == 0


def test_side_layout_puts_motions_in_their_halves(walk1, kick1):
    W = 400
    s = Scene([walk1, kick1], colors=["green", "blue"], layout="side", labels=["walk", "kick"], fps=30,
              size=(W, 200))
    for k in (0, 20):
        f = s.frame(k)
        g, b = hue_mask(f, GREEN), hue_mask(f, BLUE)
        assert g[:, : W // 2].sum() > 50 and g[:, W // 2:].sum() == 0
        assert b[:, W // 2:].sum() > 50 and b[:, : W // 2].sum() == 0


def test_camera_fit_keeps_every_joint_in_view_and_upright(cmu_walk, hdm_kick):
    for layout, mots in (("overlay", [cmu_walk, hdm_kick]), ("side", [cmu_walk, hdm_kick])):
        s = Scene(mots, layout=layout, fps=30, size=(320, 240))
        W, H = s.size
        for i, t in enumerate(s.tracks):
            for k in range(0, s.n_frames, 7):
                px = s.project(t.panel, t.pos[t.at(k)], k)
                x0, _, w, _ = s.panel_rects[t.panel]
                assert np.all(px[:, 0] >= x0) and np.all(px[:, 0] <= x0 + w)
                assert np.all(px[:, 1] >= 0) and np.all(px[:, 1] <= H)
            # standing up: the head is drawn above (smaller row than) the feet
            sk = t.pos  # [T, J, 3]
            names = mots[i].skeleton.joint_names
            hd, lf, rf = names.index("head"), names.index("lfoot"), names.index("rfoot")
            px = s.project(t.panel, sk[0], 0)
            assert px[hd, 1] < min(px[lf, 1], px[rf, 1]) - 0.3 * (px[:, 1].max() - px[:, 1].min())


def test_front_view_is_not_mirrored(hdm_kick):
    s = Scene([hdm_kick], size=SMALL)
    t = s.tracks[0]
    front = Scene([hdm_kick], size=SMALL, azim=t.facing_azim)  # camera in front of the actor
    sk = hdm_kick.skeleton
    px = front.project(0, t.pos[0], 0)
    # facing the camera, the actor's left hand and foot are on the image's right
    assert px[sk.index("lhand"), 0] > px[sk.index("rhand"), 0]
    assert px[sk.index("lfemur"), 0] > px[sk.index("rfemur"), 0]


def test_point_marker_drawn_at_projected_location(walk1):
    target = walk1.root_pos[0] + np.array([0.0, 0.6, 0.0]) + np.array([0.8, 0.0, 0.8])
    kw = dict(colors=["red"], fps=30, size=(320, 240), shadows=False)
    s = Scene([walk1], points=[target], **kw)
    f = s.frame(0)
    c, r = np.round(s.project(0, target, 0)).astype(int)
    patch = f[r - 1:r + 2, c - 1:c + 2]
    assert hue_mask(patch, RED).all()
    # without the point, same camera and scale? The fit changes, so compare in the same scene geometry:
    plain = Scene([walk1], points=[None], **kw)
    c2, r2 = np.round(plain.project(0, target, 0)).astype(int)
    if 1 <= r2 < 239 and 1 <= c2 < 319:
        assert not hue_mask(plain.frame(0)[r2 - 1:r2 + 2, c2 - 1:c2 + 2], RED).any()


def test_per_frame_points_follow_time(walk1):
    # a point on the root, per source frame: drawn where the root is in each output frame
    pts = walk1.root_pos + np.array([0.0, 0.0, 0.0])
    s = Scene([walk1], points=[pts], colors=["blue"], fps=30, size=(320, 240), shadows=False)
    assert s.tracks[0].points.shape == (31, 1, 3)
    np.testing.assert_allclose(s.tracks[0].points[:, 0], s.tracks[0].pos[:, 0], atol=1e-9)
    with pytest.raises(ValidationError, match="points"):
        Scene([walk1], points=[np.zeros((5, 4))])


def test_shorter_motion_holds_its_last_frame(walk1, cmu_kick):
    short = cmu_kick.slice(0, 61)  # 0.5 s
    s = Scene([walk1, short], layout="side", fps=30, size=(300, 150), colors=["green", "blue"], show_time=False)
    assert s.n_frames == 31
    a, b, c = s.frame(15), s.frame(22), s.frame(30)
    half = slice(150, 300)
    assert np.array_equal(a[:, half], b[:, half]) and np.array_equal(b[:, half], c[:, half])
    assert not np.array_equal(a[:, :150], c[:, :150])  # the walk goes on


def test_motions_at_other_fps_are_resampled(walk1):
    w60 = resample(walk1, 60.0)
    a = Scene([walk1], fps=30, size=SMALL).frame(12)
    b = Scene([w60], fps=30, size=SMALL).frame(12)
    # 120 -> 30 and 60 -> 30 both land on the same source instants
    assert np.abs(a.astype(int) - b.astype(int)).max() <= 2


def test_start_end_select_time_range(cmu_walk):
    s = Scene([cmu_walk], fps=30, size=SMALL, start=1.0, end=2.0)
    assert s.n_frames == 31
    np.testing.assert_allclose(s.tracks[0].pos[0, 0], cmu_walk.positions()[120, 0], atol=1e-9)


# ---------------------------------------------------------------------------
# contact sheet and dispatch
# ---------------------------------------------------------------------------
def test_contact_sheet_grid(tmp_path, hdm_kick):
    out = tmp_path / "k.png"
    sheet = contact_sheet([hdm_kick], out, n_frames=6, cols=3, size=(160, 120), labels=["kick"])
    import imageio.v3 as iio

    img = iio.imread(out)
    assert img.shape[:2] == (2 * 120, 3 * 160)
    assert np.array_equal(img[..., :3], sheet)
    for r in range(2):
        for c in range(3):
            cell = img[r * 120:(r + 1) * 120, c * 160:(c + 1) * 160, :3]
            assert hue_mask(cell, GREEN).sum() > 30  # a skeleton in every cell


def test_key_frames_even_and_by_pose(cmu_walk):
    m = cmu_walk.slice(0, 241)
    # still for the first half (the first frame repeated), moving in the second
    still = m.replace(root_pos=np.concatenate([np.repeat(m.root_pos[:1], 120, 0), m.root_pos[:121]]),
                      rotations=np.concatenate([np.repeat(m.rotations[:1], 120, 0), m.rotations[:121]]))
    s = Scene([still], fps=30, size=SMALL)
    N = s.n_frames
    even = s.key_frames(9, "even")
    np.testing.assert_array_equal(even, np.round(np.linspace(0, N - 1, 9)).astype(int))
    pose = s.key_frames(9, "pose")
    assert pose[0] == 0 and pose[-1] == N - 1 and np.all(np.diff(pose) > 0)
    assert (pose >= N // 2).sum() > (even >= N // 2).sum()
    assert len(s.key_frames(1000)) == N


def test_unsupported_suffix_raises(tmp_path, walk1):
    for fn in (save_picture, save_animation, contact_sheet):
        with pytest.raises(PhysaugError, match="unsupported picture format '.jpg'"):
            fn([walk1], tmp_path / "x.jpg")
    with pytest.raises(FormatError):
        save_animation([walk1], tmp_path / "x.png")  # a still is not an animation
    assert not list(tmp_path.iterdir())


def test_bad_arguments(walk1):
    with pytest.raises(ValidationError, match="colors"):
        Scene([walk1], colors=["red", "blue"])
    with pytest.raises(ValidationError, match="layout"):
        Scene([walk1], layout="grid")
    with pytest.raises(ValidationError, match="no motions"):
        Scene([])


def test_save_picture_dispatch(tmp_path, walk1):
    import imageio.v3 as iio

    save_picture([walk1], tmp_path / "a.png", n_frames=4, size=(100, 80))
    assert iio.imread(tmp_path / "a.png").shape[:2] == (80, 400)
    save_picture([walk1], tmp_path / "a.gif", size=(100, 80), end=0.5)
    assert iio.imread(tmp_path / "a.gif").shape == (16, 80, 100, 3)


# ---------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------
def test_cli_show(tmp_path, sample_dir, capsys):
    from physaug.cli import main

    walk = str(sample_dir / "cmu" / "07_05-walk.amc")
    kick = str(sample_dir / "cmu" / "11_01-kick.amc")
    out = tmp_path / "s.gif"
    rc = main(["show", walk, kick, "--layout", "side", "--end", "0.5", "--size", "240x120", "--colors",
               "original,corrected", "--out", str(out)])
    assert rc == 0
    import imageio.v3 as iio

    f = iio.imread(out)
    assert f.shape == (16, 120, 240, 3)
    assert hue_mask(f[0][:, :120], GREEN).any() and hue_mask(f[0][:, 120:], RED).any()
    out_png = tmp_path / "k.png"
    assert main(["show", walk, "--frames", "4", "--cols", "2", "--size", "100x80", "--drop-first",
                 "--out", str(out_png)]) == 0
    assert iio.imread(out_png).shape[:2] == (160, 200)
    capsys.readouterr()
    assert main(["show", walk, "--out", str(tmp_path / "x.bmp")]) == 1
    assert "unsupported picture format" in capsys.readouterr().err
    assert main(["show", walk, "--labels", "a,b", "--out", str(tmp_path / "y.gif")]) == 1
    assert "--labels" in capsys.readouterr().err


def test_cli_help_lists_show(capsys):
    from physaug.cli import main

    with pytest.raises(SystemExit):
        main(["show", "--help"])
    txt = capsys.readouterr().out
    assert "--layout" in txt and "contact sheet" in txt and "(default: None)" not in txt


def test_show_targets_from_ik_manifest(tmp_path, sample_dir):
    """`physaug show --targets manifest.jsonl` draws each IK motion's p_key as a dot (paper's Fig. 9)."""
    import json

    import imageio.v3 as iio

    from physaug.cli import main

    src = sample_dir / "hdm05/HDM_bd_kickLFront1Reps_001_120.amc"
    spec = Path(__file__).resolve().parents[1] / "configs/ik/hdm05_kickLFront1Reps.toml"
    assert main(["augment-ik", "--spec", str(spec), str(src), "--n", "1", "--seed", "3", "--out", str(tmp_path)]) == 0
    row = json.loads((tmp_path / "manifest.jsonl").read_text().splitlines()[0])
    ik = tmp_path / row["output"]
    out = tmp_path / "fig.png"
    assert main(["show", str(src), str(ik), "--targets", str(tmp_path / "manifest.jsonl"),
                 "--colors", "original,generated", "--frames", "1", "--out", str(out)]) == 0
    with_dot = iio.imread(out)
    assert main(["show", str(src), str(ik), "--colors", "original,generated", "--frames", "1",
                 "--out", str(tmp_path / "nodot.png")]) == 0
    without = iio.imread(tmp_path / "nodot.png")
    assert with_dot.shape == without.shape and np.any(with_dot != without)
    with pytest.raises(SystemExit):
        main(["show", str(src), "--targets"])
