"""Per-DOF velocity estimate: a Kalman filter on position fixes with outlier gating.

Model (one DOF): position p, velocity v and acceleration a driven by white jerk of spectral
density q (a constant-acceleration model): ``ṗ = v, v̇ = a, ȧ = w``. Over a step ``dt``

    F = [[1, dt, dt²/2], [0, 1, dt], [0, 0, 1]],
    Q = q·[[dt⁵/20, dt⁴/8, dt³/6], [dt⁴/8, dt³/3, dt²/2], [dt³/6, dt²/2, dt]],

and a fix measures p with variance ``r = σ²``. The acceleration state is what lets the filter
follow the paper's sinusoidal trajectories (Table VI) without the lag a constant-velocity model
has, while still averaging the fix noise of Table V; on simulated data at Table V precisions and
rates it is several times better than finite differences of the fixes (tests/estimation).

Fixes come at their own, irregular times (10 Hz SHARPS, 8 Hz depth, 20 Hz heading) and are
processed at their time stamps; ``predict(t)`` extrapolates to the control tick without changing
the filter.

Gating: a fix ``z`` at ``t`` is an outlier (acoustic multipath, a bad depth line that passed the
parser) only when both the statistics and the physics refuse it:

* statistics: the innovation is beyond ``gate_sigma`` standard deviations, ``y² > g² S``;
* physics: no motion the vehicle can make joins it to the last two accepted fixes (z₁ at t₁,
  z₂ at t₂). Any path with |p̈| ≤ a_max (``motion.py``: from the thrust limits and the model)
  differs from the straight line through (t₁, p₁), (t₂, p₂) at t by at most the interpolation
  remainder ``½ a_max (t − t₁)(t − t₂)``, and the line through the fixes is off the one through
  the true positions by the fix noise carried to t, ``σ √(1 + λ₁² + λ₂²)`` with the Lagrange
  weights λ. A fix is stamped when the daemon reads it, up to a jitter δt after it was taken,
  which at the top speed v_max moves it by ``e = v_max δt`` (``stamp_error``) on each fix. So
  ``z`` is physically possible when
  ``|z − L(t)| ≤ ½ a_max (t − t₁)(t − t₂) + g σ √(1 + λ₁² + λ₂²) + e (1 + |λ₁| + |λ₂|)``.

The physical test does not use the filter's own state, so a manoeuvre the vehicle can make
(full thrust reversed, a jerk the filter's model calls impossible) is never refused however far
the filter lags it; an acoustic outlier of decimetres still is. The prediction up to a refused
fix's time is kept, so the covariance, and with it the gate, widens while fixes are refused.

Runs of refused fixes (with ``accel_max``): once a fix has been refused, the one-step test
above was violated (a step in the fixes that no motion makes in one interval, ~8 cm for the
SHARPS), so the sensor is in doubt, and the loose two-fix bound, whose noise term grows with the
extrapolation, no longer decides. ``max_rejects`` refused fixes in a row make the filter
**suspect** (``suspect_reason`` says how far off the run is). A later fix is adopted only when

* it agrees with the trusted track (the statistical gate on the filter's prediction, which has
  run on from the last accepted fix): the sensor is back, the fix is taken as usual; or
* the filter is suspect (a shorter run is never adopted, whatever it looks like: it is refused
  or ends on the track), the newest three fixes of the run (this one included) describe one
  motion (the newest within the physical gate of the line through the two before it) **and**
  it is in the set the vehicle can reach from the trusted state: the filter's position p̂ and
  velocity v̂ at the last accepted fix, g standard deviations of their uncertainty, any
  acceleration up to a_max,
  ``|z − (p̂ + v̂ Δt)| ≤ ½ a_max Δt² + g √(σ_p² + 2Δt σ_pv + Δt² σ_v² + σ²)``. The set grows
  with the time Δt since the last accepted fix, so a true relocation of J is adopted after
  about ``√(2J / a_max)`` (0.9 s for 0.8 m at the JHUROV's 1.88 m/s²) and never before the
  filter is suspect. The filter restarts from those three fixes (``restarts``,
  ``relocation``): the vehicle really is there.

Scattered outliers never describe one motion and are never adopted. Without ``accel_max``
nothing is proven unreachable: after ``max_rejects`` statistical outliers in a row the filter
restarts at the fix. Refusals, suspect episodes and restarts are counted; freshness
(``freshness.py``) is another rule: a suspect sensor is live, its belief is what is in doubt.
"""

from __future__ import annotations

import math


class KalmanVelocity:
    """Constant-acceleration Kalman filter of one DOF.

    Args:
        jerk_psd: q, jerk noise spectral density [m²/s⁵ | rad²/s⁵].
        meas_sigma: σ of a position fix [m | rad].
        gate_sigma: innovation gate [standard deviations].
        max_rejects: refused fixes in a row that make the filter suspect (without
            ``accel_max``: that restart it at the fix).
        v0_sigma: σ of the velocity at (re)start [m/s | rad/s].
        a0_sigma: σ of the acceleration at (re)start [m/s² | rad/s²].
        accel_max: the largest acceleration the vehicle can have in this coordinate
            [m/s² | rad/s²] (``motion.py``); None: statistical gate only.
        unit: the unit of a fix, for ``suspect_reason`` (``"m"``, ``"rad"``).
        stamp_error: how far [m | rad] the vehicle can move in the time by which a fix's time
            stamp may be off (top speed × stamp jitter); added to the physical tests.
    """

    def __init__(
        self,
        jerk_psd: float,
        meas_sigma: float,
        *,
        gate_sigma: float = 5.0,
        max_rejects: int = 5,
        v0_sigma: float = 0.5,
        a0_sigma: float = 0.5,
        accel_max: float | None = None,
        unit: str = "",
        stamp_error: float = 0.0,
    ) -> None:
        self.unit = unit
        self.stamp_error = float(stamp_error)
        self.q = float(jerk_psd)
        self.r = float(meas_sigma) ** 2
        self.gate2 = float(gate_sigma) ** 2
        self.max_rejects = int(max_rejects)
        self.v0_var = float(v0_sigma) ** 2
        self.a0_var = float(a0_sigma) ** 2
        self.accel_max = None if accel_max is None else float(accel_max)
        self._noise2 = self.gate2 * self.r
        self.initialized = False
        self._fixes: list[tuple[float, float]] = []  # the last two accepted (t, z), oldest first
        self.t = 0.0
        self.p = self.v = self.a = 0.0
        # covariance, upper triangle: p00 p01 p02 / p11 p12 / p22
        self._c = [0.0] * 6
        self.accepted = 0
        self.rejected = 0
        self.restarts = 0
        self._run = 0  # consecutive rejections
        # The refused run: its two newest fixes (with a third, they define a motion).
        self._refused: list[tuple[float, float]] = []
        self._run_t0 = math.nan  # time of the run's first fix [s]
        self._trusted = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # the state at the last accepted fix
        self.suspect = False
        self.suspect_reason = ""
        self.suspect_since = math.nan  # time of the run's first fix [s]
        self.episodes = 0  # times the filter became suspect
        self.relocation = (0.0, 0.0)  # the last restart from a run: (Δt, jump) [s, m | rad]

    def reset(self, t: float, z: float) -> None:
        """Restart at position ``z`` at time ``t`` with zero velocity and acceleration."""
        self.initialized = True
        self.t, self.p, self.v, self.a = t, z, 0.0, 0.0
        self._fixes = [(t, z)]
        self._c = [self.r, 0.0, 0.0, self.v0_var, 0.0, self.a0_var]
        self._trusted = (t, z, 0.0, self.r, 0.0, self.v0_var)  # (t, p, v, σp², σpv, σv²)
        self._run = 0
        self._refused = []
        self.suspect = False
        self.suspect_reason = ""

    def _predict_to(self, t: float) -> None:
        h = t - self.t
        if h <= 0.0:
            return
        h2 = 0.5 * h * h
        p00, p01, p02, p11, p12, p22 = self._c
        a00 = p00 + h * p01 + h2 * p02
        a01 = p01 + h * p11 + h2 * p12
        a02 = p02 + h * p12 + h2 * p22
        a11 = p11 + h * p12
        a12 = p12 + h * p22
        q = self.q
        h3 = h * h * h
        self._c = [
            a00 + h * a01 + h2 * a02 + q * h3 * h * h / 20.0,
            a01 + h * a02 + q * h3 * h / 8.0,
            a02 + q * h3 / 6.0,
            a11 + h * a12 + q * h3 / 3.0,
            a12 + q * h * h / 2.0,
            p22 + q * h,
        ]
        self.p += h * self.v + h2 * self.a
        self.v += h * self.a
        self.t = t

    def update(self, t: float, z: float) -> bool:
        """Process a fix ``z`` [m | rad] taken at ``t`` [s]; False when it was refused.

        Fixes older than the filter's time are refused (out of order); non-finite ones too.
        """
        if not math.isfinite(z) or not math.isfinite(t):
            self.rejected += 1
            return False
        if not self.initialized:
            self.reset(t, z)
            self.accepted += 1
            return True
        if t < self.t:
            self.rejected += 1
            return False
        self._predict_to(t)
        y = z - self.p
        consistent = y * y <= self.gate2 * (self._c[0] + self.r)
        if self._run == 0:  # the usual case: no refused run under way
            if consistent or self.reachable(t, z):
                self._correct(t, z)
                return True
            return self._refuse(t, z, y)
        if consistent:  # back on the trusted track
            self._clear()
            self._correct(t, z)
            return True
        run = [*self._refused[-2:], (t, z)]
        if (
            self.suspect
            and len(run) == 3
            and _reachable(run[0], run[1], t, z, self.accel_max, self._noise2, self.stamp_error)
            and self.reachable_from_trusted(t, z)
        ):  # one motion the vehicle can make, and it can be there by now: adopt it
            self._relocate(run)
            return True
        return self._refuse(t, z, y)

    def update_or_restart(self, t: float, z: float, restart: bool) -> bool:
        """``update(t, z)``, or with ``restart`` (the fix follows a stale spell of its sensor:
        the track across the spell is no track) a restart at the fix, counted as accepted.
        A fix that cannot restart the filter (not finite, older than it, none yet) is updated."""
        if restart and math.isfinite(z) and self.initialized and t >= self.t:
            self.reset(t, z)
            self.accepted += 1
            return True
        return self.update(t, z)

    def _refuse(self, t: float, z: float, y: float) -> bool:
        """Count a refused fix in the run; the run may make the filter suspect."""
        self.rejected += 1
        self._run += 1
        if self._run == 1:
            self._run_t0 = t
        self._refused = [*self._refused[-1:], (t, z)]
        if self._run >= self.max_rejects and not self.suspect:
            if self.accel_max is None:  # nothing proven unreachable: take the fix
                self.restarts += 1
                self.reset(t, z)
                return False
            self.suspect = True
            self.suspect_since = self._run_t0
            self.episodes += 1
            self.suspect_reason = (
                f"{self._run} fixes in a row unreachable, {y:+.3g} {self.unit} off the track"
            ).replace("  ", " ")
        return False

    def _relocate(self, run: list[tuple[float, float]]) -> None:
        """Restart the filter from the fixes of ``run``: the vehicle really is there."""
        t0, p0, v0 = self._trusted[:3]
        t, z = run[-1]
        self.relocation = (t - t0, z - (p0 + v0 * (t - t0)))
        self.restarts += 1
        self.reset(*run[0])
        for tk, zk in run[1:]:
            self._predict_to(tk)
            self._correct(tk, zk)

    def _clear(self) -> None:
        self._run = 0
        self._refused = []
        self.suspect = False
        self.suspect_reason = ""

    def _correct(self, t: float, z: float) -> None:
        """The measurement update with fix ``z`` at the filter's time ``t``."""
        self._run = 0
        self._refused = []
        self._fixes = [*self._fixes[-1:], (t, z)]
        p00, p01, p02, p11, p12, p22 = self._c
        s = p00 + self.r
        y = z - self.p
        k0, k1, k2 = p00 / s, p01 / s, p02 / s
        self.p += k0 * y
        self.v += k1 * y
        self.a += k2 * y
        self._c = [
            p00 - k0 * p00,
            p01 - k0 * p01,
            p02 - k0 * p02,
            p11 - k1 * p01,
            p12 - k1 * p02,
            p22 - k2 * p02,
        ]
        self.accepted += 1
        c = self._c
        self._trusted = (t, self.p, self.v, c[0], c[1], c[3])

    def reachable_from_trusted(self, t: float, z: float) -> bool:
        """The fix ``z`` at ``t`` is in the set the vehicle can reach from the filter's state at
        the last accepted fix (position, velocity and their covariance) with any acceleration
        up to ``accel_max`` (the relocation test of the module text)."""
        if self.accel_max is None:
            return False
        t0, p0, v0, c00, c01, c11 = self._trusted
        h = t - t0
        var = c00 + 2.0 * h * c01 + h * h * c11 + self.r
        return (
            abs(z - (p0 + v0 * h))
            <= 0.5 * self.accel_max * h * h
            + math.sqrt(self.gate2 * max(var, 0.0))
            + self.stamp_error
        )

    def reachable(self, t: float, z: float) -> bool:
        """The fix ``z`` at ``t`` is reachable from the last two accepted fixes with an
        acceleration of at most ``accel_max`` (the physical gate of the module text)."""
        if self.accel_max is None or len(self._fixes) < 2:
            return False
        return _reachable(
            self._fixes[0], self._fixes[1], t, z, self.accel_max, self._noise2, self.stamp_error
        )

    def predict(self, t: float) -> tuple[float, float]:
        """(position, velocity) extrapolated to ``t`` [s]; the filter is not changed."""
        h = t - self.t
        return self.p + h * self.v + 0.5 * h * h * self.a, self.v + h * self.a

    @property
    def covariance(self) -> list[list[float]]:
        """The 3 × 3 covariance of (p, v, a) at the filter's time."""
        p00, p01, p02, p11, p12, p22 = self._c
        return [[p00, p01, p02], [p01, p11, p12], [p02, p12, p22]]

    @property
    def sigma(self) -> tuple[float, float]:
        """Standard deviations of (position, velocity) at the filter's time."""
        return math.sqrt(max(self._c[0], 0.0)), math.sqrt(max(self._c[3], 0.0))


def _reachable(
    f1: tuple[float, float],
    f2: tuple[float, float],
    t: float,
    z: float,
    accel_max: float | None,
    noise2: float,
    stamp_error: float = 0.0,
) -> bool:
    """``z`` at ``t`` is within the physical gate of the line through fixes ``f1``, ``f2``
    (module text: interpolation remainder at ``accel_max`` plus the fixes' noise, ``noise2``
    = g² σ²)."""
    if accel_max is None:
        return False
    (t1, z1), (t2, z2) = f1, f2
    span = t2 - t1
    if not span > 0.0:
        return False
    l1 = (t2 - t) / span  # Lagrange weights of the line through the fixes, at t
    l2 = (t - t1) / span
    line = l1 * z1 + l2 * z2
    bound = 0.5 * accel_max * (t - t1) * (t - t2)
    noise = math.sqrt(noise2 * (1.0 + l1 * l1 + l2 * l2))
    late = stamp_error * (1.0 + abs(l1) + abs(l2))  # each fix's time stamp off, at full speed
    return abs(z - line) <= bound + noise + late
