"""Analyses of the decoupling matrix Gamma(x): compiled batch evaluation
(:mod:`~ioext_pin.gamma.batch`, its certified sigma_min path in
:mod:`~ioext_pin.gamma.sigma_min_kernel`), singularity maps (:mod:`~ioext_pin.gamma.maps`),
closed forms (:mod:`~ioext_pin.gamma.closed_form`), worst-case search
(:mod:`~ioext_pin.gamma.worst_case`) and the auxiliary-rotor mounting study
(:mod:`~ioext_pin.gamma.mounting`)."""
