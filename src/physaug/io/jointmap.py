"""User joint maps: which of a rig's joints each humanoid keypoint or body part is, in a TOML file.

```toml
# humanoid keypoint or body part = the rig's joint
[joints]
hip_l = "Thigh_L"
left_toe_tip = "Toe_L_end"
```

:func:`physaug.io.load_motion` attaches a map to the motion's skeleton (``skeleton.meta["joint_map"]``, the
file in ``meta["joint_map_file"]``), where :func:`physaug.humanoid.detect_convention` takes it over the
automatic mapping. Which map: the one passed, else the file named by ``$PHYSAUG_JOINT_MAP`` (what the
commands' ``--map FILE`` sets, so worker processes see it too), else ``<motion>.map.toml`` beside the motion,
else ``joint_map.toml`` in its folder.
"""
from __future__ import annotations

import os
from pathlib import Path

from physaug.errors import FormatError
from physaug.io.tomlfile import read_toml

ENV = "PHYSAUG_JOINT_MAP"


def read_joint_map(path: str | Path) -> dict[str, str]:
    """The ``[joints]`` table (or the top level) of a joint map: name -> joint name."""
    path = Path(path)
    d = read_toml(path, "joint map")
    table = d.get("joints", d)
    if not isinstance(table, dict) or not table:
        raise FormatError(path, 'a joint map needs a [joints] table of keypoint = "joint name"')
    for k, v in table.items():
        if not isinstance(v, str):
            raise FormatError(path, f"joint map entry {k} = {v!r}: the value must be a joint name (a string)")
    return {str(k): v for k, v in table.items()}


def find_joint_map(motion_path: str | Path) -> Path | None:
    """The joint map that applies to a motion file (see the module doc), or ``None``."""
    env = os.environ.get(ENV)
    if env:
        return Path(env)
    p = Path(motion_path)
    for c in (p.with_name(p.name + ".map.toml"), p.with_suffix(".map.toml"), p.parent / "joint_map.toml"):
        if c.is_file():
            return c
    return None


def use_joint_map(path: str | Path | None) -> None:
    """Make ``path`` the joint map of every motion this process and its workers load (``None``: no change).
    The file is read once here, so a bad map fails at once."""
    if path is None:
        return
    read_joint_map(path)
    os.environ[ENV] = str(Path(path).resolve())
