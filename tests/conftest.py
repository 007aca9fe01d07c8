"""Shared fixtures. ``shared_data`` is :func:`physaug.io.datasets.shared_data_dir` (``$PHYSAUG_SHARED``, else
../shared/data beside the project); tests that need it skip without it."""
from __future__ import annotations

from pathlib import Path

import pytest

from physaug.io.datasets import shared_data_dir

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "data" / "sample"


def _shared() -> Path | None:
    c = shared_data_dir()
    return c if (c / "INDEX.tsv").is_file() else None


@pytest.fixture(scope="session")
def shared_data() -> Path:
    p = _shared()
    if p is None:
        pytest.skip("../shared/data not present")
    return p


@pytest.fixture(scope="session")
def sample_dir() -> Path:
    return SAMPLE


@pytest.fixture(scope="session")
def cmu_walk(sample_dir):
    from physaug.io import load_motion

    return load_motion(sample_dir / "cmu" / "07_05-walk.amc")


@pytest.fixture(scope="session")
def cmu_kick(sample_dir):
    from physaug.io import load_motion

    return load_motion(sample_dir / "cmu" / "11_01-kick.amc")


@pytest.fixture(scope="session")
def hdm_kick(sample_dir):
    from physaug.io import load_motion

    return load_motion(sample_dir / "hdm05" / "HDM_bd_kickLFront1Reps_001_120.amc")
