"""Export of the outer loop as a dependency-free C99 library (``ioext export``).

- :mod:`~ioext_pin.export.outer_loop`: the complete outer loop as one CasADi Function, layouts;
- :mod:`~ioext_pin.export.gains`: tracking gains from defaults, a gains file, integral action;
- :mod:`~ioext_pin.export.controller`: step semantics and the in-process reference controller;
- :mod:`~ioext_pin.export.vectors`: reference vectors replayed from simulated scenarios;
- :mod:`~ioext_pin.export.library`: the generator (C sources, header, build files, README);
- :mod:`~ioext_pin.export.build`: the folder's Makefile run from Python;
- :mod:`~ioext_pin.export.cost`: operation counts, flop bound, the C bench;
- :mod:`~ioext_pin.export.sil`: the built library through ctypes (software in the loop);
- :mod:`~ioext_pin.export.verify`: library vs in-process law, open loop and in the simulator's
  closed loop (:mod:`ioext_pin.export.sim_controller`).
"""
