"""The ``dvl_usbl`` suite's estimator: DVL + USBL + AHRS + pressure depth → :class:`VehicleState`.

Sources per DOF (``EstimationConfig.dvl_usbl``):

* x1, x2 (world north, east): :class:`~rovd.estimation.horizontal.HorizontalFilter`, the DVL's
  bottom-locked velocity rotated into the world by the AHRS heading (and pitch, roll; the DVL's
  mount yaw), integrated between USBL fixes and corrected by each fix at its time of validity
  (arrival − the GGA's ``age``, or − ``usbl_latency_s``; the DVL's report at arrival − its
  ``latency``); a velocity back after a loss of bottom lock enters over ``dvl_rejoin_s``
  (that module's rejoin), not in one report. The equations are in that module's text; the
  report's conversion and its physical test (a speed the vehicle cannot have: the DVL suspect
  after a run) in :mod:`.dvl`.
  A fix whose age is outside [−0.1 s, ``history_s``] (the topside's clock is not ours) is
  taken at the configured latency instead (counted); a fix repeated by the topside (same time,
  same position) is no new information and is skipped (counted).
* x3: the Paroscientific depth exactly as the ``sharps`` suite takes it (one code path:
  :meth:`.butterworth.DepthFilter.take` and :meth:`~.butterworth.DepthFilter.advanced`): the x3
  Kalman filter with its gate, the §IV-A Butterworth, the lag compensated by the velocity.
* x4: the AHRS heading (plus the site's ``declination``: the USBL's frame is true north),
  unwrapped, through the x4 :class:`~.velocity.KalmanVelocity` (its gate
  and suspect rule as for any heading); its rate, with ``heading_rate = "gyro"``, is the AHRS
  gyro's Euler yaw rate ``ψ̇ = (q sin φ + r cos φ) / cos θ`` of the latest frame: measured, not
  differentiated, so without the filter's lag (the rate is the kd term's input), with ~0.003
  rad/s of gyro noise and a bias (VN-100, < 10°/h) far below what a controller notices; the
  filter's rate is taken when the gyro's is missing.

Validity. x3 and x4 as in the ``sharps`` suite: the filter started, the sensor fresh by the one
freshness rule (:mod:`.freshness`), not suspect (:mod:`.beliefs`). x1 and x2: the filter started
(a first USBL fix), the heading valid, and the axis' position σ at most ``sigma_bound_m``; above
it the DOF is not valid with the reason in ``VehicleState.why_invalid`` (the supervisor's
reason), valid again once fixes bring σ back. A DVL without bottom lock, silent, frozen or
suspect, a silent USBL or one whose fixes the gate refuses, make x1 and x2 **degraded** (still
valid, the reason in ``VehicleState.degraded``), with σ growing; after the DVL's velocity
returns they stay degraded while the estimate recovers (``HorizontalFilter.recovering``: the
velocity rejoining, the position σ not yet back near its value at the loss), so that a
schedule of degraded gains (``rovd.control.gain_schedule``) returns to the normal ones on an
estimate as good as before. Each change is an event
(WARNING when a DOF degrades or becomes invalid, the DVL becomes suspect or the gate
re-initialises on the fixes; INFO when it returns) for the daemon's log.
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
from rovd.estimation.dvl import DvlVelocity
from rovd.estimation.estimator import VehicleState
from rovd.estimation.freshness import Freshness, FreshnessRule, Verdict
from rovd.estimation.gyro_reset import wrap
from rovd.estimation.horizontal import AxisView, HorizontalFilter
from rovd.estimation.suite_base import SuiteEstimator
from rovd.estimation.velocity import KalmanVelocity
from rovd.frames import world_to_body

if TYPE_CHECKING:
    from rovd.estimation.horizontal import FixResult

_DOFS = ("x1", "x2", "x3", "x4")
_DVL_WHY = {
    "no_lock": "no bottom lock",
    "no_heading": "no heading yet to turn its velocity",
    "impossible": "velocity beyond the vehicle's, refused",
}
_AGE_SLACK_S = 0.1  # a fix's age this far below 0 is clock jitter between topside and vehicle


class DvlUsblEstimator(SuiteEstimator):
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
            rejoin_s=du.dvl_rejoin_s,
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
        self._yaw_rate = math.nan  # the body's yaw rate r, the gyro's z [rad/s]
        self._fix_key: tuple[float, float, float] | None = None  # the last fix (t, n, e)
        self.counts = {"usbl_repeats": 0, "usbl_age_out_of_range": 0}
        self.dvl = DvlVelocity(
            du, (speed_max or {}).get("x1"), du.gate_sigma, cfg.kalman["x1"].max_rejects
        )
        self.dvl_state = (
            "no report yet"  # why the latest DVL report gave no velocity ("" if it did)
        )
        self.conditions = HorizontalConditions(self.horizontal, du.sigma_bound_m, self.events)
        self.last_state: VehicleState | None = None

    # ---- beliefs (the suspect rule, and the DVL's own: speeds it cannot have) ------------

    def suspect_sensors(self, names: Iterable[str], now: float) -> dict[str, str]:
        """The sensors among ``names`` whose output is physically impossible, with the reason."""
        names = tuple(names)
        out = self.beliefs.suspect_sensors(names)
        if self.dvl.suspect and "dvl" in names:
            out = {**out, "dvl": self.dvl.suspect_reason}
        return out

    def belief(self) -> Belief:
        """Gate refusals, restarts (re-initialisations for x1, x2) and suspect sensors."""
        b = self.beliefs.belief()
        if self.dvl.suspect:
            b.suspect["dvl"] = self.dvl.suspect_reason
        return b

    # ---- input --------------------------------------------------------------------------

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
        self._yaw_rate = r
        th, ph = self.pitch, self.roll
        if math.isfinite(th) and math.isfinite(ph) and math.isfinite(q):
            self._euler_rate = (q * math.sin(ph) + r * math.cos(ph)) / math.cos(th)
        else:  # level: the body yaw rate is the heading's
            self._euler_rate = r
        h = vals.get("heading", math.nan) + self.settings.declination  # into true north
        if not math.isfinite(h):
            return
        prev = self._heading
        self._heading = wrap(h) if prev is None else prev + wrap(h - prev)
        self._kv4.update_or_restart(m.t, self._heading, self._after_stale)

    def _ingest_dvl(self, m: Measurement) -> None:
        if "vx" not in m.values:  # its dead-reckoning report: this filter keeps its own
            return
        kv4, was = self._kv4, self.dvl.suspect_reason
        heading = (lambda t: kv4.predict(t)[0]) if kv4.initialized else None
        r = self.dvl.read(m.t, m.values, heading, self.pitch, self.roll, self._yaw_rate)
        self.dvl_state = _DVL_WHY.get(r.why, "")
        if r.velocity is None or r.cov is None:
            self.horizontal.no_lock(r.t)  # never a zero velocity
        else:
            self.horizontal.dvl(r.t, r.velocity, r.cov)
        now = self.dvl.suspect_reason
        if now and not was:
            self.events.append(
                (logging.WARNING, f"dvl suspect ({now}): x1, x2 without its velocity")
            )
        elif was and not now:
            self.events.append((logging.INFO, f"dvl consistent again (was: {was})"))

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
        cond = self.conditions
        degraded, why = cond.assess(dvl, self.dvl_state, usbl, sigma, hf.recovering(now))
        valid[0] = valid[0] and valid[3] and "x1" not in why
        valid[1] = valid[1] and valid[3] and "x2" not in why
        cond.track(degraded, why, sigma)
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
            degraded=dict(cond.degraded),
            why_invalid=dict(cond.why_invalid),
        )
        return self.last_state


class HorizontalConditions:
    """Whether x1, x2 are degraded or invalid, why, and the events when that changes.

    Args:
        horizontal: the suite's horizontal filter (its lock and refused run).
        sigma_bound: the position σ [m] above which a DOF is not valid.
        events: where the events go, (logging level, line).
    """

    def __init__(
        self, horizontal: HorizontalFilter, sigma_bound: float, events: list[tuple[int, str]]
    ) -> None:
        self.horizontal = horizontal
        self.sigma_bound = sigma_bound
        self.events = events
        self.degraded: dict[str, str] = {}  # DOF -> why, as of the last ``track``
        self.why_invalid: dict[str, str] = {}

    def assess(
        self,
        dvl: Verdict,
        dvl_state: str,
        usbl: Verdict,
        sigma: list[float],
        rejoining: bool = False,
    ) -> tuple[str, dict[str, str]]:
        """(why x1, x2 are degraded or "", DOF -> why it is invalid) from the sensors' verdicts,
        why the latest DVL report gave no velocity (``dvl_state``, "" if it did), the
        position σ per DOF and whether the DVL's velocity is still rejoining after a loss
        (degraded until it has: the velocity is not yet the DVL's)."""
        hf = self.horizontal
        if not hf.initialized:
            first = "usbl: no fix yet (dead reckoning needs a first position)"
            return "", {"x1": first, "x2": first}
        degraded = self._degradation(dvl, dvl_state, usbl, rejoining)
        why: dict[str, str] = {}
        bound = self.sigma_bound
        for i, dof in ((0, "x1"), (1, "x2")):
            if not sigma[i] <= bound:
                why[dof] = f"position σ {sigma[i]:.2f} m above the bound {bound:.2f} m" + (
                    f" ({degraded})" if degraded else ""
                )
        return degraded, why

    def _degradation(
        self, dvl: Verdict, dvl_state: str, usbl: Verdict, rejoining: bool = False
    ) -> str:
        """Why x1, x2 are degraded ("" when they are not): the DVL's and the USBL's part."""
        hf = self.horizontal
        if dvl.stale:
            d = "dvl: no report yet" if dvl.reason == "never" else f"dvl {dvl.reason}"
        else:
            d = f"dvl: {dvl_state}" if dvl_state else ""
        if not d and rejoining:
            return "dvl: velocity back, the estimate recovering (its velocity rejoining, σ)"
        if usbl.stale:
            f = f"usbl {usbl.reason}"
        else:
            f = "usbl: fixes refused by the gate" if hf.run else ""
        if d and f:
            return f"{d} and {f}, position predicted at constant velocity, σ growing"
        if d:
            return f"{d}, position from USBL fixes alone"
        return f"{f}, position by dead reckoning alone, σ growing" if f else ""

    def track(self, degraded: str, why: Mapping[str, str], sigma: list[float]) -> None:
        """Events for the changes of x1, x2's degradation and σ validity (not before a fix)."""
        was = self.degraded.get("x1", "")
        if degraded != was:
            if degraded:
                self.events.append((logging.WARNING, f"x1, x2 degraded: {degraded}"))
            else:
                self.events.append((logging.INFO, f"x1, x2 no longer degraded (was: {was})"))
            self.degraded = {"x1": degraded, "x2": degraded} if degraded else {}
        for dof, i in (("x1", 0), ("x2", 1)):
            old, new = self.why_invalid.get(dof), why.get(dof)
            if (old is None) == (new is None):
                continue
            if new is not None:
                self.why_invalid[dof] = new
                if self.horizontal.initialized:
                    self.events.append((logging.WARNING, f"{dof} not valid: {new}"))
            else:
                first = self.why_invalid.pop(dof).startswith("usbl: no fix yet")
                how = "valid at the first USBL fix" if first else "valid again"
                self.events.append((logging.INFO, f"{dof} {how}: position σ {sigma[i]:.2f} m"))
