"""Flight logs: PX4 ULog files <-> the tool's state trajectories, and identification of the
certified internal controller from them (issue 17, parts 2 and 3).

- :mod:`~ioext_pin.flightlog.frames`: PX4 NED / FRD <-> the tool's ENU / FLU, exactly;
- :mod:`~ioext_pin.flightlog.record`: :class:`FlightRecord`, the neutral in-memory flight;
- :mod:`~ioext_pin.flightlog.ulog_format`: the ULog binary format (writer);
- :mod:`~ioext_pin.flightlog.ulog_io`: :func:`write_ulog` with PX4's topics and rates;
- :mod:`~ioext_pin.flightlog.segments`, :mod:`~ioext_pin.flightlog.reader`: :func:`read_ulog`;
- :mod:`~ioext_pin.flightlog.trajectory`: states, Γ's conditioning, envelope, log references;
- :mod:`~ioext_pin.flightlog.excitation`: the identification flight's reference;
- :mod:`~ioext_pin.flightlog.identify`, :mod:`~ioext_pin.platforms.internal_file`: estimation of
  ``(m_c, J_c, K)`` and the identified-model TOML file.
"""
