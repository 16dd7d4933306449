"""The estimator: latest measurements in, vehicle state out (paper §IV, Table V; DESIGN.md).

Sources per DOF (``EstimationConfig``):

* x1, x2 (world): SHARPS x, y, each through a :class:`KalmanVelocity` with outlier gating, at
  the fix time (arrival minus ``sharps_latency_s``).
* x3 (world, down): raw Paroscientific depth goes to the x3 Kalman filter (velocity, outlier
  gate) and, once past the gate, to the §IV-A :class:`DepthFilter` (1 Hz Butterworth). The
  filter's lag is accounted for twice over: the velocity never comes from the lagging filtered
  signal (a filter fed with it was measurably worse, tests/estimation/test_velocity.py), and with
  ``depth_position = "butterworth"`` the position is the filtered depth advanced by the velocity
  estimate over the filter's DC group delay plus the sample's age,
  ``x3 = y_bw + v̂3 · (τ_bw + now − t_fix)``; without the advance the filtered depth lags by
  τ_bw ≈ 0.21 s (2 cm at 0.1 m/s). ``depth_position = "kalman"`` uses the Kalman position.
  With ``depth_source = "sharps"`` the fix's z goes to the Kalman filter.
* x4: the LN-200 integrated heading through its Kalman filter (velocity = yaw rate), plus the
  :class:`GyroDriftReset` offset re-referenced to the KVH heading (or a fixed baseline). The
  offset is added after the filter, so its slew never shows up as a yaw rate. With
  ``heading_source = "kvh"`` the compass heading (unwrapped) is filtered directly.

Body velocities are the world rates rotated with the estimated heading (:mod:`.frames`). A DOF
is valid when its filter has started, its source sensor is fresh by the one freshness rule
(:mod:`.freshness`: not silent for ``stale_after_s``, not frozen) and, for x1/x2, the heading is
valid too; the LN-200 heading becomes valid at the first alignment to the reference. A frozen
KVH gives the gyro reset no references. Heading x4 is continuous (not wrapped), so controllers
should wrap heading errors (``frames.position_error_body``).

Beliefs that are physically impossible (``suspect_sensors``): a sensor whose fixes a Kalman gate
proves unreachable, ``max_rejects`` in a row (:mod:`.velocity`: the bound is what the vehicle can
do, :mod:`.motion`), is **suspect** until its fixes are consistent again; while it is, every DOF
whose source it is is not valid (x1 and x2 both for the SHARPS: one acoustic path gives both).
A KVH whose difference from the gyro heading is beyond what the gyro's drift allows is a suspect
compass (:mod:`.gyro_reset`): the drift resets are refused and the heading runs on the gyro,
which stays valid. A sensor back from a stale spell restarts its filters at its first fix (the
track across the spell is no track: frozen repeats were taken as a vehicle at rest), and the
LN-200, whose integral then has a hole, is re-aligned to the compass as at the start. Each
change is an event (``events``: a WARNING when a sensor becomes suspect or a filter adopts a
relocation, INFO when it is consistent again or re-aligned) for the daemon to log; the counts
and the heading offset are in ``belief()``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from rovd import SENSORS
from rovd.config.estimation import EstimationConfig
from rovd.config.sensors import SensorsConfig
from rovd.drivers.measurement import Measurement
from rovd.estimation.beliefs import Beliefs
from rovd.estimation.butterworth import DepthFilter
from rovd.estimation.freshness import Freshness, FreshnessRule
from rovd.estimation.gyro_reset import GyroDriftReset, wrap
from rovd.estimation.motion import (
    DofLimits,
    dof_limits,
    tau_max_per_dof,
    world_accel_bounds,
    world_speed_bounds,
)
from rovd.estimation.suite_base import SuiteEstimator
from rovd.estimation.velocity import KalmanVelocity
from rovd.frames import world_to_body

if TYPE_CHECKING:
    from rovd.config import RovdConfig

_DOFS = ("x1", "x2", "x3", "x4")
_UNITS = ("m", "m", "m", "rad")


@dataclass(frozen=True)
class VehicleState:
    """The estimate at time ``t`` [s].

    x: world positions ``[x1, x2, x3, ψ]`` [m, m, m, rad]; v: body velocities ``[u, v, w, r]``
    [m/s, m/s, m/s, rad/s]; x_dot: world rates; valid: per-DOF usable for control; age: per DOF,
    seconds since the newest measurement behind it (inf if none); pitch, roll [rad] from the
    KVH (NaN if never seen); heading_offset: the gyro-reset offset [rad] included in x4;
    sigma: per DOF the position's standard deviation [m, m, m, rad] (NaN where the suite does not
    estimate it); degraded: DOF → why it is degraded but still valid; why_invalid: DOF → why it
    is not valid when the reason is the estimator's own (a σ above its bound), not a sensor's.
    """

    t: float
    x: NDArray[np.float64]
    v: NDArray[np.float64]
    valid: NDArray[np.bool_]
    age: NDArray[np.float64]
    x_dot: NDArray[np.float64] = field(default_factory=lambda: np.zeros(4))
    pitch: float = math.nan
    roll: float = math.nan
    heading_offset: float = 0.0
    sigma: NDArray[np.float64] = field(default_factory=lambda: np.full(4, math.nan))
    degraded: Mapping[str, str] = field(default_factory=dict)
    why_invalid: Mapping[str, str] = field(default_factory=dict)

    @property
    def all_valid(self) -> bool:
        """Every DOF is valid."""
        return bool(self.valid.all())


class Estimator(SuiteEstimator):
    """Turns the latest measurement of each sensor into a :class:`VehicleState`.

    Args:
        config: estimation settings (defaults: the JHUROV set-up of §IV).
        freshness: sensor name → freshness rule, or its keyword arguments
            (``SensorsConfig.freshness_rules()``); missing names take ``SensorsConfig``'s
            defaults, the one default table.
        accel_max: coordinate x1..x4 → the largest acceleration the vehicle can have
            (:func:`accel_bounds`), the physical term of the Kalman gate; None: statistical
            gate only.
        speed_max: coordinate x1..x4 → the largest speed (:func:`speed_bounds`), which turns
            the fixes' time-stamp jitter (``stamp_jitter_s``) into a distance for the gate;
            None: no allowance.
    """

    def __init__(
        self,
        config: EstimationConfig | None = None,
        freshness: Mapping[str, FreshnessRule | Mapping[str, float | None]] | None = None,
        accel_max: Mapping[str, float] | None = None,
        speed_max: Mapping[str, float] | None = None,
    ) -> None:
        self.config = cfg = config if config is not None else EstimationConfig()
        rules = {**SensorsConfig().freshness_rules(), **(freshness or {})}
        self.freshness = Freshness(
            {n: r if isinstance(r, FreshnessRule) else FreshnessRule(**r) for n, r in rules.items()}
        )
        self.accel_max = dict(accel_max or {})
        df = cfg.depth_filter
        self.depth_filter = DepthFilter(df.cutoff_hz, df.sample_rate_hz, df.max_gap_s)
        self.kf: dict[str, KalmanVelocity] = {}
        for dof, unit in zip(_DOFS, _UNITS, strict=True):
            k = cfg.kalman[dof]
            sigma = cfg.meas_sigma(dof)
            self.kf[dof] = KalmanVelocity(
                k.jerk_psd,
                sigma,
                gate_sigma=k.gate_sigma,
                max_rejects=k.max_rejects,
                accel_max=self.accel_max.get(dof),
                unit=unit,
                stamp_error=(speed_max or {}).get(dof, 0.0) * cfg.stamp_jitter_s,
            )
        gr = cfg.gyro_reset
        self.gyro_reset: GyroDriftReset | None = None
        if cfg.heading_source == "ln200" and gr.enabled:
            self.gyro_reset = GyroDriftReset(
                gr.interval_s,
                gr.window_s,
                gr.blend_s,
                gr.min_samples,
                # a fixed baseline is an assumption no sensor measures: nothing to check
                drift_rate_max=gr.drift_rate_max if gr.baseline_heading is None else None,
                ref_sigma=cfg.kvh_heading_sigma,
                gate_sigma=gr.gate_sigma,
            )
        self._baseline = gr.baseline_heading
        # sensor -> indices of the filters it feeds; per DOF, the filters fed by its source
        self._feeds: dict[str, tuple[int, ...]] = {
            n: tuple(i for i, d in enumerate(_DOFS) if self._source(d) == n) for n in SENSORS
        }
        self._dof_feeds = [self._feeds.get(self._source(d), ()) for d in _DOFS]
        self._after_stale = False  # the measurement being ingested follows a stale spell
        self.events: list[tuple[int, str]] = []  # (logging level, line), drained by the daemon
        self.beliefs = Beliefs(
            self.kf,
            self.gyro_reset,
            self._feeds,
            self._dof_feeds,
            {d: cfg.kalman[d].max_rejects for d in _DOFS},
            gated=bool(self.accel_max),
            events=self.events,
        )
        self._last_t: dict[str, float] = {}
        self._kvh_heading: float | None = None  # unwrapped compass heading [rad]
        self.pitch = math.nan
        self.roll = math.nan
        self.last_state: VehicleState | None = None  # the latest ``state()``, for status

    @classmethod
    def from_config(cls, cfg: RovdConfig) -> Estimator:
        """The estimator of a daemon config: estimation settings, the sensors' freshness rules,
        and the gate's acceleration bounds from the model and the thrusters."""
        limits = _limits(cfg)
        return cls(
            cfg.estimation,
            cfg.sensors.freshness_rules(),
            world_accel_bounds(limits),
            world_speed_bounds(limits),
        )

    # ---- input --------------------------------------------------------------------------

    def ingest(self, m: Measurement) -> None:
        """Process one measurement (each exactly once, in arrival order per sensor)."""
        self._last_t[m.sensor] = m.t
        # A sensor back from a stale spell: its filters' track is not trusted across it (frozen
        # values were taken as the vehicle at rest; a silence lets it be anywhere the gate would
        # admit anyway), so its first fix restarts them; an integrated heading has a hole in its
        # integral besides (frames lost, or angles not summed), so it is re-aligned as well.
        self._after_stale = (
            any(self.kf[_DOFS[i]].initialized for i in self._feeds.get(m.sensor, ()))
            and self.freshness.verdict(m.sensor, m.t).stale
        )
        self.freshness.observe(m, self._reference(m))
        handler = getattr(self, f"_ingest_{m.sensor}", None)
        if handler is not None:
            idx = self._feeds.get(m.sensor, ())
            restarts = [self.kf[_DOFS[i]].restarts for i in idx]
            gr = self.gyro_reset
            refused = 0 if gr is None else gr.refused
            handler(m)
            self.beliefs.track(m.sensor, restarts, refused)

    def _reference(self, m: Measurement) -> float | None:
        """The independent motion reference of the frozen rule: the gyro heading for the KVH."""
        kf = self.kf["x4"]
        if m.sensor == "kvh" and self.config.heading_source == "ln200" and kf.initialized:
            return kf.predict(m.t)[0]
        return None

    def _update(self, dof: str, t: float, z: float) -> bool:
        """The fix into ``dof``'s filter; after a stale spell of its sensor it restarts there."""
        return self.kf[dof].update_or_restart(t, z, self._after_stale)

    def _ingest_sharps(self, m: Measurement) -> None:
        t = m.t - self.config.sharps_latency_s
        vals = m.values
        if "x" in vals:
            self._update("x1", t, vals["x"])
        if "y" in vals:
            self._update("x2", t, vals["y"])
        if self.config.depth_source == "sharps" and "z" in vals:
            self._update("x3", t, vals["z"])

    def _ingest_paro(self, m: Measurement) -> None:
        if self.config.depth_source != "paro" or "depth" not in m.values:
            return
        self.depth_filter.take(self.kf["x3"], m.t, m.values["depth"], self._after_stale)

    def _ingest_kvh(self, m: Measurement) -> None:
        vals = m.values
        self.pitch = vals.get("pitch", self.pitch)
        self.roll = vals.get("roll", self.roll)
        if "heading" not in vals or not math.isfinite(vals["heading"]):
            return
        h = vals["heading"]
        if self._kvh_heading is None:
            self._kvh_heading = wrap(h)
        else:
            self._kvh_heading += wrap(h - self._kvh_heading)
        if self.config.heading_source == "kvh":
            self._update("x4", m.t, self._kvh_heading)
        elif (
            self.gyro_reset is not None
            and self._baseline is None
            and self.kf["x4"].initialized
            and not self.freshness.verdict("kvh", m.t).stale  # a frozen compass is no reference
        ):
            gyro_at_t, _ = self.kf["x4"].predict(m.t)
            self.gyro_reset.add_reference(m.t, h, gyro_at_t)

    def _ingest_ln200(self, m: Measurement) -> None:
        if self.config.heading_source != "ln200" or "heading" not in m.values:
            return
        h = m.values["heading"]
        if self._after_stale:
            # Re-aligned as at start: the filter restarts at the fix (a hole in the integral, not
            # a motion), the offset is absolute again at the next alignment (x4 not valid until).
            self._update("x4", m.t, h)
            if self.gyro_reset is not None:
                self.gyro_reset.realign()
            self.events.append(
                (
                    logging.INFO,
                    "ln200: back after a gap in its integrated heading; heading re-aligned to "
                    "the reference (x4 not valid until then)",
                )
            )
            return
        accepted = self.kf["x4"].update(m.t, h)
        if accepted and self.gyro_reset is not None and self._baseline is not None:
            self.gyro_reset.add_reference(m.t, self._baseline, h)

    # ---- output -------------------------------------------------------------------------

    def _source(self, dof: str) -> str:
        cfg = self.config
        if dof in ("x1", "x2"):
            return "sharps"
        if dof == "x3":
            return cfg.depth_source
        return cfg.heading_source

    def state(self, now: float) -> VehicleState:
        """The state at ``now`` [s], every filter extrapolated to it (no filter is changed)."""
        # Plain floats, arrays once at the end: this runs every tick on four numbers.
        x = [0.0] * 4
        xd = [0.0] * 4
        valid = [False] * 4
        age = [math.inf] * 4
        sigma = [math.nan] * 4
        for i, dof in enumerate(_DOFS):
            kf = self.kf[dof]
            if kf.initialized:
                x[i], xd[i] = kf.predict(now)
                sigma[i] = kf.sigma[0]  # at its last fix (a tick or two ago)
            v = self.freshness.verdict(self._source(dof), now)
            age[i] = v.age_s
            valid[i] = kf.initialized and not v.stale
            if self.beliefs.suspect:  # its source's fixes are physically impossible: not valid
                valid[i] = valid[i] and not any(
                    self.kf[_DOFS[j]].suspect for j in self._dof_feeds[i]
                )
        if self.config.depth_source == "paro" and self.config.depth_position == "butterworth":
            depth = self.depth_filter.advanced(now, xd[2])
            if depth is not None:
                x[2] = depth
        offset = 0.0
        if self.gyro_reset is not None:
            offset = self.gyro_reset.offset(now)
            x[3] += offset
            valid[3] = valid[3] and self.gyro_reset.aligned
        u, v = world_to_body(xd[0], xd[1], x[3])
        vb = [u, v, xd[2], xd[3]]
        fin = math.isfinite
        valid = [valid[i] and fin(x[i]) and fin(vb[i]) for i in range(4)]
        valid[0] = valid[0] and valid[3]
        valid[1] = valid[1] and valid[3]
        self.last_state = VehicleState(
            t=now,
            x=np.array(x, dtype=float),
            v=np.array(vb, dtype=float),
            valid=np.array(valid, dtype=bool),
            age=np.array(age, dtype=float),
            x_dot=np.array(xd, dtype=float),
            pitch=self.pitch,
            roll=self.roll,
            heading_offset=offset,
            sigma=np.array(sigma, dtype=float),
        )
        return self.last_state


def accel_bounds(cfg: RovdConfig) -> dict[str, float]:
    """Coordinate x1..x4 → largest acceleration [m/s² | rad/s²] the vehicle of ``cfg`` can have,
    from its model (Table III) and its thrusters' limits (:mod:`.motion`)."""
    return world_accel_bounds(_limits(cfg))


def speed_bounds(cfg: RovdConfig) -> dict[str, float]:
    """Coordinate x1..x4 → largest speed [m/s | rad/s] of the vehicle of ``cfg``."""
    return world_speed_bounds(_limits(cfg))


def _limits(cfg: RovdConfig) -> dict[str, DofLimits]:
    from rovd.config.thrusters import configuration_matrix  # the thruster geometry's one owner

    units = cfg.thrusters.unit
    taus = tau_max_per_dof(
        configuration_matrix(units), [u.f_max for u in units], [u.f_min for u in units]
    )
    limits: dict[str, DofLimits] = {}
    for dof, tau in zip(_DOFS, taus, strict=True):
        m, d_q, d_l, b = cfg.vehicle.model[dof].psi
        limits[dof] = dof_limits(tau, m, d_q, d_l, b)
    return limits
