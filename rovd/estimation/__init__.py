"""State estimation (paper §IV): pure code over floats and small arrays, no I/O, no clocks.
Frames (world ↔ body, Table I) are :mod:`rovd.frames`.

* :mod:`.butterworth`: 2nd-order low-pass Butterworth (bilinear transform) and the depth filter;
* :mod:`.gyro_reset`: step-free re-referencing of the drifting LN-200 heading;
* :mod:`.velocity`: per-DOF Kalman velocity filter with outlier gating;
* :mod:`.estimator`: :class:`Estimator`, measurements → :class:`VehicleState`.
"""

from rovd.estimation.butterworth import Butterworth2, DepthFilter, butter2_lowpass
from rovd.estimation.estimator import Estimator, VehicleState
from rovd.estimation.gyro_reset import GyroDriftReset
from rovd.estimation.velocity import KalmanVelocity

__all__ = [
    "Butterworth2",
    "DepthFilter",
    "Estimator",
    "GyroDriftReset",
    "KalmanVelocity",
    "VehicleState",
    "butter2_lowpass",
]
