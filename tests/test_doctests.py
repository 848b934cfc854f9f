"""The Examples sections of the public entry points run as doctests."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["ioext_pin.engine.conditioning", "ioext_pin.engine.theorem",
           "ioext_pin.platforms.model", "ioext_pin.platforms.quadrotor"]


@pytest.mark.parametrize("name", MODULES)
def test_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
