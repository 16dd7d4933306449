"""Second-order low-pass Butterworth by bilinear transform, and the depth filter (paper §IV-A).

"The raw depth sensor values were filtered using a second-order 1-Hz low-pass Butterworth
filter" at the Paroscientific's 8 Hz. The analogue prototype ``H(s) = ωc² / (s² + √2 ωc s + ωc²)``
is mapped with the bilinear transform ``s = 2 fs (z − 1)/(z + 1)``, with ωc pre-warped to
``2 fs tan(π fc / fs)`` so that the digital filter has its −3 dB point exactly at fc. With
``K = tan(π fc / fs)`` and ``n = 1 + √2 K + K²``:

    b = K²/n · [1, 2, 1],   a = [1, 2 (K² − 1)/n, (1 − √2 K + K²)/n]

which is what ``scipy.signal.butter(2, fc, fs=fs)`` returns. The filter runs in transposed
direct form II, with its two state values kept per filter object.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rovd.estimation.velocity import KalmanVelocity


def butter2_lowpass(
    cutoff_hz: float, sample_rate_hz: float
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Coefficients ``(b, a)`` of the 2nd-order low-pass Butterworth, ``a[0] = 1``.

    Raises:
        ValueError: cutoff not in (0, sample_rate_hz / 2).
    """
    if not 0.0 < cutoff_hz < sample_rate_hz / 2.0:
        raise ValueError(
            f"cutoff {cutoff_hz} Hz must lie in (0, {sample_rate_hz / 2} Hz) (Nyquist)"
        )
    k = math.tan(math.pi * cutoff_hz / sample_rate_hz)
    r2 = math.sqrt(2.0)
    n = 1.0 + r2 * k + k * k
    b0 = k * k / n
    return (b0, 2.0 * b0, b0), (1.0, 2.0 * (k * k - 1.0) / n, (1.0 - r2 * k + k * k) / n)


class Butterworth2:
    """A 2nd-order low-pass Butterworth with its own state (transposed direct form II).

    ``step(x)`` takes one sample at the design rate and returns the filtered one;
    ``reset(x0)`` puts the filter at rest on a constant input ``x0`` (no start-up transient).
    """

    def __init__(self, cutoff_hz: float, sample_rate_hz: float) -> None:
        self.cutoff_hz = float(cutoff_hz)
        self.sample_rate_hz = float(sample_rate_hz)
        self.b, self.a = butter2_lowpass(cutoff_hz, sample_rate_hz)
        self._z1 = 0.0
        self._z2 = 0.0

    def reset(self, x0: float = 0.0) -> None:
        """Steady state for a constant input ``x0`` (output ``x0``); ``0`` is the zero state."""
        _, b1, b2 = self.b
        _, a1, a2 = self.a
        self._z2 = (b2 - a2) * x0
        self._z1 = (b1 - a1) * x0 + self._z2

    def step(self, x: float) -> float:
        """Filter one sample."""
        b0, b1, b2 = self.b
        _, a1, a2 = self.a
        y = b0 * x + self._z1
        self._z1 = b1 * x - a1 * y + self._z2
        self._z2 = b2 * x - a2 * y
        return y

    @property
    def group_delay_samples(self) -> float:
        """Group delay at DC [samples]: ``Σ k b_k / Σ b_k − Σ k a_k / Σ a_k``."""
        b, a = self.b, self.a
        return (b[1] + 2 * b[2]) / sum(b) - (a[1] + 2 * a[2]) / sum(a)

    @property
    def group_delay_s(self) -> float:
        """Group delay at DC [s]: how far a slowly varying input lags at the output."""
        return self.group_delay_samples / self.sample_rate_hz

    def noise_gain(self, n: int = 400) -> float:
        """``Σ h[k]²`` over the impulse response: output variance per unit white input variance."""
        f = Butterworth2(self.cutoff_hz, self.sample_rate_hz)
        total, x = 0.0, 1.0
        for _ in range(n):
            y = f.step(x)
            total += y * y
            x = 0.0
        return total


class DepthFilter:
    """The §IV-A depth filter: Butterworth2 on raw depth at the sensor's rate.

    ``update(t, depth)`` filters one raw sample [m] taken at ``t`` [s] and returns the filtered
    depth [m]. The first sample, and the first after a gap longer than ``max_gap_s``, restart the
    filter at rest on that sample, so a restart never hands out a transient from zero. The
    output lags a slowly varying depth by ``lag_s`` (the DC group delay, ≈ 0.22 s at 1 Hz/8 Hz);
    the estimator uses it to time-stamp the filtered value.
    """

    def __init__(
        self, cutoff_hz: float = 1.0, sample_rate_hz: float = 8.0, max_gap_s: float = 1.0
    ) -> None:
        self.filter = Butterworth2(cutoff_hz, sample_rate_hz)
        self.max_gap_s = float(max_gap_s)
        self.lag_s = self.filter.group_delay_s
        self.value: float | None = None
        self.t: float | None = None

    def update(self, t: float, depth: float) -> float:
        if self.t is None or not t - self.t <= self.max_gap_s:
            self.filter.reset(depth)
        self.t = t
        self.value = self.filter.step(depth)
        return self.value

    def advanced(self, now: float, velocity: float) -> float | None:
        """The filtered depth carried from its sample's time over its lag to ``now`` with the
        velocity estimate ``velocity`` [m/s], ``value + velocity · (lag_s + now − t)``: the
        position of ``depth_position = "butterworth"`` (None before the first sample)."""
        if self.value is None or self.t is None:
            return None
        return self.value + velocity * (self.lag_s + (now - self.t))

    def take(self, kf: KalmanVelocity, t: float, depth: float, restart: bool = False) -> bool:
        """A raw depth sample [m] at ``t`` [s]: into the velocity filter ``kf`` first (its gate
        keeps an outlier out of both), then, accepted, into this filter. False: refused or not
        finite."""
        if not math.isfinite(depth):
            return False
        if kf.update_or_restart(t, depth, restart):
            self.update(t, depth)
            return True
        return False
