"""A DVL velocity report → the world-frame velocity and covariance the horizontal filter takes
(``horizontal.py``, its module text has the equations), with the report's physical test.

* Time of validity: arrival − the report's ``latency`` (the device's own stamps), or − the
  configured ``dvl_latency_s`` when it has none.
* No bottom lock (``valid`` 0) or a NaN velocity is no velocity, never a zero one.
* Rotation: the DVL's frame → body by the mount's yaw ψ_m, less the turn's velocity at the
  DVL's place r_d = (x_d, y_d) (``dvl_offset_m``), ``ω × r_d = (−r y_d, r x_d)`` with the AHRS
  yaw rate r; body → world by the AHRS roll φ, pitch θ and heading ψ at the report's time
  (Z-Y-X Euler angles; φ, θ = 0 until the AHRS gives them); the horizontal part is the
  measurement.
* Covariance: the reported variances with ``dvl_sigma_floor`` as their floor, rotated by
  ψ + ψ_m, plus the heading's error across the track, ``σ_ψ² (J z)(J z)ᵀ``.
* Physics: a horizontal speed beyond what the vehicle can reach (``motion.py``: the speed
  bound of x1, x2) plus ``gate_sigma`` of the report's own σ is impossible: the report is not
  used; ``max_rejects`` in a row make the DVL **suspect** (the suspect rule, as a Kalman gate's
  for the other sensors) until a possible report comes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rovd.config.estimation import DvlUsblConfig


@dataclass(frozen=True, slots=True)
class DvlReading:
    """One report: its time of validity ``t`` [s]; ``velocity`` (n, e) [m/s] and its 2 × 2
    ``cov`` [m²/s²], or None with ``why`` (``"no_lock"``, ``"no_heading"``, ``"impossible"``)."""

    t: float
    velocity: tuple[float, float] | None
    cov: NDArray[np.float64] | None = None
    why: str = ""


class DvlVelocity:
    """The conversion and physical test of the module text.

    Args:
        settings: the suite's ``[estimation.dvl_usbl]``.
        speed_max: the vehicle's horizontal speed bound [m/s]; None: no physical test.
        gate_sigma: the report's σ multiple added to the bound.
        max_rejects: impossible reports in a row that make the DVL suspect.
    """

    def __init__(
        self,
        settings: DvlUsblConfig,
        speed_max: float | None,
        gate_sigma: float,
        max_rejects: int,
    ) -> None:
        self.settings = settings
        self.speed_max = speed_max
        self.gate_sigma = float(gate_sigma)
        self.max_rejects = int(max_rejects)
        self.impossible = 0  # reports refused by the physical test, in all
        self.no_heading = 0  # reports before the heading was known
        self._run = 0
        self.suspect = False
        self.suspect_reason = ""

    def read(
        self,
        t_arrival: float,
        values: Mapping[str, float],
        heading_at: Callable[[float], float] | None,
        pitch: float,
        roll: float,
        yaw_rate: float = 0.0,
    ) -> DvlReading:
        """The report ``values`` that arrived at ``t_arrival`` [s]; ``heading_at(t)`` the
        heading [rad] at a time (None: none yet); ``pitch``, ``roll`` [rad] (NaN: unknown);
        ``yaw_rate`` [rad/s] the body's (NaN: 0)."""
        du = self.settings
        latency = values.get("latency", math.nan)
        late = latency if math.isfinite(latency) and latency >= 0.0 else du.dvl_latency_s
        t = t_arrival - late
        vx, vy, vz = (values.get(k, math.nan) for k in ("vx", "vy", "vz"))
        if values.get("valid", 1.0) != 1.0 or not (math.isfinite(vx) and math.isfinite(vy)):
            return DvlReading(t, None, why="no_lock")
        if heading_at is None:
            self.no_heading += 1
            return DvlReading(t, None, why="no_heading")
        psi = heading_at(t)
        r = yaw_rate if math.isfinite(yaw_rate) else 0.0
        vn, ve = to_world(vx, vy, vz if math.isfinite(vz) else 0.0, psi, pitch, roll, du, r)
        floor2 = du.dvl_sigma_floor**2
        var_x, var_y = (values.get(k, math.nan) for k in ("var_vx", "var_vy"))
        var_x = var_x if var_x > floor2 else floor2  # NaN compares False: the floor
        var_y = var_y if var_y > floor2 else floor2
        if self._impossible(math.hypot(vn, ve), math.sqrt(max(var_x, var_y))):
            return DvlReading(t, None, why="impossible")
        c, s = math.cos(psi + du.dvl_mount_yaw), math.sin(psi + du.dvl_mount_yaw)
        rot = np.array([[c, -s], [s, c]])
        cov = rot @ np.diag([var_x, var_y]) @ rot.T
        across = np.array([-ve, vn])  # J z: the heading's error turns the velocity across it
        cov += du.heading_sigma**2 * np.outer(across, across)
        return DvlReading(t, (vn, ve), cov)

    def _impossible(self, speed: float, sigma: float) -> bool:
        """The physical test; counts the run and sets ``suspect``."""
        bound = self.speed_max
        if bound is None or speed <= bound + self.gate_sigma * sigma:
            self._run = 0
            self.suspect = False
            self.suspect_reason = ""
            return False
        self.impossible += 1
        self._run += 1
        if self._run >= self.max_rejects:
            self.suspect = True
            self.suspect_reason = (
                f"{self._run} reports in a row faster than the vehicle can move "
                f"({speed:.3g} m/s, its bound {bound:.3g} m/s)"
            )
        return True


def to_world(
    vx: float,
    vy: float,
    vz: float,
    psi: float,
    pitch: float,
    roll: float,
    settings: DvlUsblConfig,
    yaw_rate: float = 0.0,
) -> tuple[float, float]:
    """The DVL's velocity (its frame) → world north, east [m/s] of the reference point
    (module text)."""
    cm, sm = math.cos(settings.dvl_mount_yaw), math.sin(settings.dvl_mount_yaw)
    xd, yd = settings.dvl_offset_m
    bx = cm * vx - sm * vy + yaw_rate * yd
    by = sm * vx + cm * vy - yaw_rate * xd
    bz = vz
    th = pitch if math.isfinite(pitch) else 0.0
    ph = roll if math.isfinite(roll) else 0.0
    cp, sp = math.cos(psi), math.sin(psi)
    ct, st = math.cos(th), math.sin(th)
    cf, sf = math.cos(ph), math.sin(ph)
    n = cp * ct * bx + (cp * st * sf - sp * cf) * by + (cp * st * cf + sp * sf) * bz
    e = sp * ct * bx + (sp * st * sf + cp * cf) * by + (sp * st * cf - cp * sf) * bz
    return n, e
