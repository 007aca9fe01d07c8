"""Config values checked against their dataclass fields' annotations (physaug.fields)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from physaug.errors import ValidationError
from physaug.fields import check_field_types


@dataclass
class _C:
    n: int = 1
    x: float = 0.0
    on: bool = False
    name: str = "a"
    sizes: tuple = (1, 2)
    opt: float | None = None
    steps: tuple | str = "auto"
    table: dict | None = None
    arr: np.ndarray | None = None


@pytest.mark.parametrize("good", [
    {"n": 3}, {"n": np.int64(3)}, {"x": 2}, {"x": 0.5}, {"x": np.float32(0.5)}, {"on": True}, {"on": np.bool_(False)},
    {"name": "b"}, {"sizes": [3, 4.5]}, {"sizes": np.array([1, 2])}, {"opt": None}, {"opt": 1.5}, {"steps": "auto"},
    {"steps": [3, 6]}, {"table": {"a": 1}}, {"table": None}, {"arr": "anything: arrays are left to the caller"},
    {"unknown": "left to the caller"}])
def test_values_of_the_field_types_pass(good):
    check_field_types(_C, good, "cfg")


@pytest.mark.parametrize("bad, msg", [
    ({"n": 2.0}, "n must be int"), ({"n": True}, "n must be int"), ({"n": "3"}, "n must be int"),
    ({"x": True}, "x must be float"), ({"x": "0.1"}, "x must be float"), ({"on": "false"}, "on must be bool"),
    ({"on": 1}, "on must be bool"), ({"name": 1}, "name must be str"), ({"sizes": 3}, "sizes must be a list of numbers"),
    ({"sizes": [1, "2"]}, "sizes must be a list"), ({"sizes": [True]}, "sizes must be a list"),
    ({"opt": "none"}, "opt must be float or None"), ({"steps": 3}, "steps must be a list of numbers or str"),
    ({"table": [1]}, "table must be dict or None")])
def test_values_of_other_types_are_refused_with_the_key(bad, msg):
    with pytest.raises(ValidationError, match=rf"^cfg: {msg}"):
        check_field_types(_C, bad, "cfg")
