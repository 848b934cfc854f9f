"""Sub-commands of the ``ioext`` CLI, discovered by :mod:`ioext_pin.cli` (one module each)."""
