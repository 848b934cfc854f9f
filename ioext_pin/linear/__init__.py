"""Linear analysis of the closed loops with python-control on top of exact CasADi Jacobians.

Modules (one concept each):

- :mod:`~ioext_pin.linear.design` -- designed error dynamics of a set of tracking gains
  (``control.StateSpace``, poles, ``control.damp``, step / initial-condition responses);
- :mod:`~ioext_pin.linear.loop` -- the simulator's closed loop (true plant + internal controller
  + compensator + tracking law) and its exact linearization in error coordinates;
- :mod:`~ioext_pin.linear.modes` -- pole matching, remaining modes, PBH / observability-matrix
  tests;
- :mod:`~ioext_pin.linear.robustness` -- mass / inertia mismatch: relative equilibria, pole
  migration, stability boundary by bisection, steady-state error predicted vs simulated;
- :mod:`~ioext_pin.linear.zeros` -- transmission zeros of the tool-tip velocity task;
- :mod:`~ioext_pin.linear.verification` and :mod:`~ioext_pin.linear.plots` -- everything behind
  ``ioext verify`` (report dictionary, figures).
"""
