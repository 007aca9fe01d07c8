"""Manifest resume semantics and atomic writes."""
import json
from pathlib import Path

import pytest

from physaug.io.atomic import atomic_write_text
from physaug.io.manifest import Manifest, read_manifest, write_run_info


def test_manifest_resume_and_torn_line(tmp_path):
    p = tmp_path / "m.jsonl"
    m = Manifest(p)
    m.append({"id": "a", "v": 1})
    m.append({"id": "b", "v": 2})
    with open(p, "a") as f:  # a kill in the middle of a write
        f.write('{"id": "c", "v"')
    m2 = Manifest(p)
    assert "a" in m2 and "b" in m2 and "c" not in m2
    m2.append({"id": "c", "v": 3})
    rows = read_manifest(p)
    assert [r["id"] for r in rows] == ["a", "b", "c"]
    with pytest.raises(KeyError):
        m2.append({"v": 4})


def test_atomic_write_keeps_old_file_on_failure(tmp_path):
    p = tmp_path / "x.txt"
    atomic_write_text(p, "old")
    from physaug.io.atomic import atomic_write

    def boom(tmp):
        tmp.write_text("half")
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        atomic_write(p, boom)
    assert p.read_text() == "old" and len(list(tmp_path.iterdir())) == 1


def test_run_info(tmp_path):
    write_run_info(tmp_path, {"seed": 3})
    d = json.loads((tmp_path / "run.json").read_text())
    assert d["config"]["seed"] == 3 and d["versions"]["numpy"]


def test_run_info_records_the_cpu_and_the_numerics_in_effect(tmp_path, monkeypatch):
    from physaug.io.manifest import versions

    monkeypatch.setenv("MKL_CBWR", "AVX2")
    monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
    write_run_info(tmp_path, {})
    v = json.loads((tmp_path / "run.json").read_text())["versions"]
    assert v["numerics"]["MKL_CBWR"] == "AVX2" and v["numerics"]["ONEDNN_MAX_CPU_ISA"] is None
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file() and "model name" in cpuinfo.read_text():
        assert v["cpu"] and v["cpu"] in cpuinfo.read_text()
    import torch  # loaded: its kernel level is recorded too

    assert versions()["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability()
