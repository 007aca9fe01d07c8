"""Bad input gives one FormatError naming the file, line and fault, and nothing else."""
import string

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from physaug.errors import FormatError
from physaug.io import load_amc, load_asf, load_bvh, load_motion, save_motion


@pytest.fixture(scope="module")
def small(tmp_path_factory, sample_dir):
    """A 12-frame AMC with its ASF, and the same motion as BVH."""
    d = tmp_path_factory.mktemp("small")
    m = load_motion(sample_dir / "cmu/11_01-kick.amc").slice(0, 12)
    save_motion(m, d / "k.amc")
    save_motion(m, d / "k.bvh")
    return d


def err(fn, *a):
    with pytest.raises(FormatError) as e:
        fn(*a)
    return e.value


def test_truncated_amc(small, tmp_path):
    text = (small / "k.amc").read_text()
    cut = text[: int(len(text) * 0.6)]
    cut = cut[: cut.rfind("\n")]  # end on a whole line inside a frame
    (tmp_path / "t.amc").write_text(cut)
    e = err(load_amc, tmp_path / "t.amc", small / "k.asf")
    assert "t.amc" in str(e) and e.line is not None and ("truncated" in str(e) or "values" in str(e))


def test_amc_joint_not_in_asf(small, tmp_path):
    text = (small / "k.amc").read_text().replace("\nlfemur ", "\nlfemurX ", 1)
    (tmp_path / "j.amc").write_text(text)
    e = err(load_amc, tmp_path / "j.amc", small / "k.asf")
    assert "'lfemurX' is not in the skeleton" in str(e) and e.line == text[: text.index("lfemurX")].count("\n") + 1


def test_amc_wrong_value_count(small, tmp_path):
    lines = (small / "k.amc").read_text().splitlines()
    k = next(i for i, l in enumerate(lines) if l.startswith("ltibia "))
    lines[k] += " 1.0"
    (tmp_path / "v.amc").write_text("\n".join(lines))
    e = err(load_amc, tmp_path / "v.amc", small / "k.asf")
    assert e.line == k + 1 and "2 values" in str(e)


def test_amc_nan(small, tmp_path):
    lines = (small / "k.amc").read_text().splitlines()
    k = next(i for i, l in enumerate(lines) if l.startswith("lfemur "))
    lines[k] = "lfemur nan 0 0"
    (tmp_path / "n.amc").write_text("\n".join(lines))
    e = err(load_amc, tmp_path / "n.amc", small / "k.asf")
    assert "non-finite" in str(e) and e.line is not None


def _asf_with_hierarchy(small, tmp_path, fn):
    text = (small / "k.asf").read_text()
    head, hier = text.split(":hierarchy")
    (tmp_path / "h.asf").write_text(head + ":hierarchy" + fn(hier))
    return tmp_path / "h.asf"


def test_asf_cycle(small, tmp_path):
    # lowerback is detached from root and thorax points back at it: a cycle
    p = _asf_with_hierarchy(small, tmp_path, lambda h: h.replace(" lowerback\n", "\n", 1)
                            .replace("    thorax ", "    thorax lowerback ", 1))
    e = err(load_asf, p)
    assert "cycle" in str(e) or "two parents" in str(e)


def test_asf_unknown_parent(small, tmp_path):
    p = _asf_with_hierarchy(small, tmp_path, lambda h: h.replace("  end", "    nosuchbone lfemur\n  end", 1))
    e = err(load_asf, p)
    assert "unknown parent 'nosuchbone'" in str(e) and e.line is not None


def test_bvh_wrong_channel_count(small, tmp_path):
    text = (small / "k.bvh").read_text().replace("CHANNELS 3 Zrotation Yrotation Xrotation",
                                                  "CHANNELS 2 Zrotation Yrotation Xrotation", 1)
    (tmp_path / "c.bvh").write_text(text)
    e = err(load_bvh, tmp_path / "c.bvh")
    assert "wrong channel count" in str(e) and e.line is not None


def test_bvh_short_frame_line(small, tmp_path):
    lines = (small / "k.bvh").read_text().splitlines()
    lines[-3] = " ".join(lines[-3].split()[:-1])
    (tmp_path / "s.bvh").write_text("\n".join(lines))
    e = err(load_bvh, tmp_path / "s.bvh")
    assert "values" in str(e) and e.line == len(lines) - 2


def test_bvh_truncated(small, tmp_path):
    lines = (small / "k.bvh").read_text().splitlines()
    (tmp_path / "t.bvh").write_text("\n".join(lines[:-4]))
    e = err(load_bvh, tmp_path / "t.bvh")
    assert "truncated" in str(e)


@pytest.mark.parametrize("suffix", [".amc", ".bvh", ".asf", ".npz", ".c3d"])
def test_empty_and_binary(tmp_path, suffix, small):
    from physaug.io.c3d import load_c3d

    loader = {".asf": load_asf, ".c3d": load_c3d}.get(suffix, lambda p: load_motion(p, skeleton=small / "k.asf"))
    (tmp_path / f"e{suffix}").write_bytes(b"")
    e = err(loader, tmp_path / f"e{suffix}")
    assert f"e{suffix}" in str(e)
    (tmp_path / f"g{suffix}").write_bytes(np.random.default_rng(0).bytes(3000))
    e = err(loader, tmp_path / f"g{suffix}")
    assert f"g{suffix}" in str(e)


def test_missing_file_and_unknown_suffix(tmp_path):
    assert "not found" in str(err(load_motion, tmp_path / "nope.bvh"))
    (tmp_path / "x.fbx").write_text("hi")
    assert "unknown motion format" in str(err(load_motion, tmp_path / "x.fbx"))


# --- property: mutated real files give a Motion or a FormatError, never another exception ----------
_junk = st.text(alphabet=string.printable + "äé\x00\x7f", max_size=12)


def _mutate(data, text: str) -> str:
    lines = text.splitlines()
    for _ in range(data.draw(st.integers(1, 3))):
        if not lines:
            break
        k = data.draw(st.integers(0, len(lines) - 1))
        op = data.draw(st.sampled_from(["delete", "dup", "replace_token", "junk_line", "truncate", "swap"]))
        if op == "delete":
            del lines[k]
        elif op == "dup":
            lines.insert(k, lines[k])
        elif op == "replace_token":
            toks = lines[k].split() or [""]
            toks[data.draw(st.integers(0, len(toks) - 1))] = data.draw(
                st.sampled_from(["nan", "inf", "-1e400", "{", "}", "", "x", "3", "-", "1e9", "JOINT", "End"]) | _junk)
            lines[k] = " ".join(toks)
        elif op == "junk_line":
            lines.insert(k, data.draw(_junk))
        elif op == "truncate":
            lines = lines[:k]
        elif op == "swap" and k + 1 < len(lines):
            lines[k], lines[k + 1] = lines[k + 1], lines[k]
    return "\n".join(lines)


SETTINGS = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture],
                    derandomize=True)


@SETTINGS
@given(data=st.data())
def test_mutated_amc(small, tmp_path, data):
    p = tmp_path / "m.amc"
    p.write_text(_mutate(data, (small / "k.amc").read_text()), encoding="latin-1", errors="replace")
    try:
        load_amc(p, small / "k.asf")
    except FormatError:
        pass


@SETTINGS
@given(data=st.data())
def test_mutated_asf(small, tmp_path, data):
    p = tmp_path / "m.asf"
    p.write_text(_mutate(data, (small / "k.asf").read_text()), encoding="latin-1", errors="replace")
    try:
        sk = load_asf(p)
    except FormatError:
        return
    try:
        load_amc(small / "k.amc", sk)
    except FormatError:
        pass


@SETTINGS
@given(data=st.data())
def test_mutated_bvh(small, tmp_path, data):
    p = tmp_path / "m.bvh"
    p.write_text(_mutate(data, (small / "k.bvh").read_text()), encoding="latin-1", errors="replace")
    try:
        load_bvh(p)
    except FormatError:
        pass
