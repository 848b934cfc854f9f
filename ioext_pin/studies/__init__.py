"""Studies above the simulator and the linear analysis: a scenario resolved once
(:mod:`~ioext_pin.studies.setup`), the paper's studies (:mod:`~ioext_pin.studies.paper`),
Monte Carlo through executors (:mod:`~ioext_pin.studies.montecarlo`), statistics
(:mod:`~ioext_pin.studies.statistics`), run archives (:mod:`~ioext_pin.studies.archive`) and
the figures of runs (:mod:`~ioext_pin.studies.figures`: results are data, figures are views)."""
