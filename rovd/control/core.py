"""One tick of the control loop, without I/O: state -> reference -> controllers -> allocation.

``ControlCore`` composes the loop's parts for one vehicle (four DOFs) and runs the tick of §III
through them; the asyncio daemon (``rovd.runtime.daemon``) feeds it the estimator's state and
the amplifiers' health and sends what it returns. The same object runs against the bench in
real time or lock-step. Its parts, each readable on its own:

- ``core.commands`` (``rovd.control.commands``): what the operator has set per DOF: enables,
  references, the tracking controller (laws, gains, estimates Ψ̂) and the gain ramps;
- ``core.supervisor`` (``rovd.control.supervisor``): the mode and the failsafes (their order
  and classes are in that module's docstring); the safe states it flies are
  ``core.supervisor.actions`` (``rovd.control.safe_actions``);
- ``core.saturation`` (``rovd.control.saturation``): adaptation held after saturation, and the
  clock of the saturation failsafe;
- ``core.identification`` (``rovd.control.identification``): identification mode and the trial
  under way;
- ``core.forces`` (``rovd.control.forces``): the allocation stage and its failsafes.

Adaptation is projected onto the estimates' physical ranges (``RovdConfig.psi_bounds``) and
frozen in a DOF that is disabled, invalid, saturated on this tick (the allocation runs first; a
saturated tick's update is taken back) or saturated less than ``adapt_hold_s`` ago, and
everywhere in a safe state.

The operator's changes (``enable``, ``set_law``, ``set_gains`` with its ramp,
``set_trajectory``, ``hold_station``, ``set_psi``, the identification trials) are this class's
public API, each validated and all or nothing, made between two steps; ``checkpoint`` and
``restore`` undo a command that fails half-way. The tick is ``step``, or its three stages
``step_references``, ``step_control`` and ``step_allocation`` called in turn (the daemon times
each, ``rovd.runtime.stages``): the core reads no clock.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from operator import attrgetter
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rovd import DOFS
from rovd.config import RovdConfig, TrajectorySpec
from rovd.control.commands import Allocating, Commands, DofSettings, GainsOutsideRegion, State
from rovd.control.controllers import ControlOutput, Law
from rovd.control.excitation import Trial
from rovd.control.forces import ForceAllocation
from rovd.control.gain_region import require_inside
from rovd.control.gain_schedule import GainSchedule
from rovd.control.identification import Identification, with_open_loop_thrust
from rovd.control.saturation import SaturationWatch
from rovd.control.supervisor import Mode, Supervisor, as_floats
from rovd.frames import position_error_body, world_to_body_4

__all__ = [
    "Checkpoint",
    "ControlCore",
    "DofSettings",
    "GainsOutsideRegion",
    "Mode",
    "State",
    "TickFrame",
    "TickResult",
]

Array = NDArray[np.float64]

_NONE: Mapping[str, str] = {}


def _alias(path: str, doc: str) -> Any:
    """A read-only attribute of ``ControlCore`` that is its part's (``path``, dotted)."""
    return property(attrgetter(path), doc=doc)


@dataclass(frozen=True, slots=True)
class TickResult:
    """What one tick decided: the currents to send and everything telemetry needs."""

    t: float
    mode: Mode
    reason: str
    enabled: NDArray[np.bool_]
    currents: Array
    tau: Array
    x_d: Array
    v_d: Array
    dx_body: Array
    control: ControlOutput
    saturated: NDArray[np.bool_]
    psi: Array
    tracking: NDArray[np.bool_]  # the DOF follows its trajectory proper (approach finished)
    safe: tuple[str | None, ...] = (None, None, None, None)  # the supervisor's action per DOF


@dataclass(slots=True)
class TickFrame:
    """One tick between its stages: what ``step_references`` found, for ``step_control``, and
    the control law's output, for ``step_allocation``."""

    now: float
    dt: float
    state: State
    x_d: list[float]  # world frame, eq. (9)
    v_d: list[float]
    tracking: list[bool]
    dx_body: Array  # the errors in the frame of the velocities (Table I)
    v_d_body: Array
    a_d_body: Array
    freeze: list[bool]  # no adaptation in this DOF on this tick
    open_loop_trial: Trial | None  # a thrust-profile trial under way: its τ replaces the law's
    out: ControlOutput | None = None


@dataclass(frozen=True, slots=True)
class Checkpoint:
    """The core's control state at one moment, for ``ControlCore.restore``: each part's state
    by the part's name (its attributes but its ``LINKS``), the controller's, and how many
    events there were."""

    parts: dict[str, dict[str, Any]]
    controller: dict[str, Any]
    events: int


class ControlCore:
    """The loop's decisions for one vehicle (four DOFs), from a validated config.

    The operator's API and the tick; each method says which part does the work."""

    def __init__(self, cfg: RovdConfig, allocator: Allocating):
        """Raises ``ConfigError`` if the config's gains leave their stability region
        (``rovd.control.gain_region.require_inside``): nothing flies a config outside it."""
        require_inside(cfg)
        # (logging level, line) per failsafe, mode change or trial event, for the log: every
        # part appends to this one list, the daemon logs and clears it after each tick.
        self.events: list[tuple[int, str]] = []
        self.allocator = allocator
        self.commands = Commands(cfg, allocator)
        self.schedule = GainSchedule(self.commands, self.events)
        self.saturation = SaturationWatch(cfg)
        self.identification = Identification(self.commands, self.events)
        self.supervisor = Supervisor(
            cfg, self.commands, self.saturation, self.events, on_takeover=self.identification.abort
        )
        self.forces = ForceAllocation(allocator, self.commands, self.supervisor, self.saturation)

    # ---- what the parts hold, as the daemon, the command handler and the tests read it ----

    cfg = _alias("commands.cfg", "The config as running: what ``config`` reports.")
    controller = _alias("commands.controller", "The tracking controller (laws, gains, Ψ̂).")
    enabled = _alias("commands.enabled", "Which DOFs are enabled (four bools).")
    refs = _alias("commands.refs", "Each DOF's reference (None: disabled).")
    laws = _alias("commands.laws", "Each DOF's control law.")
    mode = _alias("supervisor.mode", "The operating mode.")
    reason = _alias("supervisor.reason", "Why the mode is what it is.")
    safe = _alias("supervisor.actions.safe", "Each DOF's safe action (None: the operator's).")
    trial = _alias("identification.trial", "The identification trial under way, or None.")
    identify_mode = _alias("identification.on", "Identification trials allowed.")

    @property
    def dof_faults(self) -> dict[str, str]:
        """DOF -> why the thrust check doubts it, as of the last step (the daemon clears it)."""
        return self.supervisor.dof_faults

    @dof_faults.setter
    def dof_faults(self, faults: dict[str, str]) -> None:
        self.supervisor.dof_faults = faults

    def settings(self, dof: str) -> DofSettings:
        """The law, gains and estimates ``dof`` runs with now, and which gain set."""
        return replace(self.commands.settings(dof), gain_set=self.schedule.gain_set(dof))

    # ---- operator actions -----------------------------------------------------------------

    def enable(self, dofs: Iterable[str], state: State, now: float) -> None:
        """Enable DOFs; each reference starts from the DOF's current state (bumpless).

        All or nothing: every new reference is built and checked against the envelope's area
        and the thrust (``rovd.control.envelope``) first, and the enable is refused when the
        area failsafe would act on its next tick (a position outside the box or band that no
        enabled DOF's reference brings back). A DOF flown open loop by a safe state is taken
        back under its law.

        Raises:
            RuntimeError: in fault or in a safe state (``reset()`` first), a DOF's state is
                invalid, or a reference the envelope refuses (the reason names it).
        """
        idx = self.supervisor.check_enable(dofs, state)
        new = self.commands.starting_references(idx, state, now)
        self.supervisor.check_enable_area(idx, state, now)
        self.commands.engage(new)
        self.supervisor.engaged(new, state, idx)

    def disable(self, dofs: Iterable[str] | None = None, reason: str = "disabled") -> None:
        """Take DOFs out (zero force), an open-loop safe action on them included."""
        idx = range(4) if dofs is None else [DOFS.index(d) for d in dofs]
        trial = self.identification.trial
        if trial is not None and trial.index in idx:
            self.identification.abort(reason, keep_mode=True)  # zero force: the trial is over
        self.commands.release(idx)
        self.supervisor.released(idx, reason)

    def fault(self, reason: str) -> None:
        """Trip the failsafe: everything disabled, zero current, ``reason`` kept until reset."""
        self.supervisor.fault(reason)

    def reset(self) -> None:
        """Acknowledge a fault or a safe state (``Supervisor.reset``)."""
        self.supervisor.reset()

    def set_law(self, dof: str, law: Law) -> None:
        """Select the controller of ``dof`` (``Commands.set_law``)."""
        self.commands.set_law(dof, law)

    def set_gains(
        self,
        dof: str,
        kp: float | None = None,
        kd: float | None = None,
        gamma: Sequence[float] | None = None,
        eps: float | None = None,
        ramp_s: float = 0.0,
    ) -> None:
        """Set gains of ``dof``, kp and kd ramped over ``ramp_s`` in an enabled DOF, inside the
        stability region (``Commands.set_gains``, which raises ``GainsOutsideRegion``)."""
        self.commands.set_gains(dof, kp, kd, gamma, eps, ramp_s)

    def set_trajectory(self, dof: str, spec: TrajectorySpec, now: float) -> None:
        """Give ``dof`` a new trajectory (``Commands.set_trajectory``).

        Raises:
            ValueError: in a safe state, ``dof`` in an identification trial, or the new
                reference refused; nothing is changed.
        """
        i = DOFS.index(dof)
        if self.supervisor.mode is Mode.SAFE:
            raise ValueError(f"in a safe state ({self.supervisor.reason}); reset first")
        trial = self.identification.trial
        if trial is not None and trial.index == i:
            raise ValueError(f"{dof} is in an identification trial: stop it first")
        self.commands.set_trajectory(dof, spec, now)

    def hold_station(self, now: float) -> None:
        """Every enabled DOF stops smoothly (within the move limits) and holds where it stops;
        a trial under way ends.

        Raises:
            ValueError: a stop that cannot be reached; nothing is changed.
        """
        if self.identification.trial is not None:
            self.identification.finish(now, "station held")
        self.commands.hold_station(now)

    def set_psi(self, dof: str, psi: Sequence[float]) -> None:
        """Set the adaptive estimates Ψ̂ = [m, d_q, d_l, b] of ``dof`` (``Commands.set_psi``)."""
        self.commands.set_psi(dof, psi)

    # ---- identification trials (paper §II; rovd.control.identification) ------------------

    def set_identify_mode(self, on: bool, now: float) -> None:
        """Allow identification trials, or not (``Identification.set_mode``); a fault turns it
        off."""
        sup = self.supervisor
        self.identification.set_mode(on, now, sup.mode, sup.reason)

    def start_trial(self, dof: str, profile: str, state: State, now: float) -> Trial:
        """Start identification profile ``profile`` on ``dof`` (``Identification.start``). The
        trial ends at its duration (the DOF then holds station where it is), or early at zero
        thrust on the DOF (disabled) when it leaves the trial's envelope."""
        return self.identification.start(dof, profile, state, now, self.supervisor.mode)

    def stop_trial(self, dof: str, now: float) -> None:
        """End the trial on ``dof`` now; the DOF holds station where it is.

        Raises:
            RuntimeError: no trial running on ``dof``.
        """
        self.identification.stop(dof, now)

    def identification_status(self) -> dict[str, Any]:
        """Identification mode, the trial under way (or None) and the profiles configured."""
        return self.identification.status()

    # ---- undoing a command ----------------------------------------------------------------

    def checkpoint(self) -> Checkpoint:
        """The control state (mode, enables, references, controller, estimates, ramps, cfg)
        now, for ``restore``: a command that fails half-way is undone with it."""
        return Checkpoint(
            {name: _state_of(part) for name, part in self._parts().items()},
            {k: _copy(v) for k, v in vars(self.commands.controller).items()},
            len(self.events),
        )

    def restore(self, cp: Checkpoint) -> None:
        """Back to ``cp``; the events logged since are dropped (nothing to log of a change
        undone)."""
        del self.events[cp.events :]
        for name, part in self._parts().items():
            vars(part).update({k: _copy(v) for k, v in cp.parts[name].items()})
        controller = vars(self.commands.controller)
        controller.clear()
        controller.update({k: _copy(v) for k, v in cp.controller.items()})

    def _parts(self) -> dict[str, Any]:
        """The parts with a state of their own (``forces`` has none)."""
        return {
            "commands": self.commands,
            "supervisor": self.supervisor,
            "actions": self.supervisor.actions,
            "saturation": self.saturation,
            "identification": self.identification,
            "schedule": self.schedule,
        }

    # ---- the tick -------------------------------------------------------------------------

    def step(
        self,
        now: float,
        dt: float,
        state: State,
        stale_sensors: Sequence[str] = (),
        amplifier_faults: Sequence[str] = (),
        lateness: float = 0.0,
        suspect_sensors: Mapping[str, str] = _NONE,
        dof_faults: Mapping[str, str] = _NONE,
    ) -> TickResult:
        """Decide this tick's currents from the state at ``now``; ``dt`` is the time since the
        previous tick (the controllers integrate their estimates over it). ``amplifier_faults``:
        the thruster backend's reasons to stop, each naming the amplifier and what was seen;
        ``suspect_sensors``: sensor -> why the estimator does not believe it (its DOFs are not
        valid); ``dof_faults``: DOF -> why it cannot be flown (a thruster it needs in doubt).

        The tick of §III: failsafes on the inputs; the references sampled (x_d, v_d, a_d of
        eq. 9); the errors taken to the body frame, where the velocities are (Table I); the
        control law of each DOF (eqs. 8-32); allocation to the thrusters, with a saturated
        tick's adaptation taken back on the same tick; the result. The three stages in one
        call: ``step_references``, ``step_control``, ``step_allocation``.
        """
        frame = self.step_references(
            now, dt, state, stale_sensors, amplifier_faults, lateness, suspect_sensors, dof_faults
        )
        self.step_control(frame)
        return self.step_allocation(frame)

    def step_references(
        self,
        now: float,
        dt: float,
        state: State,
        stale_sensors: Sequence[str] = (),
        amplifier_faults: Sequence[str] = (),
        lateness: float = 0.0,
        suspect_sensors: Mapping[str, str] = _NONE,
        dof_faults: Mapping[str, str] = _NONE,
    ) -> TickFrame:
        """The tick's first stage (arguments as ``step``): the degraded-gain schedule and the
        gain ramps, failsafes 1-3 on the inputs, the trial's rules, the references sampled and
        the errors to the body frame, and which DOFs may adapt."""
        commands, supervisor = self.commands, self.supervisor
        self.schedule.step(state)  # a DOF degraded or back: its gains ramp to the other set
        commands.advance_ramps(now)  # gains on their way to new values
        supervisor.check_inputs(
            now, state, stale_sensors, amplifier_faults, lateness, suspect_sensors, dof_faults
        )
        trial = self.identification.trial
        if trial is not None:
            why = self.identification.tick(now, state, supervisor.mode, supervisor.reason)
            if why is not None:  # the trial left its envelope: zero thrust on its DOF
                self.disable([trial.dof], why)
        x = as_floats(state.x)
        x_d, v_d, a_d, tracking = commands.sample(now, x)  # world frame, eq. (9)
        # Errors to the frame of the velocities: x1/x2 rotate with heading, x4 wraps.
        dx_body = position_error_body(x_d, x)
        v_d_body, a_d_body = world_to_body_4(v_d, x[3]), world_to_body_4(a_d, x[3])
        freeze = supervisor.adaptation_frozen(now, state)
        trial = self.identification.trial
        if trial is not None and trial.open_loop:
            freeze[trial.index] = True  # its law's τ is not applied: nothing to adapt on
        else:
            trial = None
        return TickFrame(
            now, dt, state, x_d, v_d, tracking, dx_body, v_d_body, a_d_body, freeze, trial
        )

    def step_control(self, frame: TickFrame) -> None:
        """The tick's second stage: the control law of each DOF (eqs. 8-32), a thrust-profile
        trial's τ in place of its DOF's, and failsafes 4-5 on the output (``frame.out``)."""
        out = self.commands.controller.step(
            frame.dx_body, frame.v_d_body, frame.a_d_body, frame.state.v, frame.dt, frame.freeze
        )
        trial = frame.open_loop_trial
        if trial is not None:
            out = with_open_loop_thrust(out, trial.index, trial.thrust(frame.now))
        self.supervisor.check_output(frame.now, frame.state, out)
        frame.out = out

    def step_allocation(self, frame: TickFrame) -> TickResult:
        """The tick's last stage: τ allocated to currents (a saturated tick's adaptation taken
        back), saturation's failsafe, and the result; zero currents unless thrusting."""
        assert frame.out is not None, "step_control first"
        supervisor, now = self.supervisor, frame.now
        out, tau, currents, saturated = self.forces.allocate(frame.out, frame.freeze)
        if supervisor.mode.thrusting:
            supervisor.check_saturation(now, frame.state, saturated)
        if not supervisor.mode.thrusting:  # a failsafe of this tick included
            currents, tau = self.forces.zero_currents, np.zeros(4)
        return TickResult(
            t=now,
            mode=supervisor.mode,
            reason=supervisor.reason,
            enabled=self.commands.enabled.copy(),
            currents=currents,
            tau=tau,
            x_d=np.array(frame.x_d),
            v_d=np.array(frame.v_d),
            dx_body=frame.dx_body,
            control=out,
            saturated=saturated,
            psi=self.commands.controller.psi.copy(),
            tracking=np.array(frame.tracking),
            safe=tuple(supervisor.actions.safe),
        )


def _state_of(part: Any) -> dict[str, Any]:
    """A part's own state (its attributes but its ``LINKS`` to the others), copied."""
    links = part.LINKS
    return {k: _copy(v) for k, v in vars(part).items() if k not in links}


def _copy(v: Any) -> Any:
    """A copy deep enough that an in-place change to the original does not reach it; immutable
    values (the frozen config, references, numbers, ramps) are shared."""
    if isinstance(v, np.ndarray):
        return v.copy()
    if isinstance(v, list | dict | set):
        return copy.copy(v)
    return v
