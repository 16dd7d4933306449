"""Per-DOF velocity estimate: a Kalman filter on position fixes with outlier gating.

Model (one DOF): position p and velocity v with white acceleration noise of spectral density q,
``ṗ = v, v̇ = w``. Over a step ``dt`` this is ``F = [[1, dt], [0, 1]]`` with process covariance
``Q = q·[[dt³/3, dt²/2], [dt²/2, dt]]``; a fix measures p with variance ``r = σ²``. Fixes come at
their own, irregular times (10 Hz SHARPS, 8 Hz depth, 20 Hz heading) and are processed at their
time stamps; ``predict(t)`` extrapolates to the control tick without changing the filter.

Gating: a fix whose innovation exceeds ``gate_sigma`` standard deviations of the innovation is
refused (acoustic multipath, a bad depth line that passed the parser). The prediction up to that
time is kept, so the covariance, and with it the gate, widens while fixes are refused; after
``max_rejects`` outliers in a row the filter restarts at the fix (the vehicle really is there).
Plain floats: a tick costs microseconds, not the tens a small numpy array would.
"""

from __future__ import annotations

import math


class KalmanVelocity:
    """Constant-velocity Kalman filter of one DOF.

    Args:
        accel_psd: q, acceleration noise spectral density [m²/s³ | rad²/s³].
        meas_sigma: σ of a position fix [m | rad].
        gate_sigma: innovation gate [standard deviations].
        max_rejects: consecutive outliers that restart the filter.
        v0_sigma: σ of the velocity at (re)start [m/s | rad/s].
    """

    def __init__(
        self,
        accel_psd: float,
        meas_sigma: float,
        *,
        gate_sigma: float = 5.0,
        max_rejects: int = 5,
        v0_sigma: float = 0.5,
    ) -> None:
        self.q = float(accel_psd)
        self.r = float(meas_sigma) ** 2
        self.gate2 = float(gate_sigma) ** 2
        self.max_rejects = int(max_rejects)
        self.v0_var = float(v0_sigma) ** 2
        self.initialized = False
        self.t = 0.0
        self.p = 0.0
        self.v = 0.0
        self._pp = self._pv = self._vv = 0.0
        self.accepted = 0
        self.rejected = 0
        self.restarts = 0
        self._run = 0  # consecutive rejections

    def reset(self, t: float, z: float) -> None:
        """Restart at position ``z`` at time ``t`` with zero velocity."""
        self.initialized = True
        self.t, self.p, self.v = t, z, 0.0
        self._pp, self._pv, self._vv = self.r, 0.0, self.v0_var
        self._run = 0

    def _predict_to(self, t: float) -> None:
        dt = t - self.t
        if dt <= 0.0:
            return
        q = self.q
        pp, pv, vv = self._pp, self._pv, self._vv
        self._pp = pp + 2.0 * dt * pv + dt * dt * vv + q * dt**3 / 3.0
        self._pv = pv + dt * vv + q * dt * dt / 2.0
        self._vv = vv + q * dt
        self.p += dt * self.v
        self.t = t

    def update(self, t: float, z: float) -> bool:
        """Process a fix ``z`` [m | rad] taken at ``t`` [s]; False when it was gated out.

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
        s = self._pp + self.r
        if y * y > self.gate2 * s:
            self.rejected += 1
            self._run += 1
            if self._run >= self.max_rejects:
                self.restarts += 1
                self.reset(t, z)
            return False
        self._run = 0
        kp, kv = self._pp / s, self._pv / s
        self.p += kp * y
        self.v += kv * y
        pp, pv, vv = self._pp, self._pv, self._vv
        self._pp = pp - kp * pp
        self._pv = pv - kp * pv
        self._vv = vv - kv * pv
        self.accepted += 1
        return True

    def predict(self, t: float) -> tuple[float, float]:
        """(position, velocity) extrapolated to ``t`` [s]; the filter is not changed."""
        dt = t - self.t
        return self.p + self.v * dt, self.v

    @property
    def sigma(self) -> tuple[float, float]:
        """Standard deviations of (position, velocity) at the filter's time."""
        return math.sqrt(max(self._pp, 0.0)), math.sqrt(max(self._vv, 0.0))
