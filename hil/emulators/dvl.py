"""The Water Linked DVL-A50 as the bench emulates it: ``wrz`` velocity reports on a serial line.

The A50 measures the vehicle's velocity over the seabed in its own mounted frame (x forward,
y right, z down: here aligned with the body frame at its origin, so it reports the body
velocity ``nu[:3]``; the plant has no current, so over ground is through water) at a rate
that falls with altitude (HARDWARE_PROTOCOLS §9.1: 2-26 Hz by altitude; the bench's 5-15 Hz,
``DvlEmu``), with bottom lock up to its range. Without lock it goes on reporting,
``valid = n`` with zero velocities and altitude -1 (the driver must not read them as a
velocity). Each report carries its time of validity and of transmission in Unix µs and leaves
``latency_s`` after its time of validity.
"""

from __future__ import annotations

import math

import numpy as np
from rovd.drivers import dvl

from ..config import HilConfig
from ..emulator_base import Truth
from .delayed import DelayedEmulator


class DvlEmulator(DelayedEmulator):
    """``wrz`` reports of the plant's body velocity over a flat seabed (``plant.seabed_depth_m``);
    fault ``bottom_lock`` makes it report ``valid = n`` while active."""

    name = "dvl"

    def __init__(self, cfg: HilConfig, rng: np.random.Generator):
        c = cfg.sensors.dvl
        super().__init__(c.rate_near_hz, cfg.faults, rng)
        self.cfg = c
        self.seabed = cfg.plant.seabed_depth_m
        self.latency = c.latency_s
        self._last_t: float | None = None
        self.locked = False  # bottom lock in the last report

    def altitude(self, depth: float) -> float:
        """True altitude [m] above the seabed at ``depth`` (NaN: no seabed)."""
        return math.nan if self.seabed is None else self.seabed - depth

    def rate_hz(self, altitude: float) -> float:
        """Report rate [Hz] at ``altitude`` [m]: linear between the near and far rates."""
        c = self.cfg
        if not math.isfinite(altitude):
            return c.rate_far_hz
        k = min(
            1.0, max(0.0, (altitude - c.near_altitude_m) / (c.far_altitude_m - c.near_altitude_m))
        )
        return c.rate_near_hz + k * (c.rate_far_hz - c.rate_near_hz)

    def service(self, data: bytes) -> bytes:
        """The A50's reply to ``wcv`` (the driver's start-up check): protocol version 2.3.0."""
        if b"wcv" not in data:
            return b""
        body = b"wrv,2.3.0"
        return body + b"*%02x\n" % dvl.crc8(body)

    def encode(self, truth: Truth) -> bytes:
        c, t = self.cfg, truth.t
        alt = self.altitude(float(truth.eta[2]))
        self.period = 1.0 / self.rate_hz(alt)  # the interval to the next report
        noise = self.rng.normal(0.0, 1.0, 4)  # drawn whatever the lock: one sequence per seed
        self.locked = (
            math.isfinite(alt)
            and 0.0 < alt <= c.max_altitude_m
            and self._active("bottom_lock", t) is None
        )
        var = c.sigma_m_s**2
        if self.locked:
            vx, vy, vz = (truth.nu[:3] + c.sigma_m_s * noise[:3]).tolist()
            altitude = alt + c.altitude_sigma_m * noise[3]
            fom = c.sigma_m_s
        else:
            vx = vy = vz = 0.0
            altitude, fom = -1.0, 10.0
        cov = [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, var]
        tov_us = round((self.epoch + t) * 1e6)
        tot_us = tov_us + round(self.latency * 1e6)
        time_ms = 0.0 if self._last_t is None else 1000.0 * (t - self._last_t)
        self._last_t = t
        return dvl.encode_wrz(
            vx, vy, vz, self.locked, altitude, fom, cov, tov_us, tot_us, time_ms, status=0
        )
