"""State estimation settings (paper §IV-A): the sensor suite, depth filter, gyro-drift reset,
velocity filters, and the DVL/USBL suite's horizontal filter."""

from __future__ import annotations

import math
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


class DvlUsblConfig(StrictModel):
    """The ``dvl_usbl`` suite's horizontal filter (``rovd/estimation/horizontal.py``) and heading.

    Every default is argued from the device documents (HARDWARE_PROTOCOLS.md §9) or the vehicle:

    * ``dvl_mount_yaw`` [rad]: the DVL's x axis from the body's forward axis, positive clockwise
      seen from above (NED). 0: the A50's mounting mark forward, as the usual BlueROV2 mount
      places it; a unit turned 45° sets 0.785.
    * ``dvl_offset_m`` [m]: where the DVL is in the body frame (x forward, y starboard) from the
      point whose position x1, x2 are: a turning vehicle moves the DVL by ``ω × r`` (0.3 m at
      0.5 rad/s is 0.15 m/s), which is taken off its velocity with the AHRS yaw rate. (0, 0):
      the reference point is the DVL's.
    * ``dvl_sigma_floor`` [m/s]: the smallest σ taken for a DVL velocity component, whatever the
      reported covariance says: the A50's ±1.01 % long-term accuracy at up to 1 m/s and its
      short-term noise are about 1 cm/s; the reported covariance is often far smaller, and a
      filter believing it would refuse good USBL fixes.
    * ``dvl_latency_s`` [s]: the age of a velocity report when its frame has no time of validity.
      0: the A50 sends a report within milliseconds of its ping.
    * ``heading_sigma`` [rad]: the heading's error as it rotates the DVL's velocity into the world
      (added to the velocity noise, ``σ_ψ |v|`` across the track). 0.035 (2°): the VN-100's
      magnetic heading accuracy.
    * ``usbl_sigma_m`` [m] and ``usbl_sigma_fraction`` [1]: σ of a USBL fix per horizontal axis,
      ``usbl_sigma_m + usbl_sigma_fraction · slant range``; 0.1 m + 1 %: the class of the Water
      Linked Underwater GPS and of the bench's emulator. ``usbl_origin_ned`` [m]: where the USBL's
      transducer is in the local frame, for the slant range (the vehicle's depth from x3).
    * ``usbl_latency_s`` [s]: the age of a fix without a time (GGA with an empty time field):
      0.5 s, mid of the 0.3-0.8 s an acoustic round trip and the topside's processing take.
    * ``history_s`` [s]: how far back the filter keeps its states to correct a fix at its time of
      validity; 3 s: above the largest latency (0.8 s) and an age of up to two fixes. A fix older
      than this is refused (``too old``). Must exceed ``usbl_latency_s``.
    * ``gate_sigma`` [σ]: a USBL fix whose innovation is beyond this many standard deviations
      (Mahalanobis, both axes) is refused, unless it is within the physical bound (below); 5:
      today's Kalman gates' multiple.
    * ``dr_error_fraction`` [1]: the physical bound of the gate: dead reckoning can be off by at
      most this fraction of the distance it integrated since the last accepted fix (plus, without
      bottom lock, what the vehicle's acceleration bound lets it move unseen); 0.03: the A50's
      1 % scale error plus a 1° heading error (1.7 %), rounded up.
    * ``max_refusals`` [fixes]: refused fixes in a row after which the filter re-initialises on
      the fixes (a WARNING event): the gate cannot lock itself out. 10: 10 s at the USBL's 1 Hz,
      over which dead reckoning at ``dvl_sigma_floor`` drifts by centimetres, less than a fix's
      own σ, while an outlier burst (multipath off a hull, several fixes) passes.
    * ``sigma_bound_m`` [m]: x1 (x2) is invalid while its position σ is above this. 0.5 m: ten
      times the station-keeping target of 5 cm; a USBL-only position at 20 m slant range (σ 0.3 m
      per fix, 1 Hz) stays well below it, a position with neither DVL nor USBL passes it within
      a few seconds.
    * ``accel_psd`` [m²/s³]: spectral density q of the white acceleration of the
      constant-velocity model. 0.01: a vehicle on station changes its speed by ~0.1 m/s² within
      ~1 s (q ≈ a² τ); it sets how fast σ grows without bottom lock.
    * ``dvl_rejoin_s`` [s]: when the DVL's velocity returns after a loss of bottom lock (or a
      gap longer than its ``stale_after_s``), its information enters over this time, not in
      one report (``horizontal.py``'s rejoin: its variance inflated, the gain on the velocity
      growing linearly from 1 % to all over this time), so the velocity the kd term acts on
      glides to the DVL's instead of stepping. 3 s: 15 reports at the A50's slowest usual 5 Hz,
      which spreads the return's correction so its largest single step is ~0.15 of it and
      leaves e^-7 of it after the 3 s; short beside the 10 s a loss lasts. 0: at once.
    * ``declination`` [rad]: added to the AHRS heading (true = magnetic + declination, east
      positive), so that x4 and the dead reckoning are in the USBL's true-north frame; 0: the
      AHRS already reports true heading (or the site's declination is negligible).
    * ``ahrs_heading_sigma`` [rad]: σ of one AHRS heading sample for the x4 filter (its floor:
      ``kalman.x4.meas_sigma`` when larger). 0.0017 (0.1°): the VN-100's heading noise, not its
      (slowly varying) accuracy.
    * ``heading_rate``: ``gyro`` = x4's rate is the AHRS gyro's Euler yaw rate
      ``(q sin φ + r cos φ) / cos θ`` of the latest frame (no lag, ~0.003 rad/s noise),
      ``kalman`` = the x4 filter's differentiated heading.
    """

    dvl_mount_yaw: Annotated[Finite, Field(ge=-math.pi, le=math.pi)] = 0.0
    dvl_offset_m: tuple[Finite, Finite] = (0.0, 0.0)
    dvl_sigma_floor: Positive = 0.01
    dvl_latency_s: NonNegative = 0.0
    heading_sigma: NonNegative = 0.035
    usbl_sigma_m: Positive = 0.1
    usbl_sigma_fraction: NonNegative = 0.01
    usbl_origin_ned: tuple[Finite, Finite, Finite] = (0.0, 0.0, 0.0)
    usbl_latency_s: NonNegative = 0.5
    history_s: Annotated[Positive, Field(le=60.0)] = 3.0
    gate_sigma: Positive = 5.0
    dr_error_fraction: NonNegative = 0.03
    max_refusals: Annotated[int, Field(ge=1)] = 10
    sigma_bound_m: Positive = 0.5
    accel_psd: Positive = 0.01
    dvl_rejoin_s: Annotated[NonNegative, Field(le=60.0)] = 3.0
    declination: Annotated[Finite, Field(ge=-math.pi, le=math.pi)] = 0.0
    ahrs_heading_sigma: Positive = 0.0017
    heading_rate: Literal["gyro", "kalman"] = "gyro"

    @model_validator(mode="after")
    def _history(self) -> DvlUsblConfig:
        if not self.history_s > self.usbl_latency_s:
            raise ValueError("history_s must exceed usbl_latency_s (a fix must fit its history)")
        return self


SUITE_SOURCES: dict[str, dict[str, list[str]]] = {
    "sharps": {
        "x1": ["sharps", "ln200"],  # position, and heading to rotate it into the body frame
        "x2": ["sharps", "ln200"],
        "x3": ["paro"],
        "x4": ["ln200"],
    },
    "dvl_usbl": {
        "x1": ["dvl", "usbl", "ahrs"],  # velocity, fixes, heading to rotate the velocity
        "x2": ["dvl", "usbl", "ahrs"],
        "x3": ["paro"],
        "x4": ["ahrs"],
    },
}
"""Per suite, the sensors each DOF's state comes from (``daemon.depends_on``'s default)."""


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

    ``suite``: the vehicle's navigation sensors: ``sharps`` (the JHUROV: SHARPS long-baseline
    fixes, LN-200 and KVH heading, Paroscientific depth; ``rovd/estimation/estimator.py``) or
    ``dvl_usbl`` (DVL velocity and USBL fixes for x1, x2, the AHRS for x4, the Paroscientific
    depth as in ``sharps``; settings ``[estimation.dvl_usbl]``, ``rovd/estimation/dvl_usbl.py``).
    ``depth_source``, ``heading_source``, ``sharps_latency_s``, ``kvh_heading_sigma`` and
    ``gyro_reset`` are the ``sharps`` suite's (``dvl_usbl`` takes its depth from the paro).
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

    suite: Literal["sharps", "dvl_usbl"] = "sharps"
    depth_source: Literal["paro", "sharps"] = "paro"
    depth_position: Literal["butterworth", "kalman"] = "butterworth"
    heading_source: Literal["ln200", "kvh"] = "ln200"
    sharps_latency_s: NonNegative = 0.0
    stamp_jitter_s: NonNegative = 0.01
    kvh_heading_sigma: Positive = 0.01745  # 1 deg
    depth_filter: DepthFilterConfig = DepthFilterConfig()
    gyro_reset: GyroResetConfig = GyroResetConfig()
    kalman: dict[DofName, KalmanDofConfig] = Field(default_factory=_default_kalman)
    dvl_usbl: DvlUsblConfig = DvlUsblConfig()

    def fix_rate(self, dof: str) -> float:
        """The rate [Hz] of the fixes ``dof``'s filter gets: ``kalman.<dof>.fix_rate_hz``, else
        Table V's for its source: SHARPS 10 Hz (x1, x2, depth from the SHARPS), the depth
        sensor's ``depth_filter.sample_rate_hz`` (8 Hz), LN-200 and KVH 20 Hz (x4); in the
        ``dvl_usbl`` suite the DVL's slowest usual rate, 5 Hz (x1, x2: its velocity enters at
        each report) and the VN-100's default output rate, 40 Hz (x4)."""
        given = self.kalman[dof].fix_rate_hz  # type: ignore[index]
        if given is not None:
            return given
        if self.suite == "dvl_usbl" and dof != "x3":
            return 40.0 if dof == "x4" else 5.0
        if dof == "x3":
            return self.depth_filter.sample_rate_hz if self.depth_source == "paro" else 10.0
        return 20.0 if dof == "x4" else 10.0

    def meas_sigma(self, dof: str) -> float:
        """σ [m | rad] of one fix into ``dof``'s Kalman filter: ``kalman.<dof>.meas_sigma``, with
        the heading source's own noise as its floor for x4 (the KVH's ``kvh_heading_sigma``, the
        AHRS's ``dvl_usbl.ahrs_heading_sigma``)."""
        sigma = self.kalman[dof].meas_sigma  # type: ignore[index]
        if dof == "x4" and self.suite == "dvl_usbl":
            return max(sigma, self.dvl_usbl.ahrs_heading_sigma)
        if dof == "x4" and self.heading_source == "kvh":
            return max(sigma, self.kvh_heading_sigma)
        return sigma

    def sources(self) -> dict[str, list[str]]:
        """The sensors each DOF's state comes from in this suite (``SUITE_SOURCES``)."""
        return {d: list(s) for d, s in SUITE_SOURCES[self.suite].items()}

    @model_validator(mode="after")
    def _all_dofs(self) -> EstimationConfig:
        if self.suite == "dvl_usbl" and self.depth_source != "paro":
            raise ValueError('suite "dvl_usbl" takes its depth from the paro (depth_source)')
        defaults = _default_kalman()
        merged = {d: self.kalman.get(d, defaults[d]) for d in ("x1", "x2", "x3", "x4")}
        object.__setattr__(self, "kalman", merged)
        return self
