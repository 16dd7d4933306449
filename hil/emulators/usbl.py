"""A USBL topside's fix of the vehicle as NMEA GGA (HARDWARE_PROTOCOLS §9.2).

Once a second the topside measures the vehicle: its position at that moment, with a noise
that grows with the slant range (``sigma_m + range_fraction x range`` per axis; the range from
the transceiver, ``transceiver_depth_m`` below the origin), converted to latitude and
longitude about the origin (``rovd.drivers.geodesy.LocalTangentPlane``, the driver's inverse)
and sent a latency later (two-way acoustic travel plus processing, uniform in
[``latency_min_s``, ``latency_max_s``]) stamped with the fix's own UTC time, so the estimator
can apply it at its time of validity. An ``outlier`` fix is off by ``magnitude`` in a random
horizontal direction (a multipath reply); an ``offset`` moves coordinate ``axis``.
"""

from __future__ import annotations

import math

import numpy as np
from rovd.drivers import geodesy, usbl

from ..config import HilConfig
from ..emulator_base import Truth
from .delayed import DelayedEmulator


class UsblEmulator(DelayedEmulator):
    """GGA fixes of the plant's position, each sent its latency after its moment."""

    name = "usbl"

    def __init__(self, cfg: HilConfig, rng: np.random.Generator):
        c = cfg.sensors.usbl
        super().__init__(c.rate_hz, cfg.faults, rng)
        self.cfg = c
        self.plane = geodesy.LocalTangentPlane(c.origin_lat_deg, c.origin_lon_deg, 0.0)
        self.outliers = 0  # fixes sent off by an outlier fault

    def sigma(self, eta: np.ndarray) -> float:
        """σ [m] per axis of a fix at world position ``eta``."""
        c = self.cfg
        rng_m = math.dist((0.0, 0.0, c.transceiver_depth_m), eta[:3].tolist())
        return c.sigma_m + c.range_fraction * rng_m

    def encode(self, truth: Truth) -> bytes:
        c, t = self.cfg, truth.t
        n = self.rng.normal(0.0, 1.0, 3)
        self.latency = float(self.rng.uniform(c.latency_min_s, c.latency_max_s))
        x, y, z = (truth.eta[:3] + self.sigma(truth.eta) * n).tolist()
        if self.faults:
            x, y, z = self.shifted(t, x, y, z)
            out = self._active("outlier", t)
            if out is not None and self.rng.random() < out.probability:
                a = self.rng.uniform(0.0, 2.0 * math.pi)
                x, y = x + out.magnitude * math.cos(a), y + out.magnitude * math.sin(a)
                self.outliers += 1
        lat, lon, alt = self.plane.to_geodetic(x, y, z)
        utc = (self.epoch + t) % 86400.0
        return usbl.encode_gga(lat, lon, utc, quality=1, altitude_m=alt if c.report_depth else None)
