"""Build configuration that pyproject.toml cannot express: the top-level ``urdf/`` folder (where
users look for the robot descriptions) is shipped inside the package as ``ioext_pin.urdf``."""

from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["ioext_pin*"]) + ["ioext_pin.urdf"],
    package_dir={"ioext_pin.urdf": "urdf"},
)
