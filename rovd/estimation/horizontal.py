"""Horizontal position from DVL dead reckoning corrected by USBL fixes at their time of validity.

One 2-D Kalman filter (not one per axis): the DVL's velocity is measured in the vehicle's frame
and rotated by the heading into the world, so its noise in north and east is correlated
(``R Σ Rᵀ`` and the heading error across the track); a filter per axis would drop that
correlation. Four states cost nothing at 5-15 Hz.

State (world NED, horizontal), constant velocity driven by white acceleration of spectral
density q [m²/s³]::

    x = [n, e, v_n, v_e]ᵀ,   x(t + h) = F x(t) + w,   F = [[I, h I], [0, I]],
    Q = q [[h³/3 I, h²/2 I], [h²/2 I, h I]]            (I: 2 × 2)

DVL velocity report (bottom lock) at its time of validity t = arrival − ``latency``::

    z_v = R_z(ψ) R_y(θ) R_x(φ) (R_z(ψ_m) [v_x, v_y, v_z]ᵀ − ω × r_d)  (horizontal part),
    H_v = [0 I],   R_v = C diag(σ_x², σ_y²) Cᵀ + σ_ψ² (J z_v)(J z_v)ᵀ,   J = [[0, −1], [1, 0]]

with ψ the AHRS heading at t (the x4 filter's, declination added), θ, φ the AHRS pitch and
roll, ψ_m the DVL's mount yaw, ω × r_d the turn's velocity at the DVL's place on the body (yaw
rate from the AHRS gyro), C the 2-D rotation by ψ + ψ_m, σ² = max(reported variance, floor²),
and the last term the heading's error σ_ψ turning the velocity across the track
(∂(R v)/∂ψ = J R v). The conversion is :mod:`.dvl`'s.
USBL fix at its time of validity t = arrival − ``age`` (the GGA time) or − the configured
latency::

    z_p = [x, y]ᵀ,  H_p = [I 0],  R_p = σ_f² I,  σ_f = σ_0 + k · slant range

Each measurement is the usual update ``S = H P Hᵀ + R, K = P Hᵀ S⁻¹, x += K (z − H x),
P −= K S Kᵀ``.

**Rejoin** (the DVL's velocity back after a loss of bottom lock, or after a gap longer than
``velocity_gap_s``): its information enters gradually, not in one report. The k-th report of
the new spell, τ_k after its first, is applied with its variance inflated by the velocity's
own predicted covariance::

    R_k = R_v + c_k P⁻_vv,   c_k = (1 − g_k) / g_k,   g_k = min(1, max(τ_k / T, g_min))

(T = ``rejoin_s``, g_min = 0.01). Then ``S = (1 + c_k) P⁻_vv + R_v`` and the velocity's gain
``K_v = P⁻_vv S⁻¹`` is similar to ``((1 + c_k) I + P^-½ R_v P^-½)⁻¹``: its eigenvalues are at
most g_k, so one report moves the velocity by at most the fraction g_k of its innovation, the
fraction growing linearly to 1 (nominal ``R_v``) over T. With N = T · rate reports the largest
single step is about ``0.6 e₀ / √N`` of the velocity's error e₀ at the return (one report
would take all of it), and the error left after T is ``∏(1 − g_k) ≈ e^(−N/2)``. An inflated R
makes the update conservative (``P −= K S Kᵀ`` is Joseph's form with R_k ≥ R_v), so the
covariance stays an upper bound and the estimate converges as without it, only later.
T = 0: no rejoin. The filter's first velocity (none before it) enters at once, as it always did.

Between measurements nothing is integrated but the model: without bottom lock
(DVL ``valid`` 0, NaN velocities, or a silent DVL) no velocity update comes, the state moves on
at the last velocity and P grows as ``P_pp(h) = P_pp + 2h P_pv + h² P_vv + q h³/3``. Constant
velocity rather than a decaying one: the filter does not know the thrust, a vehicle flying a
trajectory keeps its speed through a short loss (its inertia), and a decay would assert it
stops; the covariance, not the mean, says how little is known.

**Time of validity, by rewinding** (not a delayed-state augmentation): the filter keeps a
history of the last ``history_s`` seconds, one snapshot per measurement (time, x, P, the
measurement itself). A measurement older than the newest snapshot is applied at its time: the
filter goes back to the last snapshot before it, predicts to its time, updates, and re-applies
every later measurement in order (predict, update) up to the newest. The result equals a filter
that had received each measurement at its time of validity, in time order. A fix older than the
history is refused (``too_old``); a DVL report older than the newest snapshot by more than the
history is dropped the same way.

**Gate** on USBL fixes (not on the DVL: its validity flag and covariance are its own gate). A
fix is refused only when both refuse it:

* statistics: ``d² = yᵀ S⁻¹ y > g²`` (``gate_sigma``);
* physics: ``|y| > g √λ_max(S) + f D + U``, what dead reckoning can physically have got wrong
  since the last accepted fix: ``f`` (``dr_error_fraction``) of the distance D it integrated
  with bottom lock (the DVL's scale error and the heading's), plus, without bottom lock, the
  most the vehicle can move unseen, ``U = Σ ½ a_max ((τ + h)² − τ²)`` with τ the time since the
  last velocity and a_max the vehicle's acceleration bound (``motion.py``; none: statistics
  only). A filter whose covariance is too optimistic therefore never refuses a fix that the
  sensors' physics allows.

**No lock-out**: after ``max_refusals`` refused fixes in a row the filter re-initialises on
them: each refused fix is carried to the newest one's time by the dead reckoning's own
displacement, their mean is the new position (σ² = the newest fix's σ_f² plus their spread), the
velocity is kept, and the history is re-applied from there (``reinits``, ``last_reinit``).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

_J = np.array([[0.0, -1.0], [1.0, 0.0]])


@dataclass(slots=True)
class _Snap:
    """The filter just after a measurement at ``t``: state, covariance, the measurement (kind
    ``"dvl"``, ``"nolock"``, ``"usbl"`` or ``"init"``: z, R) and the gate's bookkeeping: distance
    integrated with bottom lock ``dist`` [m] and unseen-motion bound ``unseen`` [m], both
    cumulative from the filter's start, the time of the last velocity ``t_vel`` [s], and
    whether the DVL has bottom lock from here on (``lock``), and when the current spell of DVL
    velocities began (``t_join``: NaN before the first, −inf for one that began before the
    filter did) for the rejoin."""

    t: float
    x: NDArray[np.float64]
    p: NDArray[np.float64]
    kind: str
    z: NDArray[np.float64]
    r: NDArray[np.float64]
    dist: float
    unseen: float
    t_vel: float
    lock: bool
    t_join: float = math.nan


@dataclass(frozen=True, slots=True)
class FixResult:
    """What became of one USBL fix: ``accepted``, or refused (``why``: ``"gate"``, ``"too_old"``),
    ``reinit`` when it completed a refused run and the filter re-initialised on the run;
    ``innovation`` [m] (n, e) against the prediction at its time."""

    accepted: bool
    why: str = ""
    reinit: bool = False
    innovation: tuple[float, float] = (math.nan, math.nan)


class HorizontalFilter:
    """The DVL/USBL filter of the module text.

    Args:
        accel_psd: q [m²/s³].
        history_s: how far back measurements are applied at their time [s].
        gate_sigma: g [σ].
        max_refusals: refused fixes in a row before re-initialising on them.
        dr_error_fraction: f, the physical gate's fraction of the distance integrated.
        accel_max: the vehicle's horizontal acceleration bound [m/s²]; None: statistical gate.
        velocity_gap_s: a velocity older than this [s] (a silent DVL) counts as none for the
            physical bound, as a report without bottom lock does.
        v0_sigma: σ of the velocity [m/s] when the filter starts without a DVL velocity.
        rejoin_s: T of the rejoin (module text) [s]; 0: a returning velocity enters at once.
    """

    REJOIN_GAIN_MIN = 0.01  # g_min: the first report back moves the velocity by ≤ 1 %
    RECOVERED_SIGMA_RATIO = 1.5  # recovered: position σ within this of its value at the loss

    def __init__(
        self,
        accel_psd: float,
        history_s: float,
        gate_sigma: float,
        max_refusals: int,
        dr_error_fraction: float,
        accel_max: float | None = None,
        velocity_gap_s: float = 1.0,
        v0_sigma: float = 0.5,
        rejoin_s: float = 0.0,
    ) -> None:
        self.rejoin_s = float(rejoin_s)
        self.velocity_gap_s = float(velocity_gap_s)
        self.q = float(accel_psd)
        self.history_s = float(history_s)
        self.gate2 = float(gate_sigma) ** 2
        self.gate = float(gate_sigma)
        self.max_refusals = int(max_refusals)
        self.f = float(dr_error_fraction)
        self.accel_max = accel_max
        self.v0_var = float(v0_sigma) ** 2
        self.hist: list[_Snap] = []
        self._times: list[float] = []
        self.velocity: tuple[float, float] | None = None  # the latest DVL world velocity
        self.sigma_at_loss: float | None = None  # position σ [m] when bottom lock was lost
        self.lock = False  # the latest DVL report had bottom lock
        self.accepted = 0
        self.rejected = 0  # refused by the gate
        self.too_old = 0
        self.reinits = 0
        self.last_reinit = (0.0, 0.0)  # the last re-initialisation's jump (n, e) [m]
        # The refused run: (t, z, predicted position at t, σ_f²) per fix.
        self.run: list[tuple[float, NDArray[np.float64], NDArray[np.float64], float]] = []
        # At the last accepted fix: (dist, unseen) to measure the physical bound from.
        self._anchor = (0.0, 0.0)

    # ---- the model ----------------------------------------------------------------------

    @property
    def initialized(self) -> bool:
        return bool(self.hist)

    @property
    def t(self) -> float:
        """The newest measurement's time of validity [s] (0 before the first fix)."""
        return self.hist[-1].t if self.hist else 0.0

    def _predict(self, s: _Snap, t: float) -> tuple[NDArray, NDArray, float, float]:
        """(x, P, dist, unseen) of snapshot ``s`` carried to ``t`` ≥ s.t."""
        h = t - s.t
        x, p = s.x, s.p
        if h <= 0.0:
            return x.copy(), p.copy(), s.dist, s.unseen
        f = np.eye(4)
        f[0, 2] = f[1, 3] = h
        q = self.q
        qm = np.zeros((4, 4))
        qm[0, 0] = qm[1, 1] = q * h**3 / 3.0
        qm[0, 2] = qm[2, 0] = qm[1, 3] = qm[3, 1] = q * h * h / 2.0
        qm[2, 2] = qm[3, 3] = q * h
        x2 = f @ x
        p2 = f @ p @ f.T + qm
        dist, unseen = s.dist, s.unseen
        if s.lock and t - s.t_vel <= self.velocity_gap_s:
            dist += math.hypot(x[2], x[3]) * h
        elif self.accel_max is not None:
            tau = s.t - s.t_vel
            unseen += 0.5 * self.accel_max * ((tau + h) ** 2 - tau * tau)
        return x2, p2, dist, unseen

    @staticmethod
    def _update(
        x: NDArray, p: NDArray, z: NDArray, r: NDArray, pos: bool
    ) -> tuple[NDArray, NDArray]:
        sl = slice(0, 2) if pos else slice(2, 4)
        s = p[sl, sl] + r
        k = p[:, sl] @ np.linalg.inv(s)
        x = x + k @ (z - x[sl])
        p = p - k @ s @ k.T
        return x, 0.5 * (p + p.T)

    def _apply(self, prev: _Snap, t: float, kind: str, z: NDArray, r: NDArray) -> _Snap:
        """``prev`` carried to ``t`` and updated with one measurement."""
        x, p, dist, unseen = self._predict(prev, t)
        t_vel, lock, t_join = prev.t_vel, prev.lock, prev.t_join
        if kind == "dvl":
            if math.isnan(t_join):  # the first velocity: nothing to rejoin
                t_join = -math.inf
            elif not lock or t - t_vel > self.velocity_gap_s:
                t_join = t  # back after a loss or a gap: a new spell
            x, p = self._update(x, p, z, self._rejoin_r(r, p, t - t_join), pos=False)
            t_vel, lock = t, True
        elif kind == "nolock":
            lock = False
        elif kind == "usbl":
            x, p = self._update(x, p, z, r, pos=True)
        else:  # init: the position and its covariance replaced, the velocity kept
            x = np.array([z[0], z[1], x[2], x[3]])
            p = p.copy()
            p[:2, :] = 0.0
            p[:, :2] = 0.0
            p[:2, :2] = r
        return _Snap(t, x, p, kind, z, r, dist, unseen, t_vel, lock, t_join)

    def _rejoin_r(self, r: NDArray, p: NDArray, since: float) -> NDArray:
        """R_k of the rejoin (module text) for a report ``since`` [s] into its spell."""
        if self.rejoin_s <= 0.0 or since >= self.rejoin_s:
            return r
        g = max(since / self.rejoin_s, self.REJOIN_GAIN_MIN)
        return r + (1.0 - g) / g * p[2:4, 2:4]

    def _insert(self, t: float, kind: str, z: NDArray, r: NDArray) -> bool:
        """Apply a measurement at its time ``t``: at the end, or rewound into the history and
        the later measurements re-applied. False: older than the history."""
        k = bisect.bisect_right(self._times, t)
        if k == 0:
            return False
        later = self.hist[k:]
        del self.hist[k:], self._times[k:]
        snap = self._apply(self.hist[-1], t, kind, z, r)
        self._push(snap)
        for old in later:
            self._push(self._apply(self.hist[-1], old.t, old.kind, old.z, old.r))
        self._prune()
        return True

    def _push(self, s: _Snap) -> None:
        self.hist.append(s)
        self._times.append(s.t)

    def _prune(self) -> None:
        horizon = self.hist[-1].t - self.history_s
        n = bisect.bisect_left(self._times, horizon)
        if n > 1:  # keep one snapshot at or before the horizon to rewind to
            del self.hist[: n - 1], self._times[: n - 1]

    def at(self, t: float) -> tuple[NDArray, NDArray]:
        """(x, P) at ``t`` [s] from the last snapshot at or before it (the first if none)."""
        k = max(bisect.bisect_right(self._times, t) - 1, 0)
        x, p, _, _ = self._predict(self.hist[k], max(t, self.hist[k].t))
        return x, p

    # ---- measurements -------------------------------------------------------------------

    def dvl(self, t: float, v_world: tuple[float, float], cov: NDArray) -> bool:
        """A bottom-locked velocity [m/s] (world n, e) with covariance ``cov`` (2 × 2) at its
        time of validity ``t``. False: before the first fix, or older than the history."""
        self.lock = True
        self.velocity = v_world
        if not self.hist:
            return False
        return self._insert(t, "dvl", np.array(v_world, dtype=float), np.asarray(cov, float))

    def no_lock(self, t: float) -> None:
        """The DVL reported no bottom lock (or no usable velocity) at ``t`` [s]: nothing is
        integrated from there on (the physical bound counts unseen motion)."""
        was = self.lock
        self.lock = False
        self.velocity = None
        if was and self.hist and self.sigma_at_loss is None:
            self.sigma_at_loss = self._sigma_pos()
        if was and self.hist:
            self._insert(t, "nolock", np.zeros(2), np.zeros((2, 2)))

    def usbl(self, t: float, n: float, e: float, sigma: float) -> FixResult:
        """A USBL fix [m] with σ ``sigma`` [m] per axis at its time of validity ``t`` [s]."""
        z = np.array([n, e], dtype=float)
        r = np.eye(2) * sigma * sigma
        if not self.hist:
            v = self.velocity
            x = np.array([n, e, *(v if v is not None else (0.0, 0.0))], dtype=float)
            p = np.diag([sigma * sigma, sigma * sigma, self.v0_var, self.v0_var])
            t_join = -math.inf if v is not None else math.nan
            self._push(_Snap(t, x, p, "init", z, r, 0.0, 0.0, t, self.lock, t_join))
            self.accepted += 1
            self._anchor = (0.0, 0.0)
            return FixResult(True)
        k = bisect.bisect_right(self._times, t)
        if k == 0:
            self.too_old += 1
            return FixResult(False, "too_old")
        x, p, dist, unseen = self._predict(self.hist[k - 1], t)
        y = z - x[:2]
        s = p[:2, :2] + r
        d2 = float(y @ np.linalg.solve(s, y))
        innovation = (float(y[0]), float(y[1]))
        refused = d2 > self.gate2
        if refused and self.accel_max is not None:
            bound = self.gate * math.sqrt(float(np.linalg.eigvalsh(s)[-1]))
            bound += self.f * max(dist - self._anchor[0], 0.0)
            bound += max(unseen - self._anchor[1], 0.0)
            refused = math.hypot(*innovation) > bound
        if not refused:
            self._insert(t, "usbl", z, r)
            self.accepted += 1
            self.run = []
            self._anchor = (dist, unseen)
            return FixResult(True, innovation=innovation)
        self.rejected += 1
        self.run.append((t, z, x[:2].copy(), sigma * sigma))
        if len(self.run) < self.max_refusals:
            return FixResult(False, "gate", innovation=innovation)
        self._reinit()
        return FixResult(False, "gate", reinit=True, innovation=innovation)

    def _reinit(self) -> None:
        """Re-initialise on the refused run (module text): the fixes carried to the newest one's
        time by the dead reckoning's displacement, averaged."""
        t_new, _, pred_new, var_new = self.run[-1]
        carried = np.array([z + (pred_new - pred) for _, z, pred, _ in self.run])
        mean = carried.mean(axis=0)
        spread = carried.var(axis=0)
        r = np.diag(var_new + spread)
        before, _ = self.at(t_new)
        self.last_reinit = (float(mean[0] - before[0]), float(mean[1] - before[1]))
        self.reinits += 1
        self.run = []
        if not self._insert(t_new, "init", mean, r):  # the history moved past it: start over
            self.hist, self._times = [], []
            self.usbl(t_new, float(mean[0]), float(mean[1]), math.sqrt(float(r.max())))
            return
        self._anchor = (self.hist[-1].dist, self.hist[-1].unseen)

    # ---- output -------------------------------------------------------------------------

    def predict(self, now: float) -> tuple[float, float, float, float, float, float]:
        """(n, e, v_n, v_e, σ_n, σ_e) at ``now`` [s] from the newest snapshot, constant velocity;
        the filter is not changed."""
        s = self.hist[-1]
        h = max(now - s.t, 0.0)
        x, p = s.x, s.p
        extra = self.q * h**3 / 3.0
        var_n = p[0, 0] + 2.0 * h * p[0, 2] + h * h * p[2, 2] + extra
        var_e = p[1, 1] + 2.0 * h * p[1, 3] + h * h * p[3, 3] + extra
        return (
            float(x[0] + h * x[2]),
            float(x[1] + h * x[3]),
            float(x[2]),
            float(x[3]),
            math.sqrt(max(float(var_n), 0.0)),
            math.sqrt(max(float(var_e), 0.0)),
        )

    def rejoining(self, now: float) -> bool:
        """Whether the DVL's velocity is still entering after a loss at ``now`` [s] (within
        ``rejoin_s`` of its spell's first report; the module text's rejoin)."""
        if not self.hist or self.rejoin_s <= 0.0:
            return False
        s = self.hist[-1]
        return s.lock and math.isfinite(s.t_join) and now - s.t_join < self.rejoin_s

    def recovering(self, now: float) -> bool:
        """Whether x1, x2 are still recovering from a loss of bottom lock at ``now`` [s]: the
        DVL's velocity rejoining (``rejoining``), or the position σ not yet back within
        ``RECOVERED_SIGMA_RATIO`` of its value when the lock was lost (the fixes still pull
        the position by more than they did before the loss)."""
        if self.rejoining(now):
            return True
        if self.sigma_at_loss is None or not (self.hist and self.hist[-1].lock):
            return False
        if self._sigma_pos() <= self.RECOVERED_SIGMA_RATIO * self.sigma_at_loss:
            self.sigma_at_loss = None
            return False
        return True

    def _sigma_pos(self) -> float:
        """The larger axis' position σ [m] at the newest snapshot."""
        p = self.hist[-1].p
        return math.sqrt(max(float(p[0, 0]), float(p[1, 1]), 0.0))

    def velocity_sigma(self, axis: int) -> float:
        """σ of the velocity [m/s] of ``axis`` (0 north, 1 east) at the newest snapshot."""
        if not self.hist:
            return math.inf
        return math.sqrt(max(float(self.hist[-1].p[2 + axis, 2 + axis]), 0.0))


class AxisView:
    """One horizontal axis of a :class:`HorizontalFilter`, as the daemon reads a DOF's filter
    (``sigma``, ``restarts``, ``initialized``, gate counts; never suspect: a refused run ends in
    a re-initialisation, not in doubt)."""

    suspect = False
    suspect_reason = ""

    def __init__(self, filt: HorizontalFilter, axis: int) -> None:
        self.filt = filt
        self.axis = axis

    @property
    def initialized(self) -> bool:
        return self.filt.initialized

    @property
    def restarts(self) -> int:
        return self.filt.reinits

    @property
    def rejected(self) -> int:
        return self.filt.rejected

    @property
    def accepted(self) -> int:
        return self.filt.accepted

    @property
    def t(self) -> float:
        return self.filt.t

    @property
    def relocation(self) -> tuple[float, float]:
        return (0.0, self.filt.last_reinit[self.axis])

    @property
    def sigma(self) -> tuple[float, float]:
        """σ of (position [m], velocity [m/s]) at the newest measurement (inf before a fix)."""
        f = self.filt
        if not f.hist:
            return math.inf, math.inf
        p = f.hist[-1].p
        return math.sqrt(max(float(p[self.axis, self.axis]), 0.0)), f.velocity_sigma(self.axis)
