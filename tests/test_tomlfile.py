"""One reader for every TOML config and spec: a clear error naming the file."""
from __future__ import annotations

import pytest

from physaug.errors import ValidationError


def test_read_toml_errors_name_the_file(tmp_path):
    from physaug.io.tomlfile import read_toml

    good = tmp_path / "a.toml"
    good.write_text('x = 1\n[s]\ny = "z"\n')
    assert read_toml(good) == {"x": 1, "s": {"y": "z"}}
    with pytest.raises(ValidationError, match=r"IK spec .*nope\.toml: not found"):
        read_toml(tmp_path / "nope.toml", "IK spec")
    bad = tmp_path / "bad.toml"
    bad.write_text("x = = 1\n")
    with pytest.raises(ValidationError, match=r"bad\.toml: not valid TOML"):
        read_toml(bad)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00x")
    with pytest.raises(ValidationError, match="cannot be read"):
        read_toml(binary)


@pytest.mark.parametrize("loader", ["ik", "pipeline", "ppo", "cvae"])
def test_every_config_loader_reports_bad_toml(loader, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[unclosed\n")
    if loader == "ik":
        from physaug.augment.ik import load_spec as load
    elif loader == "pipeline":
        from physaug.pipeline import load_config as load
    elif loader == "ppo":
        from physaug.physics.ppo.train import load_config as load
    else:
        from physaug.augment.cvae.train import load_config as load
    with pytest.raises(ValidationError, match=r"bad\.toml: not valid TOML"):
        load(bad)
    with pytest.raises(ValidationError, match="not found"):
        load(tmp_path / "missing.toml")
