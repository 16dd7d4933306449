"""The daemon's loop, failsafes, real-time options and run log."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, model_validator

from rovd.config.base import Finite, NonNegative, Positive, StrictModel
from rovd.config.vehicle import DofName


class RealtimeConfig(StrictModel):
    """Real-time options; each one the OS refuses is reported in status and the daemon goes on.

    sched_fifo_priority: SCHED_FIFO priority 1-99 (none = normal scheduling); mlockall: lock
    current and future pages; gc_freeze: ``gc.freeze()`` after start-up so the start-up heap is
    never scanned again; cpu_affinity: CPUs the daemon may run on (none = all);
    gil_switch_interval_s [s]: how long another thread (the CAN notifier) may hold the GIL
    before the loop's thread gets it (Python's default is 5 ms, a whole 200 Hz period);
    wake_early_s [s]: the loop's timer fires this long before each tick and the loop spins the
    rest of the way, so a wake-up late by less starts the tick on time (costs up to this much
    CPU per tick; 0 = off; below half a period; none = 0.3 ms or a quarter period, whichever is
    less); gc_after_tick: with gc_freeze, the garbage collector runs only in the loop's slack,
    after a tick's setpoints and log row, never inside a tick (the same generations and
    thresholds as Python's own collector).
    """

    sched_fifo_priority: Annotated[int, Field(ge=1, le=99)] | None = None
    mlockall: bool = False
    gc_freeze: bool = True
    cpu_affinity: list[Annotated[int, Field(ge=0)]] | None = None
    gil_switch_interval_s: Annotated[Positive, Field(le=0.1)] = 0.0005
    wake_early_s: Annotated[NonNegative, Field(le=0.005)] | None = None
    gc_after_tick: bool = True

    def wake_early(self, period: float) -> float:
        """``wake_early_s`` [s] for a loop of ``period`` [s] (its default resolved)."""
        if self.wake_early_s is None:
            return min(0.0003, period / 4)
        return self.wake_early_s


class RunLogConfig(StrictModel):
    """Per-tick run log: ``path`` (none = no log), every ``decimation``-th tick, flushed at
    least every ``flush_interval_s`` [s] so a crash loses at most that much; a new part every
    ``rotate_mb`` [MB] (``run.001.csv``, ...). A start sets the previous run aside whole
    (``run-0001.csv``, ...; never truncated) and at most ``keep_parts`` parts are kept over the
    current run and those set aside, the oldest deleted first (``rovd.runtime.logfiles``).

    format: "csv", "mcap" (Foxglove, with events and the config as metadata) or "both"; none
    follows the path's suffix (``.mcap``: MCAP, else CSV). With both, the CSV is ``path`` and
    the MCAP ``path`` with the suffix ``.mcap``.
    """

    path: str | None = None
    format: Literal["csv", "mcap", "both"] | None = None
    decimation: Annotated[int, Field(ge=1)] = 1
    flush_interval_s: Positive = 0.5
    rotate_mb: Positive | None = 64.0
    keep_parts: Annotated[int, Field(ge=2)] = 100

    @model_validator(mode="after")
    def _format_matches_path(self) -> RunLogConfig:
        if self.format == "csv" and self.path is not None and self.path.endswith(".mcap"):
            raise ValueError('path ends in .mcap but format is "csv"; set format = "mcap"')
        return self


Limit4 = tuple[Positive, Positive, Positive, Positive]


Range2 = tuple[Finite, Finite]


class EnvelopeConfig(StrictModel):
    """Where the vehicle may be and how far from where it should be.

    max_position_error [m, m, m, rad] and max_velocity_error [m/s, m/s, m/s, rad/s]: per DOF,
    |reference - state| (body frame, as the controllers see it) while the DOF is enabled,
    the bumpless approach included (it starts at zero error); beyond either: the ``tracking``
    failsafe (``FailsafeConfig``). The defaults are several times the worst error of the
    paper's trajectories (Tables VI, VIII, X, XI) on the bench, the badly tracking but stable
    cases included, and well below what a diverging loop reaches. min_depth / max_depth [m,
    positive down]: the depth band; box [[x1_min, x1_max], [x2_min, x2_max]] [m, world frame]:
    the horizontal area (none: unbounded). A reference that would leave the band or the box is
    refused when it is commanded; a vehicle found outside them with no reference bringing it
    back gets the ``envelope`` failsafe. max_saturated_s [s]: a DOF that gets less force than
    its law asks for this long without a break is not under control (an infeasible trajectory
    or a failed thruster): the ``saturation`` failsafe. thrust_margin: the share of a DOF's
    largest force (each direction) a commanded reference's model force may need (eq. 3, the
    NL feedforward of eq. 13); the rest is the feedback's (none: no thrust check, for an
    experiment that saturates on purpose, like the paper's §V-F).
    """

    max_position_error: Limit4 = (1.0, 1.0, 1.0, 1.0)
    max_velocity_error: Limit4 = (1.0, 1.0, 1.0, 2.0)
    min_depth: Finite | None = None
    max_depth: Finite | None = None
    box: tuple[Range2, Range2] | None = None
    max_saturated_s: Positive | None = 10.0
    thrust_margin: Annotated[Positive, Field(le=1.0)] | None = 0.8

    @model_validator(mode="before")
    @classmethod
    def _box_rows(cls, data: Any) -> Any:
        # TOML has no tuples: the box's rows arrive as arrays (the base turns only the outer one).
        if isinstance(data, dict) and isinstance(data.get("box"), list | tuple):
            box = data["box"]
            data = {**data, "box": tuple(tuple(r) if isinstance(r, list) else r for r in box)}
        return data

    @model_validator(mode="after")
    def _band(self) -> EnvelopeConfig:
        lo, hi = self.min_depth, self.max_depth
        if lo is not None and hi is not None and not lo < hi:
            raise ValueError("min_depth must be below max_depth")
        for axis, (a, b) in zip(("x1", "x2"), self.box or (), strict=False):
            if not a < b:
                raise ValueError(f"box: the {axis} range [{a:g}, {b:g}] must have min < max")
        return self

    def bounds(self, i: int) -> tuple[float, float]:
        """The allowed range of world coordinate ``i`` (0..3: x1, x2, depth, heading) [m]
        (``-inf``/``inf`` where unbounded; the heading always is)."""
        inf = float("inf")
        if i == 2:
            lo, hi = self.min_depth, self.max_depth
            return (-inf if lo is None else lo, inf if hi is None else hi)
        if i in (0, 1) and self.box is not None:
            return self.box[i]
        return (-inf, inf)


SoftAction = Literal["hold", "ascend", "stop"]


class FailsafeConfig(StrictModel):
    """What the vehicle does after each soft fault (``docs/RELIABILITY.md``, "Safe states").

    A hard fault (e-stop, an amplifier or bus fault, a foreign master, a loop overrun, the
    daemon's own arithmetic unsound) always ends at zero current. The soft ones:

    position_lost: a DOF's position sensor (x1, x2) stale or suspect: "hold" (that DOF at zero
    force, the others go on), "ascend" (the same, and depth ascends to ``safe_depth``) or
    "stop" (zero current on every amplifier); heading_lost: the same for x4 (x1 and x2 need
    the heading too, so they go with it); depth_lost: x3's sensor stale or suspect: "ascend"
    (open loop: the model's force of eq. (3) for a velocity profile from the last heave
    velocity known, braked at the move limit, rising at ``ascent_rate`` and at rest again at
    ``safe_depth``, then the force that cancels the net buoyancy), "neutral" (that force at
    once) or "stop"; envelope: the vehicle outside the depth band or the box: "return" (back
    inside, ``return_margin`` from the edge, within the daemon's move limits; the other DOFs
    stop and hold), "ascend" or "stop";
    tracking / saturation: a tracking error beyond the envelope, or saturated too long:
    "hold" (every DOF stops and holds where the vehicle is; a DOF that cannot even hold is
    taken out, x3 to the open-loop ascent), "ascend" or "stop".

    safe_depth [m, positive down]: where an ascent ends (none: ``envelope.min_depth``, else
    the surface, 0 m); ascent_rate [m/s]: its speed; return_margin [m]: how far inside the edge
    a return ends; allow_sinking: the config of a heavy vehicle (x3's model b < 0: it sinks at
    zero thrust) refuses "stop" for a soft fault unless this is set, because zero current
    lets it sink.
    """

    position_lost: SoftAction = "hold"
    heading_lost: SoftAction = "hold"
    depth_lost: Literal["ascend", "neutral", "stop"] = "ascend"
    envelope: Literal["return", "ascend", "stop"] = "return"
    tracking: SoftAction = "hold"
    saturation: SoftAction = "hold"
    safe_depth: Finite | None = None
    ascent_rate: Annotated[Positive, Field(le=1.0)] = 0.1
    return_margin: NonNegative = 0.2
    allow_sinking: bool = False

    def safe_depth_in(self, envelope: EnvelopeConfig) -> float:
        """Where an ascent ends [m]: ``safe_depth``, else the band's top, else the surface."""
        if self.safe_depth is not None:
            return self.safe_depth
        return 0.0 if envelope.min_depth is None else envelope.min_depth

    def stops(self) -> list[str]:
        """The soft classes set to "stop" (zero current on every amplifier)."""
        names = (
            "position_lost",
            "heading_lost",
            "depth_lost",
            "envelope",
            "tracking",
            "saturation",
        )
        return [n for n in names if getattr(self, n) == "stop"]


class ThrustCheckConfig(StrictModel):
    """The online thrust-direction check (``rovd.control.thrust_check``): eq. (3) integrated
    over ``window_s`` [s] says what impulse each DOF received; a thruster whose share of it
    disagrees in sign with its thrust, by a log-likelihood ratio of "reversed" against
    "healthy" above ``llr_alarm`` (12.5: at least 5 standard deviations of the noise) for
    ``hold_s`` [s], is reported and the DOFs its column serves are taken out (zero force) until
    ``reset``; no verdict before the state has been valid for ``warmup_s`` [s] (the velocity
    filters converge after a start or a gap). ``model_error``: relative error allowed in the
    thrust and drag impulses (k_t, thrust lag, Table III's drag). ``velocity_lag_s`` [s]: how
    far the velocity estimate may lag the vehicle (0.07-0.14 s measured against the bench's
    truth on Table VI, more in a fast limit cycle); a force that changed over the window is
    that much less certain. ``sigma_factor``: the estimator's own velocity σ is taken this
    many times (1.1-1.3 times it measured against the bench's truth). The window is long against
    the velocity estimate's correlation time (~0.3 s on SHARPS at 10 Hz) and short against the
    ~0.7 s e-folding time of a DOF whose thrust is reversed under Table VI's gains
    (m s² − kd s − kp = 0 in sway: s = 1.35/s).
    """

    enabled: bool = True
    window_s: Annotated[Positive, Field(le=10.0)] = 1.0
    model_error: Annotated[NonNegative, Field(le=1.0)] = 0.2
    velocity_lag_s: Annotated[NonNegative, Field(le=1.0)] = 0.15
    sigma_factor: Annotated[float, Field(ge=1.0, le=10.0)] = 1.3
    llr_alarm: Annotated[Positive, Field(ge=4.5)] = 12.5
    hold_s: NonNegative = 0.1
    warmup_s: NonNegative = 5.0


class CommissionConfig(StrictModel):
    """``rovd commission``: each thruster in turn gets ``current_a`` [A] on top of what station
    keeping commands, for ``pulse_s`` [s], after ``settle_s`` [s] of holding; its effect is
    judged over the pulse and ``tail_s`` [s] after it (the velocity estimate's lag and the
    window of eq. 3), with ``rovd.control.thrust_check``'s regression.

    The pulse is short against the station-keeping loop, which would otherwise take it back
    through the same thruster: a force f held for T displaces a DOF by f T²/2m, and the PD
    reaction kp x + kd v has grown to f (kp T²/2m + kd T/m) by T, the whole pulse by 1 s in
    sway (m = 425 kg, Table VI's kp = 500, kd = 200); over 0.5 s it has taken back 8 % of the
    impulse. 5 A (half the JHUROV's 10 A limit, 50 N forward) makes that impulse, 25 N s,
    several times the sway velocity noise (m σ_v ≈ 5 N s), and moves the lightest DOF (surge,
    266 kg) 2.3 cm. The tail covers the velocity estimate's lag (~0.1 s). Heave (1603 kg, the
    depth filter's σ_v ≈ 0.014 m/s) is below the noise at this impulse: the vertical
    thrusters come out "unclear", never "ok" by chance. ``min_gain`` / ``max_gain``: the
    range of ĝ (measured / expected) that passes.

    ``command``: the pulse in the thrusters' own command unit, instead of ``current_a``.
    Required when the thrusters have thrust curves (``thrusters.unit.curve``): their command
    is an ESC's throttle in [-1, 1], where 5 "A" would be clipped to full throttle.
    """

    current_a: Annotated[Positive, Field(le=50.0)] = 5.0
    command: Annotated[Positive, Field(le=50.0)] | None = None
    pulse_s: Annotated[Positive, Field(le=10.0)] = 0.5
    settle_s: Annotated[NonNegative, Field(le=60.0)] = 3.0
    tail_s: Annotated[NonNegative, Field(le=10.0)] = 0.3
    min_gain: Annotated[float, Field(ge=0.0, le=1.0)] = 0.5
    max_gain: Annotated[float, Field(ge=1.0, le=10.0)] = 1.6


class DaemonConfig(StrictModel):
    """``rovd run``: failsafe bounds, start-up behaviour, real-time options, run log.

    overrun_limit_s [s]: a tick later than this past its deadline (counting from the first grid
    point it missed) trips the failsafe. 0.25 s: far below the vehicle's time constants (m/k_d =
    1.3 s in surge) and ArduSub's 2 s locked-loop detector, above the 50-100 ms stalls seen on a
    shared VM; a daemon that hangs for good is caught sooner by the amplifiers' own command
    timeout (``thrusters.can.command_timeout``); depends_on: the sensors each DOF's state
    comes from (a DOF whose sensor is stale or suspect gets its ``failsafe`` action; the
    reason names them), per DOF given here, else the estimation suite's
    (``estimation.sources()``: SHARPS and LN-200 for x1, x2 of the JHUROV, DVL, USBL and AHRS
    for those of a ``dvl_usbl`` vehicle);
    enable_on_start: DOFs enabled once every sensor
    they need is fresh (thrusters stay off otherwise until an operator enables them); run_for_s:
    stop after this long (none = until a signal); move_v_max / move_a_max [m/s, m/s^2 | rad/s,
    rad/s^2]: limits of the bumpless approach from the current state to a trajectory's start;
    envelope: tracking-error, depth, area and saturation bounds (``EnvelopeConfig``);
    failsafe: the safe state of each soft fault (``FailsafeConfig``); thrust_check: the online
    thrust-direction check (``ThrustCheckConfig``); commission: ``rovd commission``'s pulses
    (``CommissionConfig``).
    """

    overrun_limit_s: Positive = 0.25
    depends_on: dict[DofName, list[str]] = {}  # a DOF not here: its suite's sensors
    enable_on_start: list[DofName] = []
    start_timeout_s: Positive = 10.0
    run_for_s: Positive | None = None
    move_v_max: tuple[Positive, Positive, Positive, Positive] = (0.2, 0.2, 0.1, 0.3)
    move_a_max: tuple[Positive, Positive, Positive, Positive] = (0.1, 0.1, 0.05, 0.2)
    envelope: EnvelopeConfig = EnvelopeConfig()
    failsafe: FailsafeConfig = FailsafeConfig()
    thrust_check: ThrustCheckConfig = ThrustCheckConfig()
    commission: CommissionConfig = CommissionConfig()
    realtime: RealtimeConfig = RealtimeConfig()
    log: RunLogConfig = RunLogConfig()
