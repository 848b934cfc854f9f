"""The package surface: lazy exports visible to dir() (tab completion), typing marker shipped."""

from __future__ import annotations

from pathlib import Path

import ioext_pin
import ioext_pin.sim
from ioext_pin.commands.play import remote_hint


def test_dir_lists_the_lazy_exports():
    assert set(ioext_pin.__all__) <= set(dir(ioext_pin))
    assert {"check", "load_platform", "__version__"} <= set(dir(ioext_pin))
    assert {"simulate", "SimResult", "load_scenario"} <= set(dir(ioext_pin.sim))
    for name in ioext_pin.sim.__all__:                 # every listed name resolves
        assert getattr(ioext_pin.sim, name) is not None


def test_py_typed_is_shipped():
    root = Path(ioext_pin.__file__).parent
    assert (root / "py.typed").is_file()
    pyproject = (root.parent / "pyproject.toml").read_text()
    assert '"py.typed"' in pyproject


def test_live_viewer_says_how_to_tunnel_to_it():
    hint = remote_hint("http://127.0.0.1:7003/static/")
    assert hint.startswith("from another machine: ssh -L 7003:127.0.0.1:7003 USER@")
    assert hint.endswith("open http://127.0.0.1:7003/static/ there")
