"""Sensor emulators: the bench's truth as protocol bytes on pseudo-terminals (paper Table V).

Each emulator samples the plant at its own rate, adds the instrument's noise, encodes with the
encoder that sits beside the daemon's decoder in ``drivers/``, and applies the configured faults
(dropout, garbage, frozen value, stall, acoustic outliers, an offset).

Faults as a stuck instrument shows them: ``frozen`` repeats the last frame bit for bit (a unit
whose output register stopped updating, or a bridge re-sending its buffer; for the LN-200, whose
converter numbers its frames, the converter goes on with zero delta angles: the IMU's value
stands still); ``stall`` holds the frames due back and sends them all at once when it ends (a
blocked USB adapter or bridge flushing its backlog).
"""

from __future__ import annotations

import math

import numpy as np
from rovd.drivers import kvh, ln200, paro, sharps

from .config import HilConfig
from .emulator_base import Emulator, PtyPort, Truth
from .emulators.delayed import DelayedEmulator

__all__ = [
    "Emulator",
    "KvhEmulator",
    "Ln200EmulatorPort",
    "ParoEmulatorPort",
    "PtyPort",
    "SharpsEmulator",
    "Truth",
    "make_emulators",
]


class SharpsEmulator(DelayedEmulator):
    """``$PSIMSSB`` fixes, each held back ``latency_s`` after the moment it measures."""

    name = "sharps"

    def __init__(self, cfg: HilConfig, rng: np.random.Generator):
        super().__init__(cfg.sensors.sharps.rate_hz, cfg.faults, rng)
        self.sigma = cfg.sensors.sharps.sigma_m
        self.latency = cfg.sensors.sharps.latency_s

    def encode(self, truth: Truth) -> bytes:
        x, y, z = truth.eta[:3] + self.rng.normal(0.0, self.sigma, 3)
        if self.faults:
            x, y, z = self.shifted(truth.t, x, y, z)
        out = self._active("outlier", truth.t)
        if out is not None and self.rng.random() < out.probability:
            x += out.magnitude * self.rng.choice((-1.0, 1.0))
        return sharps.encode_psimssb(x, y, z, t=truth.t % 86400.0, accuracy=self.sigma)


class ParoEmulatorPort(Emulator):
    """The Digiquartz: answers commands (start-up, units, P4) and streams pressure at 8 Hz."""

    name = "paro"

    def __init__(self, cfg: HilConfig, rng: np.random.Generator):
        c = cfg.sensors.paro
        super().__init__(c.rate_hz, cfg.faults, rng)
        self.cfg = c
        self.sigma_m = c.sigma_ppm_fs * 1e-6 * c.full_scale_m
        self._depth = cfg.plant.x0[2]
        self._offset = 0.0  # [m] of depth, the offset faults at the sample's time
        self.device = paro.ParoEmulator(self._pressure)

    def _pressure(self) -> float:
        depth = self._depth + self.rng.normal(0.0, self.sigma_m) + self._offset
        return self.cfg.atmosphere_pa + self.cfg.water_density * self.cfg.gravity * depth

    def encode(self, truth: Truth) -> bytes:
        self._depth = float(truth.eta[2])
        self._offset = self.offset(truth.t) if self.faults else 0.0
        return self.device.sample()

    def service(self, data: bytes) -> bytes:
        return self.device.handle(data) if data else b""

    def start_streaming(self) -> None:
        """As if the host had sent ``P4``: continuous pressure from the next sample on."""
        self.device.streaming = True


class Ln200EmulatorPort(Emulator):
    """Converter frames of summed delta angles; the heading drifts systematically."""

    name = "ln200"

    def __init__(self, cfg: HilConfig, rng: np.random.Generator):
        c = cfg.sensors.ln200
        super().__init__(c.rate_hz, cfg.faults, rng)
        self.sigma = math.radians(c.sigma_deg)
        self.drift = math.radians(c.drift_deg_per_min) / 60.0
        self.sent = 0.0  # angle already sent [rad], so rounding never accumulates
        self.psi0 = cfg.plant.x0[3]
        self.seq = 0

    def encode(self, truth: Truth) -> bytes:
        measured = truth.eta[3] - self.psi0 + self.drift * truth.t + self.rng.normal(0, self.sigma)
        if self.faults:  # an offset of the integrated heading: one delta-angle step each way
            measured += math.radians(self.offset(truth.t))
        counts = round((measured - self.sent) / ln200.GYRO_SCALE)
        dz = counts * ln200.GYRO_SCALE
        self.sent += dz
        self.seq += 1
        return ln200.encode_frame((0.0, 0.0, dz), seq=self.seq)

    def frozen_frame(self) -> bytes:
        """The converter is alive (its sequence goes on) but the IMU's angle stands still."""
        self.seq += 1
        return ln200.encode_frame((0.0, 0.0, 0.0), seq=self.seq)


class KvhEmulator(Emulator):
    """Heading ($HCHDT, 1 deg) and pitch/roll/azimuth (%, 0.1 deg) at 20 Hz."""

    name = "kvh"

    def __init__(self, cfg: HilConfig, rng: np.random.Generator):
        c = cfg.sensors.kvh
        super().__init__(c.rate_hz, cfg.faults, rng)
        self.h_sigma = math.radians(c.heading_sigma_deg)
        self.a_sigma = math.radians(c.attitude_sigma_deg)

    def encode(self, truth: Truth) -> bytes:
        heading = float(truth.eta[3]) + self.rng.normal(0.0, self.h_sigma)
        if self.faults:
            heading += math.radians(self.offset(truth.t))
        pitch, roll = self.rng.normal(0.0, self.a_sigma, 2)  # passively stable (§IV)
        return kvh.encode_hdt(heading) + kvh.encode_attitude(pitch, roll, heading)


_TABLE_V = {
    "sharps": SharpsEmulator,
    "paro": ParoEmulatorPort,
    "ln200": Ln200EmulatorPort,
    "kvh": KvhEmulator,
}


def make_emulators(cfg: HilConfig) -> dict[str, Emulator]:
    """The emulators of ``cfg.emulate``, in its order, drawing noise from one generator of
    ``cfg.seed`` (the JHUROV's four here; the second vehicle's in ``rovd.hil.emulators``)."""
    from . import emulators

    rng = np.random.default_rng(cfg.seed)
    return {
        name: _TABLE_V[name](cfg, rng) if name in _TABLE_V else emulators.make(name, cfg, rng)
        for name in cfg.emulate
    }
