"""A small truth simulation for the DVL/USBL suite: a vehicle moving in the horizontal plane and
turning, the four sensors' measurements from it (the contract's keys and units), fed to an
estimator in arrival order at the 100 Hz control rate. No bench, no bytes: the estimator's own
inputs (the drivers are tested against their encoders in tests/drivers)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from rovd.drivers.measurement import Measurement

from rovd.config import EstimationConfig
from rovd.estimation import DvlUsblEstimator

MOUNT = math.radians(45.0)  # the DVL turned 45° on its mount: the estimator must undo it
ACCEL_MAX = {"x1": 3.0, "x2": 3.0, "x3": 2.0, "x4": 2.0}  # a BlueROV2-class bound [m/s², rad/s²]
Truth = Callable[[float], tuple[float, float, float, float, float, float]]


def circling(t: float) -> tuple[float, float, float, float, float, float]:
    """(n, e, ψ, v_n, v_e, r): an ellipse at ~0.2 m/s while the heading swings ±0.5 rad."""
    w = 0.1
    n, e = 2.0 * math.sin(w * t), 1.5 * (1.0 - math.cos(w * t))
    vn, ve = 2.0 * w * math.cos(w * t), 1.5 * w * math.sin(w * t)
    psi = 0.4 + 0.5 * math.sin(0.05 * t)
    return n, e, psi, vn, ve, 0.025 * math.cos(0.05 * t)


def station(t: float) -> tuple[float, float, float, float, float, float]:
    """Holding station at (3, −2) m, heading 1 rad."""
    return 3.0, -2.0, 1.0, 0.0, 0.0, 0.0


def settings(**over: object) -> EstimationConfig:
    """The suite's settings with ``dvl_usbl`` overrides."""
    return EstimationConfig(suite="dvl_usbl", dvl_usbl={"dvl_mount_yaw": MOUNT, **over})


@dataclass
class Sim:
    """Measurements from a truth: DVL 10 Hz (σ 1 cm/s), USBL 1 Hz (σ 0.1 m + 1 % of slant
    range, arriving ``usbl_latency`` s after its time of validity, its ``age`` given when
    ``usbl_age``), AHRS 50 Hz, depth 8 Hz. Hooks: ``lock(t)`` bottom lock, ``usbl_on(t)``,
    ``usbl_offset(t)`` (n, e) added to a fix (an outlier)."""

    truth: Truth = circling
    seed: int = 1
    usbl_latency: float = 0.5
    usbl_age: bool = True
    depth: float = 10.0
    lock: Callable[[float], bool] = lambda t: True
    usbl_on: Callable[[float], bool] = lambda t: True
    usbl_offset: Callable[[float], tuple[float, float]] = lambda t: (0.0, 0.0)
    dvl_sigma: float = 0.01
    dvl_offset: tuple[float, float] = (0.0, 0.0)  # where the DVL is on the body [m]
    rng: np.random.Generator = field(init=False)
    pending: list[Measurement] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    def measurements(self, k: int, dt: float) -> list[Measurement]:
        """What arrives in tick ``k`` (time k·dt), in arrival order."""
        t = k * dt
        out: list[Measurement] = []
        n, e, psi, vn, ve, r = self.truth(t)
        g = self.rng.normal
        if k % 10 == 0:  # DVL 10 Hz
            u, v = math.cos(psi) * vn + math.sin(psi) * ve, -math.sin(psi) * vn + math.cos(psi) * ve
            u, v = u - r * self.dvl_offset[1], v + r * self.dvl_offset[0]  # the turn, at the DVL
            c, s = math.cos(MOUNT), math.sin(MOUNT)  # body → the DVL's frame
            dx, dy = c * u + s * v, -s * u + c * v
            if self.lock(t):
                vals = {
                    "vx": dx + g(0, self.dvl_sigma),
                    "vy": dy + g(0, self.dvl_sigma),
                    "vz": g(0, self.dvl_sigma),
                    "valid": 1.0,
                    "var_vx": self.dvl_sigma**2,
                    "var_vy": self.dvl_sigma**2,
                    "var_vz": self.dvl_sigma**2,
                    "latency": 0.0,
                    "status": 0.0,
                }
            else:
                nan = math.nan
                vals = {"vx": nan, "vy": nan, "vz": nan, "valid": 0.0, "latency": nan}
            out.append(Measurement(t, "dvl", vals))
        if k % 100 == 0:  # a USBL fix taken now, arriving later (drawn even when lost: the
            slant = math.sqrt(n * n + e * e + self.depth**2)  # same noise with or without)
            sig = 0.1 + 0.01 * slant
            on, oe = self.usbl_offset(t)
            vals = {"x": n + g(0, sig) + on, "y": e + g(0, sig) + oe, "quality": 1.0}
            vals["age"] = self.usbl_latency if self.usbl_age else math.nan
            if self.usbl_on(t):
                self.pending.append(Measurement(t + self.usbl_latency, "usbl", vals))
        if k % 2 == 0:  # AHRS 50 Hz
            h = (psi + g(0, 0.0017)) % (2 * math.pi)
            vals = {"heading": h, "pitch": 0.0, "roll": 0.0, "rate": r, "p": 0.0, "q": 0.0}
            out.append(Measurement(t, "ahrs", vals))
        if (k * 8) // 100 != ((k - 1) * 8) // 100:  # depth 8 Hz
            out.append(Measurement(t, "paro", {"depth": self.depth + g(0, 0.007)}))
        due = [m for m in self.pending if m.t <= t + 1e-9]
        self.pending = [m for m in self.pending if m.t > t + 1e-9]
        return out + due


def make(cfg: EstimationConfig | None = None) -> DvlUsblEstimator:
    """The suite's estimator with the bench's freshness defaults and a vehicle's bounds."""
    return DvlUsblEstimator(cfg or settings(), accel_max=ACCEL_MAX)


@dataclass
class Run:
    """Per tick: time, truth (n, e), estimate (n, e), σ (n, e), valid x1, x2, degraded."""

    t: np.ndarray
    truth: np.ndarray
    est: np.ndarray
    sigma: np.ndarray
    valid: np.ndarray
    degraded: list[str]
    why_invalid: list[str]


def run(est: DvlUsblEstimator, sim: Sim, duration: float, start: float = 0.0) -> Run:
    """Feed ``sim`` into ``est`` at 100 Hz from ``start`` for ``duration`` seconds."""
    dt = 0.01
    rows = []
    deg: list[str] = []
    why: list[str] = []
    k0 = round(start / dt)
    for k in range(k0, k0 + round(duration / dt)):
        for m in sim.measurements(k, dt):
            est.ingest(m)
        t = k * dt
        s = est.state(t)
        n, e = sim.truth(t)[:2]
        rows.append([t, n, e, s.x[0], s.x[1], s.sigma[0], s.sigma[1], s.valid[0], s.valid[1]])
        deg.append(s.degraded.get("x1", ""))
        why.append(s.why_invalid.get("x1", ""))
    a = np.array(rows)
    return Run(a[:, 0], a[:, 1:3], a[:, 3:5], a[:, 5:7], a[:, 7:9].astype(bool), deg, why)
