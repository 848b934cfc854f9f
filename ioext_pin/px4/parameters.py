"""PX4's multicopter-controller parameters by PX4's names, with the defaults of PX4 v1.15.2.

Each default is the ``PARAM_DEFINE_*`` (or ``module.yaml`` ``default:``) of the file named in
:data:`SOURCES` at the commit :data:`ioext_pin.px4.PX4_COMMIT`. Units are PX4's: gains of the
velocity loop in (m/s^2)/(m/s) and 1/s, attitude gains 1/s, rate gains in normalized torque per
rad/s, angles in degrees, thrust normalized to ``[0, 1]`` of the legacy rotors' maximum, rates
in Hz (``IMU_GYRO_RATEMAX``, ``IMU_INTEG_RATE``) or microseconds (``EKF2_PREDICT_US``).

``MPC_USE_HTE`` (1) runs PX4's hover-thrust estimator (:mod:`ioext_pin.px4.hover_thrust`,
HTE_* parameters), which replaces MPC_THR_HOVER in flight once its estimate is valid.

The loop rates follow from three of them (PX4 runs each loop on its input topic):
the rate loop on ``vehicle_angular_velocity`` at ``IMU_GYRO_RATEMAX`` (400 Hz), the attitude
loop on ``vehicle_attitude`` at ``IMU_INTEG_RATE`` (200 Hz), the velocity loop on
``vehicle_local_position``, published by EKF2 once per filter update, every
``EKF2_PREDICT_US`` (10 ms: 100 Hz).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ioext_pin.errors import ConfigError
from ioext_pin.schema import did_you_mean

__all__ = ["DEFAULTS", "SOURCES", "Px4Parameters"]

_POS = "src/modules/mc_pos_control/multicopter_position_control_gain_params.c"
_LIM = "src/modules/mc_pos_control/multicopter_position_control_limits_params.c"
_MPC = "src/modules/mc_pos_control/multicopter_position_control_params.c"
_ATT = "src/modules/mc_att_control/mc_att_control_params.c"
_RATE = "src/modules/mc_rate_control/mc_rate_control_params.c"
_GYRO = "src/modules/sensors/vehicle_angular_velocity/imu_gyro_parameters.c"
_IMU = "src/modules/sensors/vehicle_imu/imu_parameters.c"
_EKF = "src/modules/ekf2/module.yaml"
_HTE = "src/modules/mc_hover_thrust_estimator/hover_thrust_estimator_params.c"

#: name -> (default, source file)
_TABLE: dict[str, tuple[float, str]] = {
    "MPC_XY_VEL_P_ACC": (1.8, _POS), "MPC_XY_VEL_I_ACC": (0.4, _POS),
    "MPC_XY_VEL_D_ACC": (0.2, _POS), "MPC_Z_VEL_P_ACC": (4.0, _POS),
    "MPC_Z_VEL_I_ACC": (2.0, _POS), "MPC_Z_VEL_D_ACC": (0.0, _POS),
    "MPC_XY_VEL_MAX": (12.0, _LIM), "MPC_Z_VEL_MAX_UP": (3.0, _LIM),
    "MPC_Z_VEL_MAX_DN": (1.5, _LIM), "MPC_TILTMAX_AIR": (45.0, _LIM),
    "MPC_THR_MIN": (0.12, _LIM), "MPC_THR_MAX": (1.0, _LIM), "MPC_ACC_DECOUPLE": (1.0, _LIM),
    "MPC_THR_HOVER": (0.5, _MPC), "MPC_THR_XY_MARG": (0.3, _MPC), "MPC_VELD_LP": (5.0, _MPC),
    "MPC_USE_HTE": (1.0, _MPC), "HTE_HT_NOISE": (0.0036, _HTE), "HTE_ACC_GATE": (3.0, _HTE),
    "HTE_HT_ERR_INIT": (0.1, _HTE), "HTE_VXY_THR": (10.0, _HTE), "HTE_VZ_THR": (2.0, _HTE),
    "HTE_THR_RANGE": (0.2, _HTE),
    "MC_ROLL_P": (6.5, _ATT), "MC_PITCH_P": (6.5, _ATT), "MC_YAW_P": (2.8, _ATT),
    "MC_YAW_WEIGHT": (0.4, _ATT), "MC_ROLLRATE_MAX": (220.0, _ATT),
    "MC_PITCHRATE_MAX": (220.0, _ATT), "MC_YAWRATE_MAX": (200.0, _ATT),
    "MC_ROLLRATE_P": (0.15, _RATE), "MC_ROLLRATE_I": (0.2, _RATE),
    "MC_ROLLRATE_D": (0.003, _RATE), "MC_ROLLRATE_FF": (0.0, _RATE),
    "MC_ROLLRATE_K": (1.0, _RATE), "MC_RR_INT_LIM": (0.3, _RATE),
    "MC_PITCHRATE_P": (0.15, _RATE), "MC_PITCHRATE_I": (0.2, _RATE),
    "MC_PITCHRATE_D": (0.003, _RATE), "MC_PITCHRATE_FF": (0.0, _RATE),
    "MC_PITCHRATE_K": (1.0, _RATE), "MC_PR_INT_LIM": (0.3, _RATE),
    "MC_YAWRATE_P": (0.2, _RATE), "MC_YAWRATE_I": (0.1, _RATE), "MC_YAWRATE_D": (0.0, _RATE),
    "MC_YAWRATE_FF": (0.0, _RATE), "MC_YAWRATE_K": (1.0, _RATE), "MC_YR_INT_LIM": (0.3, _RATE),
    "IMU_GYRO_CUTOFF": (40.0, _GYRO), "IMU_DGYRO_CUTOFF": (30.0, _GYRO),
    "IMU_GYRO_RATEMAX": (400.0, _GYRO), "IMU_INTEG_RATE": (200.0, _IMU),
    "EKF2_PREDICT_US": (10000.0, _EKF),
}

DEFAULTS: dict[str, float] = {k: v for k, (v, _) in _TABLE.items()}
SOURCES: dict[str, str] = {k: s for k, (_, s) in _TABLE.items()}

#: parameters that must be > 0 (gains may be 0; these divide or set a rate)
_POSITIVE = ("MPC_XY_VEL_P_ACC", "MPC_THR_HOVER", "MPC_THR_MAX", "MPC_TILTMAX_AIR",
             "IMU_GYRO_RATEMAX", "IMU_INTEG_RATE", "EKF2_PREDICT_US", "MPC_VELD_LP",
             "MC_ROLLRATE_MAX", "MC_PITCHRATE_MAX", "MC_YAWRATE_MAX", "MPC_XY_VEL_MAX")


@dataclass(frozen=True)
class Px4Parameters:
    """A full parameter set (every name of :data:`DEFAULTS`), hashable, read by :meth:`get`.

    Attributes
    ----------
    values : ``(name, value)`` pairs in :data:`DEFAULTS` order.
    source : where the non-default values come from (``"defaults"``, ``"[internal]"``, a log).
    """

    values: tuple[tuple[str, float], ...]
    source: str = "defaults"

    @classmethod
    def defaults(cls) -> Px4Parameters:
        """PX4 v1.15.2's defaults."""
        return cls(tuple(DEFAULTS.items()))

    @classmethod
    def from_mapping(cls, overrides: Mapping[str, Any], source: str,
                     where: str = "internal.parameters", strict: bool = True) -> Px4Parameters:
        """The defaults with ``overrides`` (PX4 names) applied. ``strict``: an unknown name is
        an error (a scenario); otherwise it is skipped (a log carries every PX4 parameter).

        Raises ConfigError for an unknown name (strict), a non-number, a non-finite or negative
        value, a zero where one divides, or an inconsistent set (module docstring of
        :func:`check`)."""
        values = dict(DEFAULTS)
        for name, value in overrides.items():
            if name not in DEFAULTS:
                if strict:
                    raise ConfigError(f"unknown PX4 parameter '{where}.{name}'"
                                      f"{did_you_mean(name, tuple(DEFAULTS))} (the names of "
                                      "ioext_pin.px4.parameters.DEFAULTS)")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{where}.{name} must be a number, got {value!r}")
            values[name] = float(value)
        params = cls(tuple(values.items()), source)
        problem = params.problem()
        if problem is not None:
            raise ConfigError(f"{where}: {problem}")
        return params

    def get(self, name: str) -> float:
        """The value of the PX4 parameter ``name``."""
        for key, value in self.values:
            if key == name:
                return value
        raise KeyError(name)

    def problem(self) -> str | None:
        """Why this set cannot fly (one line), or None."""
        v = dict(self.values)
        for name, value in v.items():
            if not math.isfinite(value) or value < 0.0:
                return f"{name} must be a finite number >= 0, got {value:g}"
        for name in _POSITIVE:
            if v[name] <= 0.0:
                return f"{name} must be > 0, got {v[name]:g}"
        if not v["MPC_THR_MIN"] < v["MPC_THR_HOVER"] < v["MPC_THR_MAX"] <= 1.0:
            return ("need MPC_THR_MIN < MPC_THR_HOVER < MPC_THR_MAX <= 1, got "
                    f"{v['MPC_THR_MIN']:g}, {v['MPC_THR_HOVER']:g}, {v['MPC_THR_MAX']:g}")
        if v["MPC_TILTMAX_AIR"] > 89.0:
            return f"MPC_TILTMAX_AIR must be <= 89 deg, got {v['MPC_TILTMAX_AIR']:g}"
        if v["MC_YAW_WEIGHT"] > 1.0:
            return f"MC_YAW_WEIGHT must be in [0, 1], got {v['MC_YAW_WEIGHT']:g}"
        for name in ("IMU_GYRO_CUTOFF", "IMU_DGYRO_CUTOFF"):
            if v[name] >= v["IMU_GYRO_RATEMAX"] / 2.0:
                return (f"{name} = {v[name]:g} Hz must be below half of IMU_GYRO_RATEMAX "
                        f"({v['IMU_GYRO_RATEMAX']:g} Hz)")
        return None

    def changed(self) -> dict[str, float]:
        """The values that differ from :data:`DEFAULTS`."""
        return {k: v for k, v in self.values if v != DEFAULTS[k]}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the release, the changed values and their source."""
        from ioext_pin.px4 import PX4_COMMIT, PX4_RELEASE

        return {"kind": "px4", "release": PX4_RELEASE, "commit": PX4_COMMIT,
                "changed": self.changed(), "source": self.source}
