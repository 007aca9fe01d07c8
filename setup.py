"""Package layout for setuptools (the rest of the metadata is in pyproject.toml).

The repository's ``configs/`` and ``data/`` folders ship inside the package as ``physaug/configs`` and
``physaug/data`` (package data), so that a wheel finds its presets, IK specs and sample clips anywhere
(:mod:`physaug.resources`), while the repository keeps its ``configs/...`` and ``data/sample/...`` paths.
"""
from setuptools import find_packages, setup

setup(
    packages=[*find_packages("src"), "physaug.configs", "physaug.data"],
    package_dir={"": "src", "physaug.configs": "configs", "physaug.data": "data"},
    package_data={"physaug": ["py.typed", "__init__.pyi"], "physaug.configs": ["*.toml", "*/*.toml"],
                  "physaug.data": ["sample/*.md", "sample/*/*.asf", "sample/*/*.amc", "sample/*/*.bvh"]},
    include_package_data=False,
)
