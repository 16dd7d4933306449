"""State estimation settings (paper §IV-A): depth filter, gyro-drift reset, velocity filters."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from rovd.config.base import Finite, NonNegative, Positive, StrictModel
from rovd.config.vehicle import DofName


class DepthFilterConfig(StrictModel):
    """The 2nd-order low-pass Butterworth on raw depth (§IV-A: 1 Hz at the sensor's 8 Hz):
    ``cutoff_hz`` [Hz], ``sample_rate_hz`` [Hz] (the sensor's), ``max_gap_s`` [s] (a longer gap
    restarts the filter at the next sample)."""

    cutoff_hz: Positive = 1.0
    sample_rate_hz: Positive = 8.0
    max_gap_s: Positive = 1.0

    @model_validator(mode="after")
    def _nyquist(self) -> DepthFilterConfig:
        if self.cutoff_hz >= self.sample_rate_hz / 2:
            raise ValueError("cutoff_hz must be below half of sample_rate_hz (Nyquist)")
        return self


class GyroResetConfig(StrictModel):
    """Gyro-drift reset of the LN-200 heading (§IV-A): every ``interval_s`` [s] the offset is
    re-referenced to the mean of (reference − gyro) over the last ``window_s`` [s] and slewed to
    the new value over ``blend_s`` [s]; the reference is the KVH heading, or the fixed
    ``baseline_heading`` [rad] when set. ``min_samples`` reference samples are needed for a
    reset.

    ``drift_rate_max`` [rad/s]: the largest drift rate of the gyro heading; a compass - gyro
    difference beyond what it accumulates since the last accepted reset (plus ``gate_sigma``
    standard deviations of the KVH's ``kvh_heading_sigma``) makes the compass suspect and the
    reset is refused (``estimation/gyro_reset.py``); none: any difference is accepted. Default
    1 deg/min (2.9e-4 rad/s): an LN-200 in specification drifts by at most its bias, 1 deg/h
    (HARDWARE_PROTOCOLS §3), plus the Earth's rate about the vertical, which the integrated
    heading does not remove, 15.04 deg/h x sin(latitude) <= 15.04 deg/h: <= 0.27 deg/min at any
    latitude. The JHUROV's unit is a prototype (Table V, "USNA") with no published figure, for
    which the bench assumes 0.5 deg/min; 1 deg/min covers both with margin and still keeps the
    largest silent correction per 60 s reset, 1 deg/min x 70 s plus noise (~1.7 deg), under
    2 deg."""

    enabled: bool = True
    interval_s: Positive = 60.0
    window_s: Positive = 10.0
    blend_s: Positive = 10.0
    baseline_heading: Finite | None = None
    min_samples: Annotated[int, Field(ge=1)] = 20
    drift_rate_max: Positive | None = 2.9e-4
    gate_sigma: Positive = 5.0


class KalmanDofConfig(StrictModel):
    """Per-DOF velocity filter (constant acceleration, white jerk; ``estimation/velocity.py``):
    ``jerk_psd`` = spectral density q of the jerk noise [m²/s⁵ | rad²/s⁵], ``meas_sigma`` =
    measurement standard deviation [m | rad], ``gate_sigma`` = innovation gate in standard
    deviations (fixes outside are outliers), ``max_rejects`` consecutive outliers before the
    filter restarts at the fix, ``fix_rate_hz`` [Hz] the rate of the fixes it gets (none: Table
    V's for the DOF's source, see ``EstimationConfig.fix_rate``); the gains' stability region
    (``rovd.control.stability``) depends on it: a force shows in the estimate at the next fix."""

    jerk_psd: Positive
    meas_sigma: Positive
    gate_sigma: Positive = 5.0
    max_rejects: Annotated[int, Field(ge=1)] = 5
    fix_rate_hz: Annotated[Positive, Field(le=1000)] | None = None


def _default_kalman() -> dict[str, KalmanDofConfig]:
    # Table V precisions: SHARPS 5 mm, depth 7 mm (before the 1 Hz filter), LN-200 0.01 deg.
    return {
        "x1": KalmanDofConfig(jerk_psd=0.001, meas_sigma=0.005),
        "x2": KalmanDofConfig(jerk_psd=0.001, meas_sigma=0.005),
        "x3": KalmanDofConfig(jerk_psd=0.001, meas_sigma=0.007),
        "x4": KalmanDofConfig(jerk_psd=0.001, meas_sigma=0.000175),
    }


class EstimationConfig(StrictModel):
    """Where each DOF comes from and how it is filtered.

    ``depth_source``: ``paro`` or ``sharps`` (the fix's z); ``depth_position`` (paro only):
    ``butterworth`` = the §IV-A filtered depth with its lag compensated by the velocity
    estimate, ``kalman`` = the velocity filter's position; ``heading_source``:
    ``ln200`` (integrated gyro with drift reset) or ``kvh`` (compass alone); ``sharps_latency_s``
    [s]: age of a SHARPS fix when its first byte arrives (acoustic travel and processing);
    ``stamp_jitter_s`` [s]: how late a fix's time stamp may be (a driver stamps a frame when the
    loop reads it, which a loop keeping time does within one tick: 10 ms at 100 Hz), turned
    into distance at the top speed for the Kalman gate's physical test;
    ``kvh_heading_sigma`` [rad]: σ of the KVH heading (Table V: 1°), the x4 fix noise when the
    KVH is the heading source (``kalman.x4`` holds the LN-200's).
    """

    depth_source: Literal["paro", "sharps"] = "paro"
    depth_position: Literal["butterworth", "kalman"] = "butterworth"
    heading_source: Literal["ln200", "kvh"] = "ln200"
    sharps_latency_s: NonNegative = 0.0
    stamp_jitter_s: NonNegative = 0.01
    kvh_heading_sigma: Positive = 0.01745  # 1 deg
    depth_filter: DepthFilterConfig = DepthFilterConfig()
    gyro_reset: GyroResetConfig = GyroResetConfig()
    kalman: dict[DofName, KalmanDofConfig] = Field(default_factory=_default_kalman)

    def fix_rate(self, dof: str) -> float:
        """The rate [Hz] of the fixes ``dof``'s filter gets: ``kalman.<dof>.fix_rate_hz``, else
        Table V's for its source: SHARPS 10 Hz (x1, x2, depth from the SHARPS), the depth
        sensor's ``depth_filter.sample_rate_hz`` (8 Hz), LN-200 and KVH 20 Hz (x4)."""
        given = self.kalman[dof].fix_rate_hz  # type: ignore[index]
        if given is not None:
            return given
        if dof == "x3":
            return self.depth_filter.sample_rate_hz if self.depth_source == "paro" else 10.0
        return 20.0 if dof == "x4" else 10.0

    @model_validator(mode="after")
    def _all_dofs(self) -> EstimationConfig:
        defaults = _default_kalman()
        merged = {d: self.kalman.get(d, defaults[d]) for d in ("x1", "x2", "x3", "x4")}
        object.__setattr__(self, "kalman", merged)
        return self
