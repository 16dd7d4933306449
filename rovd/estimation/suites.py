"""The estimator of a vehicle config: one per sensor suite (``[estimation] suite``).

* ``sharps``: :class:`~rovd.estimation.estimator.Estimator`, the JHUROV's (paper §IV);
* ``dvl_usbl``: :class:`~rovd.estimation.dvl_usbl.DvlUsblEstimator`, DVL + USBL + AHRS + depth.

Both take the same inputs (the sensors' freshness rules, the vehicle's speed and acceleration
bounds from its model and thrusters for the gates' physical terms) and offer what the daemon
uses: ``update``, ``ingest``, ``state``, ``verdict``, ``stale_sensors``, ``suspect_sensors``,
``belief``, ``events``, ``kf`` (DOF → ``sigma``, ``restarts``, ``initialized``), ``freshness``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rovd.estimation.dvl_usbl import DvlUsblEstimator
from rovd.estimation.estimator import Estimator, accel_bounds, speed_bounds

if TYPE_CHECKING:
    from rovd.config import RovdConfig


def make_estimator(cfg: RovdConfig) -> Estimator | DvlUsblEstimator:
    """The estimator of ``cfg``'s suite, built from its estimation settings, its sensors'
    freshness rules and its vehicle's bounds (``Estimator.from_config`` for ``sharps``)."""
    if cfg.estimation.suite == "sharps":
        return Estimator.from_config(cfg)
    return DvlUsblEstimator(
        cfg.estimation, cfg.sensors.freshness_rules(), accel_bounds(cfg), speed_bounds(cfg)
    )
