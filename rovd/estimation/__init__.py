"""State estimation (paper §IV): pure code over floats and small arrays, no I/O, no clocks.
Frames (world ↔ body, Table I) are :mod:`rovd.frames`.

* :mod:`.butterworth`: 2nd-order low-pass Butterworth (bilinear transform) and the depth filter;
* :mod:`.gyro_reset`: step-free re-referencing of the drifting LN-200 heading;
* :mod:`.velocity`: per-DOF Kalman velocity filter with outlier gating;
* :mod:`.freshness`: the one rule that says whether a sensor is stale;
* :mod:`.motion`: what the vehicle can do (force, speed, acceleration bounds per DOF);
* :mod:`.beliefs`: which sensors are suspect, why, and the events when that changes;
* :mod:`.estimator`: :class:`Estimator`, measurements → :class:`VehicleState`.

The names below load on first use (:mod:`rovd.lazy`): importing the package costs nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rovd.lazy import lazy_exports

if TYPE_CHECKING:
    from rovd.estimation.beliefs import Belief
    from rovd.estimation.butterworth import Butterworth2, DepthFilter, butter2_lowpass
    from rovd.estimation.estimator import Estimator, VehicleState
    from rovd.estimation.freshness import Freshness, FreshnessRule, Verdict
    from rovd.estimation.gyro_reset import GyroDriftReset
    from rovd.estimation.velocity import KalmanVelocity

__all__ = [
    "Belief",
    "Butterworth2",
    "DepthFilter",
    "Estimator",
    "Freshness",
    "FreshnessRule",
    "GyroDriftReset",
    "KalmanVelocity",
    "VehicleState",
    "Verdict",
    "butter2_lowpass",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "rovd.estimation.beliefs": ("Belief",),
        "rovd.estimation.butterworth": ("Butterworth2", "DepthFilter", "butter2_lowpass"),
        "rovd.estimation.estimator": ("Estimator", "VehicleState"),
        "rovd.estimation.freshness": ("Freshness", "FreshnessRule", "Verdict"),
        "rovd.estimation.gyro_reset": ("GyroDriftReset",),
        "rovd.estimation.velocity": ("KalmanVelocity",),
    },
)
