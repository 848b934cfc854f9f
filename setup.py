"""Build configuration that pyproject.toml cannot express: the top-level ``urdf/`` folder (where
users look for the robot descriptions) is shipped inside the package as ``ioext_pin.urdf``.

Namespace discovery: the data folders (``templates/``, ``export/templates/``) are packages too,
so setuptools ships them without its "package would be ignored" warning (the files themselves
are listed in pyproject's ``package-data``; ``tests/test_wheel.py`` checks the wheel holds every
file)."""

from setuptools import find_namespace_packages, setup

setup(
    packages=find_namespace_packages(include=["ioext_pin*"], exclude=["*__pycache__*"])
    + ["ioext_pin.urdf"],
    package_dir={"ioext_pin.urdf": "urdf"},
)
