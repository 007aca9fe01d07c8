"""Package layout for setuptools (the rest of the metadata is in pyproject.toml).

The repository's ``configs/``, ``data/`` and ``models/`` folders ship inside the package as ``physaug/configs``,
``physaug/data`` and ``physaug/models`` (package data), so that a wheel finds its presets, IK specs, sample clips
and demo models anywhere (:mod:`physaug.resources`), while the repository keeps its ``configs/...``,
``data/sample/...`` and ``models/...`` paths.
"""
from setuptools import find_packages, setup

setup(
    packages=[*find_packages("src"), "physaug.configs", "physaug.data", "physaug.models"],
    package_dir={"": "src", "physaug.configs": "configs", "physaug.data": "data", "physaug.models": "models"},
    package_data={"physaug": ["py.typed", "__init__.pyi"], "physaug.configs": ["*.toml", "*/*.toml"],
                  "physaug.data": ["sample/*.md", "sample/*/*.asf", "sample/*/*.amc", "sample/*/*.bvh"],
                  "physaug.models": ["*.pt", "*.csv", "*.json", "README.md"]},
    include_package_data=False,
)
