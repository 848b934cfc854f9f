"""The problem-agnostic Theorem 1 engine: Lie derivatives (:mod:`~ioext_pin.engine.lie`), the
paper's subsystems and their composition (:mod:`~ioext_pin.engine.systems`), relative degree,
Conditions 1 and 2, Gamma and the compensator (:mod:`~ioext_pin.engine.theorem`), the tracking law
(:mod:`~ioext_pin.engine.tracking`) and operating envelopes (:mod:`~ioext_pin.engine.envelope`).
Nothing here knows about rotors or quadrotors."""
