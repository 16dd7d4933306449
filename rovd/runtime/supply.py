"""The supply voltage the allocator works with, each tick: measured when fresh, else a fallback.

Thrust curves are compensated for the supply voltage (``rovd.control.thrust_curve``): the
allocator's commands and limits depend on it. Each tick the ``power`` sensor's latest voltage
goes to :meth:`rovd.control.allocation.Allocator.set_supply` when the one freshness rule
(``estimator.verdict("power", now)``) calls it fresh. When it is stale, never arrived, or the
sensor is off, the allocator gets the fallback instead: ``sensors.power.fallback_volts`` when
configured (the battery's end-of-discharge voltage: a voltage below the true one understates the
thrusters' authority, so saturation is flagged and adaptation frozen whenever it truly
saturates, at the price of up to ``(V / V_fallback)^γ`` more thrust than asked; the safe side
for the §V-F freeze), else each curve's table voltage. Status and the log say which voltage is
in use and why.

Only a vehicle with curve thrusters has one (:meth:`SupplyFeed.for_vehicle`); a vehicle on the
linear ``k_t`` model never touches the allocator's supply.
"""

from __future__ import annotations

import logging
import math
from typing import Any

from rovd.config import RovdConfig
from rovd.control.allocation import Allocator

log = logging.getLogger("rovd")


class SupplyFeed:
    """Chooses the supply voltage each tick and hands it to the allocator."""

    def __init__(self, allocator: Allocator, fallback_volts: float | None, sensor_on: bool):
        self.allocator = allocator
        self.fallback_volts = fallback_volts
        self.sensor_on = sensor_on
        self.volts = fallback_volts  # None: each curve's table voltage
        self.source = "fallback"
        self.why = "no reading yet"
        allocator.set_supply(fallback_volts)

    @classmethod
    def for_vehicle(cls, cfg: RovdConfig, allocator: Allocator) -> SupplyFeed | None:
        """The feed of a vehicle with curve thrusters; None for one without."""
        if all(t.curve is None for t in cfg.thrusters.unit):
            return None
        power = cfg.sensors.power
        return cls(allocator, power.fallback_volts, power.enabled)

    def update(self, estimator: Any, measurement: Any, now: float) -> None:
        """This tick's voltage: ``measurement`` (the power driver's latest) if fresh by
        ``estimator.verdict("power", now)``, else the fallback."""
        volts: float | None = None
        if not self.sensor_on:
            why = "sensors.power is not enabled"
        else:
            verdict = estimator.verdict("power", now)
            if verdict.stale or measurement is None:
                why = f"power {verdict.reason or 'absent'}"
            else:
                v = measurement.values.get("voltage", math.nan)
                if math.isfinite(v) and v > 0.0:
                    volts, why = float(v), ""
                else:
                    why = "power reading not a voltage"
        if volts is not None:
            if self.source != "measured":
                log.info("supply: measured %.2f V now in use (%s before)", volts, self.why)
            self.source, self.why = "measured", ""
        else:
            volts = self.fallback_volts
            if self.source != "fallback" or why != self.why:
                # none yet at start-up is expected; losing a reading is the operator's news
                level = logging.INFO if why == "power never" else logging.WARNING
                log.log(level, "supply: %s; thrust curves at %s", why, self._fallback_text())
            self.source, self.why = "fallback", why
        if volts != self.volts:
            self.allocator.set_supply(volts)
            self.volts = volts

    def _fallback_text(self) -> str:
        if self.fallback_volts is not None:
            return f"the configured fallback {self.fallback_volts:g} V"
        return "each curve's table voltage (sensors.power.fallback_volts not set)"

    def status(self) -> dict[str, Any]:
        """For ``rovctl status``: the voltage in use (None: the tables'), its source and why."""
        return {
            "volts": self.volts,
            "source": self.source,
            "why": self.why,
            "fallback": self._fallback_text(),
            "f_max": self.allocator.f_max.tolist(),
            "f_min": self.allocator.f_min.tolist(),
        }
