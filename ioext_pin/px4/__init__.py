"""PX4's multicopter controller as an internal-controller kind (``[internal] kind = "px4"``).

Read from PX4-Autopilot **v1.15.2** (commit ``4817c0618a1286846116e90c6eb8919efaa013cf``, the
release branch's "mRo boards: Fix for USART clock selection (#23524)"); every stage cites its
source file in its docstring:

- :mod:`~ioext_pin.px4.parameters`: the parameters by PX4's names with that release's defaults;
- :mod:`~ioext_pin.px4.stages`: velocity PID with acceleration feed-forward, thrust vector to
  attitude with tilt and thrust limits, quaternion attitude P with yaw weight, rate PID with
  feed-forward, the gyro and derivative filters, the control allocation onto the legacy rotors;
- :mod:`~ioext_pin.px4.hover_thrust`: the hover-thrust estimator (MPC_USE_HTE);
- :mod:`~ioext_pin.px4.loop`: the three loops at PX4's rates on the plant's state (frames
  ENU/FLU to NED/FRD), producing the plant's ``v1 = [d2f3, tau]``.
"""

__all__ = ["PX4_COMMIT", "PX4_RELEASE"]

PX4_RELEASE = "v1.15.2"
PX4_COMMIT = "4817c0618a1286846116e90c6eb8919efaa013cf"
