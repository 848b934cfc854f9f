"""Bundled robot descriptions (URDF + platform files), shipped in the wheel as ``ioext_pin.urdf``.

This folder stays at the top of the source tree, where users look for robot descriptions;
``setup.py`` maps it to the package ``ioext_pin.urdf`` so that
``importlib.resources.files("ioext_pin.urdf")`` finds it in an installed wheel too.
"""
