"""The ``dvl_usbl`` suite's estimator: DVL + USBL + AHRS + pressure depth → :class:`VehicleState`.

Sources per DOF (``EstimationConfig.dvl_usbl``):

* x1, x2 (world north, east): :class:`~rovd.estimation.horizontal.HorizontalFilter`, the DVL's
  bottom-locked velocity rotated into the world by the AHRS heading (and pitch, roll; the DVL's
  mount yaw), integrated between USBL fixes and corrected by each fix at its time of validity
  (arrival − the GGA's ``age``, or − ``usbl_latency_s``; the DVL's report at arrival − its
  ``latency``). The equations are in that module's text.
* x3: the Paroscientific depth exactly as the ``sharps`` suite takes it (one code path:
  :meth:`.butterworth.DepthFilter.take` and :meth:`~.butterworth.DepthFilter.advanced`): the x3
  Kalman filter with its gate, the §IV-A Butterworth, the lag compensated by the velocity.
* x4: the AHRS heading, unwrapped, through the x4 :class:`~.velocity.KalmanVelocity` (its gate
  and suspect rule as for any heading); its rate, with ``heading_rate = "gyro"``, is the AHRS
  gyro's Euler yaw rate ``ψ̇ = (q sin φ + r cos φ) / cos θ`` of the latest frame: measured, not
  differentiated, so without the filter's lag (the rate is the kd term's input), with ~0.003
  rad/s of gyro noise and a bias (VN-100, < 10°/h) far below what a controller notices; the
  filter's rate is taken when the gyro's is missing.

Validity. x3 and x4 as in the ``sharps`` suite: the filter started, the sensor fresh by the one
freshness rule (:mod:`.freshness`), not suspect (:mod:`.beliefs`). x1 and x2: the filter started
(a first USBL fix), the heading valid, and the axis' position σ at most ``sigma_bound_m``; above
it the DOF is not valid with the reason in ``VehicleState.why_invalid`` (the supervisor's
reason), valid again once fixes bring σ back. A DVL without bottom lock, silent or frozen, a
silent USBL or one whose fixes the gate refuses, make x1 and x2 **degraded** (still valid, the
reason in ``VehicleState.degraded``), with σ growing. Each change is an event (WARNING when a DOF
degrades or becomes invalid, or the gate re-initialises on the fixes; INFO when it returns) for
the daemon's log.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING

import numpy as np

from rovd import SENSORS
from rovd.config.estimation import EstimationConfig
from rovd.config.sensors import SensorsConfig
from rovd.drivers.measurement import Measurement
from rovd.estimation.beliefs import Belief, Beliefs
from rovd.estimation.butterworth import DepthFilter
from rovd.estimation.estimator import VehicleState
from rovd.estimation.freshness import Freshness, FreshnessRule, Verdict
from rovd.estimation.gyro_reset import wrap
from rovd.estimation.horizontal import AxisView, HorizontalFilter
from rovd.estimation.velocity import KalmanVelocity
from rovd.frames import world_to_body

if TYPE_CHECKING:
    from rovd.estimation.horizontal import FixResult

_DOFS = ("x1", "x2", "x3", "x4")
_AGE_SLACK_S = 0.1  # a fix's age this far below 0 is clock jitter between topside and vehicle


class DvlUsblEstimator:
    """Turns DVL, USBL, AHRS and depth measurements into a :class:`VehicleState`.

    Args:
        config: estimation settings (``suite = "dvl_usbl"``; its ``dvl_usbl`` table).
        freshness: sensor name → freshness rule or its keyword arguments
            (``SensorsConfig.freshness_rules()``); missing names take ``SensorsConfig``'s.
        accel_max: coordinate x1..x4 → the vehicle's acceleration bound (``motion.py``): the
            physical terms of the gates; None: statistical gates only.
        speed_max: coordinate → speed bound, for the Kalman gates' time-stamp allowance.
    """

    def __init__(
        self,
        config: EstimationConfig | None = None,
        freshness: Mapping[str, FreshnessRule | Mapping[str, float | None]] | None = None,
        accel_max: Mapping[str, float] | None = None,
        speed_max: Mapping[str, float] | None = None,
    ) -> None:
        self.config = cfg = config if config is not None else EstimationConfig(suite="dvl_usbl")
        self.settings = du = cfg.dvl_usbl
        rules = {**SensorsConfig().freshness_rules(), **(freshness or {})}
        self.freshness = Freshness(
            {n: r if isinstance(r, FreshnessRule) else FreshnessRule(**r) for n, r in rules.items()}
        )
        self.accel_max = dict(accel_max or {})
        df = cfg.depth_filter
        self.depth_filter = DepthFilter(df.cutoff_hz, df.sample_rate_hz, df.max_gap_s)
        self.horizontal = HorizontalFilter(
            du.accel_psd,
            du.history_s,
            du.gate_sigma,
            du.max_refusals,
            du.dr_error_fraction,
            accel_max=self.accel_max.get("x1"),
            velocity_gap_s=self.freshness.sensors["dvl"].rule.stale_after_s
            if "dvl" in self.freshness.sensors
            else 1.0,
        )
        self.kf: dict[str, AxisView | KalmanVelocity] = {
            "x1": AxisView(self.horizontal, 0),
            "x2": AxisView(self.horizontal, 1),
        }
        for dof, unit in (("x3", "m"), ("x4", "rad")):
            k = cfg.kalman[dof]
            self.kf[dof] = KalmanVelocity(
                k.jerk_psd,
                cfg.meas_sigma(dof),
                gate_sigma=k.gate_sigma,
                max_rejects=k.max_rejects,
                accel_max=self.accel_max.get(dof),
                unit=unit,
                stamp_error=(speed_max or {}).get(dof, 0.0) * cfg.stamp_jitter_s,
            )
        self._kv3: KalmanVelocity = self.kf["x3"]  # type: ignore[assignment]
        self._kv4: KalmanVelocity = self.kf["x4"]  # type: ignore[assignment]
        # The suspect rule's bookkeeping: paro feeds x3, the AHRS x4 (and through the heading
        # x1, x2); the horizontal filter's refusals end in a re-initialisation, never in doubt.
        self._feeds: dict[str, tuple[int, ...]] = {n: () for n in SENSORS}
        self._feeds.update({"paro": (2,), "ahrs": (3,)})
        self._dof_feeds = [(3,), (3,), (2,), (3,)]
        self.events: list[tuple[int, str]] = []  # (logging level, line), drained by the daemon
        self.beliefs = Beliefs(
            self.kf,  # type: ignore[arg-type]
            None,
            self._feeds,
            self._dof_feeds,
            {d: cfg.kalman[d].max_rejects for d in _DOFS},
            gated=bool(self.accel_max),
            events=self.events,
        )
        self._last_t: dict[str, float] = {}
        self._after_stale = False
        self._heading: float | None = None  # unwrapped AHRS heading [rad]
        self.pitch = math.nan
        self.roll = math.nan
        self._euler_rate = math.nan  # ψ̇ from the latest AHRS gyro frame [rad/s]
        self._fix_key: tuple[float, float, float] | None = None  # the last fix (t, n, e)
        self.counts = {"usbl_repeats": 0, "usbl_age_out_of_range": 0, "dvl_no_heading": 0}
        self._degraded: dict[str, str] = {}
        self._why_invalid: dict[str, str] = {}
        self.last_state: VehicleState | None = None

    # ---- freshness and beliefs (the same rules as the sharps suite) ---------------------

    def verdict(self, sensor: str, now: float) -> Verdict:
        """Freshness of ``sensor`` at ``now``: stale or not, why, ages."""
        return self.freshness.verdict(sensor, now)

    def stale_sensors(self, names: Iterable[str], now: float) -> list[str]:
        """The sensors among ``names`` that are stale (silent or frozen) at ``now``."""
        return self.freshness.stale(names, now)

    def suspect_sensors(self, names: Iterable[str], now: float) -> dict[str, str]:
        """The sensors among ``names`` whose output is physically impossible, with the reason."""
        return self.beliefs.suspect_sensors(names)

    def belief(self) -> Belief:
        """Gate refusals, restarts (re-initialisations for x1, x2) and suspect sensors."""
        return self.beliefs.belief()

    # ---- input --------------------------------------------------------------------------

    def update(self, measurements: Mapping[str, Measurement | None], now: float) -> VehicleState:
        """Take each sensor's latest measurement (new ones only) and return the state at ``now``."""
        for name, m in measurements.items():
            if m is None:
                continue
            last = self._last_t.get(name)
            if last is None or m.t > last:
                self.ingest(m)
        return self.state(now)

    def ingest(self, m: Measurement) -> None:
        """Process one measurement (each exactly once, in arrival order per sensor)."""
        self._last_t[m.sensor] = m.t
        idx = self._feeds.get(m.sensor, ())
        # Back from a stale spell: the Kalman track across it is no track (as in the sharps
        # suite); the horizontal filter needs no restart, its σ grew through the spell.
        self._after_stale = (
            any(self.kf[_DOFS[i]].initialized for i in idx)
            and self.freshness.verdict(m.sensor, m.t).stale
        )
        self.freshness.observe(m)
        handler = getattr(self, f"_ingest_{m.sensor}", None)
        if handler is not None:
            restarts = [self.kf[_DOFS[i]].restarts for i in idx]
            handler(m)
            self.beliefs.track(m.sensor, restarts, 0)

    def _ingest_paro(self, m: Measurement) -> None:
        if "depth" in m.values:
            self.depth_filter.take(self._kv3, m.t, m.values["depth"], self._after_stale)

    def _ingest_ahrs(self, m: Measurement) -> None:
        vals = m.values
        self.pitch = vals.get("pitch", self.pitch)
        self.roll = vals.get("roll", self.roll)
        q, r = vals.get("q", math.nan), vals.get("rate", math.nan)
        th, ph = self.pitch, self.roll
        if math.isfinite(th) and math.isfinite(ph) and math.isfinite(q):
            self._euler_rate = (q * math.sin(ph) + r * math.cos(ph)) / math.cos(th)
        else:  # level: the body yaw rate is the heading's
            self._euler_rate = r
        h = vals.get("heading", math.nan)
        if not math.isfinite(h):
            return
        prev = self._heading
        self._heading = wrap(h) if prev is None else prev + wrap(h - prev)
        self._kv4.update_or_restart(m.t, self._heading, self._after_stale)

    def _ingest_dvl(self, m: Measurement) -> None:
        du, vals = self.settings, m.values
        latency = vals.get("latency", math.nan)
        t = m.t - (latency if math.isfinite(latency) and latency >= 0.0 else du.dvl_latency_s)
        vx, vy, vz = (vals.get(k, math.nan) for k in ("vx", "vy", "vz"))
        if vals.get("valid", 1.0) != 1.0 or not (math.isfinite(vx) and math.isfinite(vy)):
            self.horizontal.no_lock(t)  # never a zero velocity
            return
        if not self._kv4.initialized:
            self.counts["dvl_no_heading"] += 1
            self.horizontal.no_lock(t)
            return
        psi = self._kv4.predict(t)[0]
        vn, ve = _to_world(vx, vy, vz if math.isfinite(vz) else 0.0, psi, self, du.dvl_mount_yaw)
        floor2 = du.dvl_sigma_floor**2
        var_x, var_y = (vals.get(k, math.nan) for k in ("var_vx", "var_vy"))
        var_x = var_x if var_x > floor2 else floor2  # NaN compares False: the floor
        var_y = var_y if var_y > floor2 else floor2
        c, s = math.cos(psi + du.dvl_mount_yaw), math.sin(psi + du.dvl_mount_yaw)
        rot = np.array([[c, -s], [s, c]])
        cov = rot @ np.diag([var_x, var_y]) @ rot.T
        across = np.array([-ve, vn])  # J z: the heading's error turns the velocity across it
        cov += du.heading_sigma**2 * np.outer(across, across)
        self.horizontal.dvl(t, (vn, ve), cov)

    def _ingest_usbl(self, m: Measurement) -> None:
        du, vals = self.settings, m.values
        n, e = vals.get("x", math.nan), vals.get("y", math.nan)
        if not (math.isfinite(n) and math.isfinite(e)):
            return
        age = vals.get("age", math.nan)
        if math.isfinite(age) and -_AGE_SLACK_S <= age <= du.history_s:
            t = m.t - max(age, 0.0)
        else:
            if math.isfinite(age):  # the topside's clock and ours disagree: not its time
                self.counts["usbl_age_out_of_range"] += 1
            t = m.t - du.usbl_latency_s
        key = (round(t, 3), n, e)
        if key == self._fix_key:  # a topside repeating its last fix: no new information
            self.counts["usbl_repeats"] += 1
            return
        self._fix_key = key
        o_n, o_e, o_d = du.usbl_origin_ned
        depth = vals.get("z", math.nan)
        if not math.isfinite(depth):
            depth = self._kv3.predict(t)[0] if self._kv3.initialized else o_d
        slant = math.sqrt((n - o_n) ** 2 + (e - o_e) ** 2 + (depth - o_d) ** 2)
        res = self.horizontal.usbl(t, n, e, du.usbl_sigma_m + du.usbl_sigma_fraction * slant)
        if res.reinit:
            self._reinit_event(res)

    def _reinit_event(self, res: FixResult) -> None:
        jn, je = self.horizontal.last_reinit
        self.events.append(
            (
                logging.WARNING,
                f"usbl: {self.settings.max_refusals} fixes in a row refused by the gate (the "
                f"last {math.hypot(*res.innovation):.3g} m off the estimate): x1, x2 "
                f"re-initialised on the fixes ({jn:+.3g} m north, {je:+.3g} m east)",
            )
        )

    # ---- output -------------------------------------------------------------------------

    def state(self, now: float) -> VehicleState:
        """The state at ``now`` [s], every filter extrapolated to it (no filter is changed)."""
        x = [0.0] * 4
        xd = [0.0] * 4
        sigma = [math.nan] * 4
        valid = [False] * 4
        age = [math.inf] * 4
        kv3, kv4, hf = self._kv3, self._kv4, self.horizontal
        for i, (kv, sensor) in enumerate(((kv3, "paro"), (kv4, "ahrs")), start=2):
            v = self.freshness.verdict(sensor, now)
            age[i] = v.age_s
            if kv.initialized:
                x[i], xd[i] = kv.predict(now)
                sigma[i] = kv.sigma[0]
            valid[i] = kv.initialized and not v.stale and not kv.suspect
        depth = self.depth_filter.advanced(now, xd[2])
        if depth is not None and self.config.depth_position == "butterworth":
            x[2] = depth
        if self.settings.heading_rate == "gyro" and math.isfinite(self._euler_rate):
            xd[3] = self._euler_rate
        dvl, usbl = self.freshness.verdict("dvl", now), self.freshness.verdict("usbl", now)
        age[0] = age[1] = min(dvl.age_s, usbl.age_s)
        if hf.initialized:
            x[0], x[1], xd[0], xd[1], sigma[0], sigma[1] = hf.predict(now)
            valid[0] = valid[1] = True  # then: finite, the heading valid, σ within its bound
        u, v_body = world_to_body(xd[0], xd[1], x[3])
        vb = [u, v_body, xd[2], xd[3]]
        fin = math.isfinite
        valid = [valid[i] and fin(x[i]) and fin(vb[i]) for i in range(4)]
        bound = self.settings.sigma_bound_m
        degraded = self._degradation(dvl, usbl) if hf.initialized else ""
        why: dict[str, str] = {}
        for i in (0, 1):
            if not hf.initialized:
                why[_DOFS[i]] = "usbl: no fix yet (dead reckoning needs a first position)"
            elif not sigma[i] <= bound:
                why[_DOFS[i]] = f"position σ {sigma[i]:.2f} m above the bound {bound:.2f} m" + (
                    f" ({degraded})" if degraded else ""
                )
            valid[i] = valid[i] and valid[3] and _DOFS[i] not in why
        self._track(degraded, why, sigma)
        self.last_state = VehicleState(
            t=now,
            x=np.array(x, dtype=float),
            v=np.array(vb, dtype=float),
            valid=np.array(valid, dtype=bool),
            age=np.array(age, dtype=float),
            x_dot=np.array(xd, dtype=float),
            pitch=self.pitch,
            roll=self.roll,
            sigma=np.array(sigma, dtype=float),
            degraded=dict(self._degraded),
            why_invalid=dict(self._why_invalid),
        )
        return self.last_state

    def _degradation(self, dvl: Verdict, usbl: Verdict) -> str:
        """Why x1, x2 are degraded ("" when they are not): the DVL's and the USBL's part."""
        hf = self.horizontal
        if dvl.stale:
            d = "dvl: no report yet" if dvl.reason == "never" else f"dvl {dvl.reason}"
        else:
            d = "" if hf.lock else "dvl: no bottom lock"
        if usbl.stale:
            f = f"usbl {usbl.reason}"
        else:
            f = "usbl: fixes refused by the gate" if hf.run else ""
        if d and f:
            return f"{d} and {f}, position predicted at constant velocity, σ growing"
        if d:
            return f"{d}, position from USBL fixes alone"
        return f"{f}, position by dead reckoning alone, σ growing" if f else ""

    def _track(self, degraded: str, why: Mapping[str, str], sigma: list[float]) -> None:
        """Events for the changes of x1, x2's degradation and σ validity (not before a fix)."""
        was = self._degraded.get("x1", "")
        if degraded != was:
            if degraded:
                self.events.append((logging.WARNING, f"x1, x2 degraded: {degraded}"))
            else:
                self.events.append((logging.INFO, f"x1, x2 no longer degraded (was: {was})"))
            self._degraded = {"x1": degraded, "x2": degraded} if degraded else {}
        for dof, i in (("x1", 0), ("x2", 1)):
            old, new = self._why_invalid.get(dof), why.get(dof)
            if (old is None) == (new is None):
                continue
            if new is not None:
                self._why_invalid[dof] = new
                if self.horizontal.initialized:
                    self.events.append((logging.WARNING, f"{dof} not valid: {new}"))
            else:
                first = self._why_invalid.pop(dof).startswith("usbl: no fix yet")
                how = "valid at the first USBL fix" if first else "valid again"
                self.events.append((logging.INFO, f"{dof} {how}: position σ {sigma[i]:.2f} m"))


def _to_world(
    vx: float, vy: float, vz: float, psi: float, est: DvlUsblEstimator, mount_yaw: float
) -> tuple[float, float]:
    """The DVL's velocity (its frame) → world north, east [m/s]: the mount's yaw, then the
    vehicle's roll φ, pitch θ and heading ψ (Z-Y-X Euler angles; φ, θ = 0 when unknown)."""
    cm, sm = math.cos(mount_yaw), math.sin(mount_yaw)
    bx, by, bz = cm * vx - sm * vy, sm * vx + cm * vy, vz
    th = est.pitch if math.isfinite(est.pitch) else 0.0
    ph = est.roll if math.isfinite(est.roll) else 0.0
    cp, sp = math.cos(psi), math.sin(psi)
    ct, st = math.cos(th), math.sin(th)
    cf, sf = math.cos(ph), math.sin(ph)
    n = cp * ct * bx + (cp * st * sf - sp * cf) * by + (cp * st * cf + sp * sf) * bz
    e = sp * ct * bx + (sp * st * sf + cp * cf) * by + (sp * st * cf - cp * sf) * bz
    return n, e
