"""The VectorNav VN-100 as the bench emulates it: ``$VNYMR`` at 40 Hz (HARDWARE_PROTOCOLS §9.3).

Yaw is the plant's heading (degrees in [0, 360)), pitch and roll are noise about zero (roll and
pitch passively stable), the gyro's z the body yaw rate ``r``, its x and y noise; the
accelerometer reads gravity (z down: -9.81 m/s² as the VN-100 reports a level unit).
"""

from __future__ import annotations

import math

import numpy as np
from rovd.drivers import ahrs

from ..config import HilConfig
from ..emulator_base import Emulator, Truth


class AhrsEmulator(Emulator):
    """``$VNYMR`` frames; an ``offset`` fault adds [deg] to the heading (a magnetic deviation)."""

    name = "ahrs"

    def __init__(self, cfg: HilConfig, rng: np.random.Generator):
        c = cfg.sensors.ahrs
        super().__init__(c.rate_hz, cfg.faults, rng)
        self.cfg = c

    def encode(self, truth: Truth) -> bytes:
        c = self.cfg
        n = self.rng.normal(0.0, 1.0, 6)
        yaw = math.degrees(float(truth.eta[3])) + c.heading_sigma_deg * n[0]
        if self.faults:
            yaw += self.offset(truth.t)
        pitch, roll = (c.attitude_sigma_deg * n[1:3]).tolist()
        gyro = (
            c.gyro_sigma_rad_s * float(n[3]),
            c.gyro_sigma_rad_s * float(n[4]),
            float(truth.nu[3]) + c.gyro_sigma_rad_s * float(n[5]),
        )
        return ahrs.encode_vnymr(yaw % 360.0, pitch, roll, gyro=gyro)
