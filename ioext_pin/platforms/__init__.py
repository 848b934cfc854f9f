"""Instances of the engine: platforms loaded from URDF + platform files through Pinocchio
(:mod:`~ioext_pin.platforms.model`), the rigid-body equations
(:mod:`~ioext_pin.platforms.rigid_body`),
the multirotor input-output extension problem (:mod:`~ioext_pin.platforms.quadrotor`) and a planar
example (:mod:`~ioext_pin.platforms.pvtol`)."""
