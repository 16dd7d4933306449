"""State estimation (paper §IV): pure code over floats and small arrays, no I/O, no clocks.
Frames (world ↔ body, Table I) are :mod:`rovd.frames`.

* :mod:`.butterworth`: 2nd-order low-pass Butterworth (bilinear transform) and the depth filter;
* :mod:`.gyro_reset`: step-free re-referencing of the drifting LN-200 heading;
* :mod:`.velocity`: per-DOF Kalman velocity filter with outlier gating;
* :mod:`.freshness`: the one rule that says whether a sensor is stale;
* :mod:`.motion`: what the vehicle can do (force, speed, acceleration bounds per DOF);
* :mod:`.beliefs`: which sensors are suspect, why, and the events when that changes;
* :mod:`.estimator`: :class:`Estimator`, measurements → :class:`VehicleState` (the ``sharps``
  suite: the JHUROV);
* :mod:`.horizontal`: DVL dead reckoning corrected by USBL fixes at their time of validity;
* :mod:`.dvl_usbl`: :class:`DvlUsblEstimator`, the ``dvl_usbl`` suite (DVL, USBL, AHRS, depth);
* :mod:`.suites`: :func:`make_estimator`, the estimator of a config's suite.

The names below load on first use (:mod:`rovd.lazy`): importing the package costs nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rovd.lazy import lazy_exports

if TYPE_CHECKING:
    from rovd.estimation.beliefs import Belief
    from rovd.estimation.butterworth import Butterworth2, DepthFilter, butter2_lowpass
    from rovd.estimation.dvl_usbl import DvlUsblEstimator
    from rovd.estimation.estimator import Estimator, VehicleState
    from rovd.estimation.freshness import Freshness, FreshnessRule, Verdict
    from rovd.estimation.gyro_reset import GyroDriftReset
    from rovd.estimation.horizontal import HorizontalFilter
    from rovd.estimation.suites import make_estimator
    from rovd.estimation.velocity import KalmanVelocity

__all__ = [
    "Belief",
    "Butterworth2",
    "DepthFilter",
    "DvlUsblEstimator",
    "Estimator",
    "Freshness",
    "FreshnessRule",
    "GyroDriftReset",
    "HorizontalFilter",
    "KalmanVelocity",
    "VehicleState",
    "Verdict",
    "butter2_lowpass",
    "make_estimator",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "rovd.estimation.beliefs": ("Belief",),
        "rovd.estimation.butterworth": ("Butterworth2", "DepthFilter", "butter2_lowpass"),
        "rovd.estimation.dvl_usbl": ("DvlUsblEstimator",),
        "rovd.estimation.estimator": ("Estimator", "VehicleState"),
        "rovd.estimation.freshness": ("Freshness", "FreshnessRule", "Verdict"),
        "rovd.estimation.gyro_reset": ("GyroDriftReset",),
        "rovd.estimation.horizontal": ("HorizontalFilter",),
        "rovd.estimation.suites": ("make_estimator",),
        "rovd.estimation.velocity": ("KalmanVelocity",),
    },
)
