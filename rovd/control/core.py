"""One tick of the control loop, without I/O: state -> reference -> controllers -> allocation.

``ControlCore`` owns the operating mode, the per-DOF enables, the references and the failsafes;
the asyncio daemon (``rovd.runtime.daemon``) feeds it the estimator's state and the amplifiers'
health and sends what it returns. The same object runs against the bench in real time or lock-step.

Modes (thrusters get zero current in every mode but ACTIVE and SAFE):

- ``off``: nothing enabled (the start state: thrusters off until enabled);
- ``active``: at least one DOF enabled and tracking;
- ``safe``: a soft fault's safe state is being flown (``daemon.failsafe``): thrust on, the
  references the supervisor's; latched until ``reset()`` (the operator takes the DOFs back
  where their references are), with the reason kept; adaptation frozen;
- ``fault``: a hard failsafe tripped: zero current; latched until ``reset()``; the reason kept.

Failsafes, checked every tick in this order (``docs/RELIABILITY.md``, "Safe states"):

1. hard, zero current: an amplifier fault reported by the backend (lost, out of operation, not
   tracking its command, a foreign frame on the bus), or a loop overrun past
   ``daemon.overrun_limit_s``;
2. an enabled DOF whose state is invalid (a sensor it depends on stale or suspect) or that
   the thrust check doubts: taken out (zero force, adaptation frozen) and its class's action:
   x3 ascends open loop (``depth_lost``), the others go on; none left -> fault;
3. a position (x1, x2, depth) outside the envelope's box or band with no reference bringing it
   back -> ``envelope``: return inside;
4. hard: a non-finite state, reference, estimate, force or current in an enabled DOF, or an
   allocation that fails -> fault; NaN never reaches an amplifier;
5. a tracking error beyond ``daemon.envelope`` in an enabled DOF, or a DOF saturated without a
   break for longer than ``envelope.max_saturated_s`` -> ``tracking`` / ``saturation``: every
   DOF holds where the vehicle is; a DOF that cannot hold even that is taken out as in 2.

Every failsafe is an event at WARNING. A reference is checked against the envelope's area and
the thrust when it is commanded (``rovd.control.envelope``): what would leave the area or
needs more thrust than there is is refused, and so is an enable that the area failsafe would
act on at once. Adaptation is projected onto the estimates' physical
ranges (``RovdConfig.psi_bounds``) and frozen in a DOF that is disabled, invalid, saturated on
this tick (the allocation runs first; a saturated tick's update is taken back) or saturated
less than ``adapt_hold_s`` ago: right after saturation the error still holds what the missing
force did, and adapting on it would blame the parameters for the actuators' limit.

References come from the one builder, ``rovd.control.references.build_reference``; angles and
the world -> body rotation from ``rovd.frames``. The operator's changes (``enable``,
``set_law``, ``set_gains`` with its ramp, ``set_trajectory``, ``hold_station``, ``set_psi``)
are this class's public API, each validated and all or nothing, made between two steps;
``checkpoint`` and ``restore`` undo a command that fails half-way.
"""

from __future__ import annotations

import copy
import logging
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from pydantic import ValidationError

from rovd import DOFS
from rovd.config import DofControl, HoldSpec, RovdConfig, TrajectorySpec
from rovd.config.base import validation_problems
from rovd.control.controllers import ControlOutput, Law, TrackingController
from rovd.control.envelope import area_problem, course, excess, horizon, thrust_problem
from rovd.control.excitation import Trial, plan_trial
from rovd.control.factory import controller_from_config
from rovd.control.references import Join, Limits, build_reference, check_finite
from rovd.control.safe_state import (
    ASCEND,
    ASCEND_OPEN,
    HOLD,
    LOST_CLASS,
    NEUTRAL,
    RETURN,
    OpenLoopAscent,
    return_target,
    steady_force,
)
from rovd.control.trajectory import Chain, Hold, Reference
from rovd.frames import position_error_body, world_to_body_4

Array = NDArray[np.float64]


def _no_clock() -> int:
    return 0


_NONE: Mapping[str, str] = {}


class Mode(StrEnum):
    OFF = "off"
    ACTIVE = "active"
    SAFE = "safe"
    FAULT = "fault"

    @property
    def thrusting(self) -> bool:
        """The thrusters get current in this mode."""
        return self is Mode.ACTIVE or self is Mode.SAFE


class State(Protocol):
    """What the core needs of the estimator's ``VehicleState``."""

    x: Array  # world positions [x1, x2, x3, psi] [m, m, m, rad]
    v: Array  # body velocities [m/s, m/s, m/s, rad/s]
    valid: NDArray[np.bool_]
    x_dot: Array  # world-frame rates of x


class Allocating(Protocol):
    n: int

    def allocate(self, tau: Array): ...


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


@dataclass(frozen=True, slots=True)
class DofSettings:
    """What the operator may change in one DOF, as in use now (kp, kd mid-ramp included)."""

    law: Law
    kp: float
    kd: float
    gamma: list[float]  # diag(Γ) for [m, d_q, d_l, b]
    eps: float
    psi: list[float]  # Ψ̂ = [m, d_q, d_l, b]
    adaptive: bool
    ramping: bool  # kp, kd still moving to the values last set


@dataclass(frozen=True, slots=True)
class Checkpoint:
    """The core's control state at one moment, for ``ControlCore.restore``."""

    core: dict[str, Any]
    controller: dict[str, Any]
    events: int


@dataclass(frozen=True, slots=True)
class _Ramp:
    """kp and kd of one DOF moving linearly from (kp0, kd0) at t0 to (kp1, kd1) at t0 + T."""

    t0: float | None  # set at the first step after the change
    duration: float
    kp0: float
    kp1: float
    kd0: float
    kd1: float

    def at(self, now: float) -> tuple[float, float, bool]:
        """kp and kd at ``now`` [s], and whether the ramp is over."""
        assert self.t0 is not None
        a = min(max((now - self.t0) / self.duration, 0.0), 1.0)
        # A convex combination, not kp0 + a*(kp1 - kp0): that cancels to 0 at a = 1 when kp1
        # is tiny beside kp0, and kp must stay > 0 (eq. 8).
        kp = (1.0 - a) * self.kp0 + a * self.kp1
        kd = (1.0 - a) * self.kd0 + a * self.kd1
        # Gains near the smallest float can still round to 0 half-way: keep the smaller end.
        kp = kp if kp > 0 else min(self.kp0, self.kp1)
        kd = kd if kd > 0 else min(self.kd0, self.kd1)
        return kp, kd, a >= 1.0


class ControlCore:
    """The loop's decisions for one vehicle (four DOFs), from a validated config."""

    def __init__(self, cfg: RovdConfig, allocator: Allocating):
        self.cfg = cfg
        self.allocator = allocator
        self.controller = self._make_controller()
        self.enabled = np.zeros(4, dtype=bool)
        self.refs: list[Reference | None] = [None] * 4
        self.mode = Mode.OFF
        self.reason = "not enabled"
        self.saturated = np.zeros(4, dtype=bool)
        self.zero_currents = np.zeros(allocator.n)
        # (logging level, line) per failsafe or mode change, for the log: every failsafe at
        # WARNING, so ``journalctl -p warning`` shows them all.
        self.events: list[tuple[int, str]] = []
        self._adapt_hold_s = np.array([self._hold_time(dof) for dof in DOFS])
        self._adapt_hold_until = np.full(4, -np.inf)
        self._sat_freeze = np.array([cfg.control.dof[d].freeze_on_saturation for d in DOFS])  # type: ignore[index]
        self._sat_since = np.full(4, np.inf)
        self._sat_clear = True  # _sat_since is all inf
        self._ramps: dict[int, _Ramp] = {}
        # The supervisor's action flying each DOF after a soft fault (None: the operator's
        # reference), and the force of a DOF flown open loop (no state to close the loop on).
        self.safe: list[str | None] = [None] * 4
        self.open_loop: list[float | None] = [None] * 4
        self._ascent: OpenLoopAscent | None = None  # heave's open-loop ascent under way
        # Each DOF's last valid position and world rate (an open-loop ascent starts there).
        self._last_x = [math.nan] * 4
        self._last_v = [math.nan] * 4
        self._capacity: dict[tuple[int, float], float] = {}  # (DOF, sign) -> largest force
        self.identify_mode = False  # identification trials allowed; the operator turns it on
        self.trial: Trial | None = None
        self._trial_state = (0.0, 0.0)  # the trial DOF's x and x_dot at its last tick
        # The stage clock [ns] at the end of the references and of the control law, last
        # step: the daemon's per-stage timing. The daemon hands in the clock (this module
        # reads none); unset, the marks stay 0.
        self.marks = [0, 0]
        self.mark_clock: Callable[[], int] = _no_clock
        # DOF -> why it may not thrust (the daemon's thrust-direction check), as of the last step
        self.dof_faults: dict[str, str] = {}

    def _hold_time(self, dof: str) -> float:
        """``control.dof.<dof>.adapt_hold_s``, or 2 m/kd: the e-folding time of the envelope of
        the PD error dynamics m e'' + kd e' + kp e = 0 (eq. 8 on the model of eq. 3)."""
        c = self.cfg.control.dof[dof]  # type: ignore[index]
        if c.adapt_hold_s is not None:
            return c.adapt_hold_s
        return 2.0 * self.cfg.vehicle.model[dof].m / c.kd  # type: ignore[index, operator]

    def _make_controller(self) -> TrackingController:
        cfg = self.cfg
        return controller_from_config(
            [cfg.control.dof[d] for d in DOFS],  # type: ignore[index]
            [cfg.vehicle.model[d] for d in DOFS],  # type: ignore[index]
            bounds=[cfg.psi_bounds(d) for d in DOFS],
        )

    @property
    def laws(self) -> list[Law]:
        return [Law(int(v)) for v in self.controller.law]

    def settings(self, dof: str) -> DofSettings:
        """The law, gains and estimates ``dof`` runs with now."""
        i, ctl = DOFS.index(dof), self.controller
        return DofSettings(
            law=Law(int(ctl.law[i])),
            kp=float(ctl.kp[i]),
            kd=float(ctl.kd[i]),
            gamma=np.broadcast_to(ctl.gamma, ctl.psi.shape)[i].tolist(),
            eps=float(np.broadcast_to(ctl.eps, ctl.law.shape)[i]),
            psi=ctl.psi[i].tolist(),
            adaptive=bool(ctl.adaptive[i]),
            ramping=i in self._ramps,
        )

    # ---- operator actions ---------------------------------------------------------------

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
        if self.mode is Mode.FAULT:
            raise RuntimeError(f"in fault ({self.reason}); reset first")
        if self.mode is Mode.SAFE:
            raise RuntimeError(f"in a safe state ({self.reason}); reset first")
        idx = [DOFS.index(d) for d in dofs]
        bad = [DOFS[i] for i in idx if not bool(state.valid[i])]
        if bad:
            raise RuntimeError(f"cannot enable {', '.join(bad)}: state not valid (sensor stale)")
        faults = self.dof_faults
        doubt = [f"{DOFS[i]}: {faults[DOFS[i]]}" for i in idx if DOFS[i] in faults]
        if doubt:  # it would be taken out again on the next tick
            raise RuntimeError(f"cannot enable {'; '.join(doubt)} (reset first)")
        new: dict[int, Reference] = {}
        for i in idx:
            if not self.enabled[i]:
                x0, v0 = float(state.x[i]), float(state.x_dot[i])
                bumpless = self.cfg.control.dof[DOFS[i]].bumpless_enable  # type: ignore[index]
                join = Join.STATE if bumpless else Join.DIRECT
                ref = self._reference(i, self._spec(i), x0, v0, 0.0, now, join)
                problem = self._reference_problem(i, ref, now)
                if problem is not None:
                    raise RuntimeError(f"cannot enable {DOFS[i]}: {problem}")
                new[i] = ref
        x, xd, valid = _floats(state.x), _floats(state.x_dot), _bools(state.valid)
        outside = self._outside_unreturned(x, xd, valid, now, set(idx))
        if outside is not None:
            j, why = outside
            raise RuntimeError(
                f"cannot enable {','.join(DOFS[i] for i in idx)}: {why}, and nothing brings it "
                f"back: enable {DOFS[j]} too, with a trajectory back inside "
                f"(traj {DOFS[j]} move ...)"
            )
        for i, ref in new.items():
            self.refs[i] = ref
            self.enabled[i] = True
            self.open_loop[i] = None
            self.safe[i] = None
            if i == 2:
                self._ascent = None
            self._last_x[i], self._last_v[i] = float(state.x[i]), float(state.x_dot[i])
        if self.enabled.any():
            self._set_mode(Mode.ACTIVE, "enabled " + ",".join(DOFS[i] for i in idx))

    def disable(self, dofs: Iterable[str] | None = None, reason: str = "disabled") -> None:
        """Take DOFs out (zero force), an open-loop safe action on them included."""
        idx = range(4) if dofs is None else [DOFS.index(d) for d in dofs]
        if self.trial is not None and self.trial.index in idx:
            self._end_identification(reason, keep_mode=True)  # zero force: the trial is over
        for i in idx:
            self.enabled[i] = False
            self.refs[i] = None
            self.safe[i] = None
            self.open_loop[i] = None
        if 2 in idx:
            self._ascent = None
        if self.mode.thrusting and not self._thrusting_any():
            self._set_mode(Mode.OFF, reason)

    def fault(self, reason: str) -> None:
        """Trip the failsafe: everything disabled, zero current, ``reason`` kept until reset."""
        self.enabled[:] = False
        self.refs = [None] * 4
        self.safe = [None] * 4
        self.open_loop = [None] * 4
        self._ascent = None
        if self.trial is not None or self.identify_mode:
            self._end_identification(f"fault: {reason}")
        if self.mode is not Mode.FAULT:
            self._set_mode(Mode.FAULT, reason)

    def reset(self) -> None:
        """Acknowledge a fault (to off) or a safe state (to active: the DOFs the supervisor
        flies closed loop are the operator's again, where their references are; a DOF flown
        open loop stays so until it is enabled)."""
        if self.mode is Mode.FAULT:
            self._set_mode(Mode.OFF, "reset")
        elif self.mode is Mode.SAFE:
            for i in range(4):
                if self.enabled[i]:
                    self.safe[i] = None
            self._sat_since = np.full(4, np.inf)
            self._sat_clear = True
            if self._thrusting_any():
                left = [f"{DOFS[i]} {a}" for i, a in enumerate(self.safe) if a is not None]
                why = "reset from the safe state" + (
                    f" ({', '.join(left)} goes on)" if left else ""
                )
                self._set_mode(Mode.ACTIVE, why)
            else:
                self._set_mode(Mode.OFF, "reset")

    def _thrusting_any(self) -> bool:
        """Some DOF gets force: enabled under its law, or flown open loop."""
        return bool(self.enabled.any()) or any(f is not None for f in self.open_loop)

    def _set_mode(self, mode: Mode, reason: str) -> None:
        self.mode, self.reason = mode, reason
        hard = mode is Mode.FAULT or mode is Mode.SAFE
        self._event(logging.WARNING if hard else logging.INFO, f"{mode.value}: {reason}")

    def _event(self, level: int, line: str) -> None:
        self.events.append((level, line))

    # ---- references ---------------------------------------------------------------------

    def _spec(self, i: int) -> TrajectorySpec:
        spec = self.cfg.trajectory.get(DOFS[i])  # type: ignore[call-overload]
        return HoldSpec(kind="hold") if spec is None else spec

    def _limits(self, i: int) -> Limits:
        d = self.cfg.daemon
        return Limits(d.move_v_max[i], d.move_a_max[i])

    def _reference(
        self, i: int, spec: TrajectorySpec, x0: float, v0: float, a0: float, now: float, join: Join
    ) -> Reference:
        """DOF ``i``'s reference to ``spec`` within the daemon's move limits (x4: a heading)."""
        return build_reference(spec, x0, v0, a0, self._limits(i), now, heading=i == 3, join=join)

    # ---- the tick -----------------------------------------------------------------------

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
        tick's adaptation taken back on the same tick; the result.
        """
        self._advance_ramps(now)  # gains on their way to new values
        if dof_faults or self.dof_faults:
            self.dof_faults = dict(dof_faults)
        self._failsafes(
            now, state, stale_sensors, amplifier_faults, lateness, suspect_sensors, dof_faults
        )
        if self.trial is not None:
            self._trial_tick(now, state)
        x = _floats(state.x)
        x_d, v_d, a_d, tracking = self._sample_references(now, x)  # world frame, eq. (9)
        # Errors to the frame of the velocities: x1/x2 rotate with heading, x4 wraps.
        dx_body = position_error_body(x_d, x)
        v_d_body, a_d_body = world_to_body_4(v_d, x[3]), world_to_body_4(a_d, x[3])
        # Plain bools: four flags do not pay numpy's per-call overhead.
        hold = self._adapt_hold_until.tolist()
        # A safe state's motions are not the operator's to learn from, and its cause may be
        # in the estimates: nothing adapts until the operator has reset it.
        safe = self.mode is Mode.SAFE
        freeze = [
            safe or not (e and ok) or now < h
            for e, ok, h in zip(self.enabled.tolist(), _bools(state.valid), hold, strict=True)
        ]
        trial = self.trial
        if trial is not None and trial.open_loop:
            freeze[trial.index] = True  # its law's τ is not applied: nothing to adapt on
        self.marks[0] = self.mark_clock()
        out = self.controller.step(dx_body, v_d_body, a_d_body, state.v, dt, freeze)  # the law
        if trial is not None and trial.open_loop:
            out = _open_loop(out, trial.index, trial.thrust(now))
        self._check_output(now, state, out)
        self.marks[1] = self.mark_clock()
        out, tau, currents, saturated = self._allocate_and_freeze(out, freeze)
        if self.mode.thrusting:
            self._track_saturation(now, state, saturated)
        if not self.mode.thrusting:  # a failsafe of this tick included
            currents, tau = self.zero_currents, np.zeros(4)
        self.saturated = saturated
        return TickResult(
            t=now,
            mode=self.mode,
            reason=self.reason,
            enabled=self.enabled.copy(),
            currents=currents,
            tau=tau,
            x_d=np.array(x_d),
            v_d=np.array(v_d),
            dx_body=dx_body,
            control=out,
            saturated=saturated,
            psi=self.controller.psi.copy(),
            tracking=np.array(tracking),
            safe=tuple(self.safe),
        )

    def _sample_references(
        self, now: float, x: list[float]
    ) -> tuple[list[float], list[float], list[float], list[bool]]:
        """x_d, v_d, a_d (world frame) and whether each DOF is past its approach; a disabled
        DOF's reference is where it is, at rest."""
        # Plain floats: four numbers do not pay numpy's call overhead.
        x_d = list(x)
        v_d = [0.0] * 4
        a_d = [0.0] * 4
        tracking = [False] * 4
        enabled = self.enabled.tolist()
        for i in range(4):
            if enabled[i]:
                ref = self.refs[i]
                r = ref.sample(now)  # type: ignore[union-attr]
                x_d[i], v_d[i], a_d[i] = float(r.x), float(r.v), float(r.a)
                tracking[i] = not isinstance(ref, Chain) or now >= ref.switch_t
        return x_d, v_d, a_d, tracking

    def _advance_ramps(self, now: float) -> None:
        """kp and kd of a ramping DOF at ``now`` (τ moves continuously to the new gains)."""
        for i, r in list(self._ramps.items()):
            if r.t0 is None:
                r = self._ramps[i] = replace(r, t0=now)
            kp, kd, done = r.at(now)
            self.controller.set_gains(i, kp=kp, kd=kd)
            if done:
                del self._ramps[i]

    # ---- failsafes of the tick ----------------------------------------------------------

    def _failsafes(
        self,
        now: float,
        state: State,
        stale_sensors: Sequence[str],
        amplifier_faults: Sequence[str],
        lateness: float,
        suspect: Mapping[str, str],
        dof_faults: Mapping[str, str],
    ) -> None:
        """Failsafes 1-3 of the module docstring, on the tick's inputs."""
        d = self.cfg.daemon
        # A stall first: it is the cause when the amplifiers' own watchdogs then drop out.
        if lateness > d.overrun_limit_s:
            self.fault(f"loop overrun: tick {lateness * 1e3:.1f} ms late")
        if amplifier_faults:
            self.fault("; ".join(amplifier_faults))
        if not self.mode.thrusting:
            return
        x, valid = _floats(state.x), _bools(state.valid)
        xd = _floats(state.x_dot)
        for i in range(4):
            if valid[i]:
                self._last_x[i], self._last_v[i] = x[i], xd[i]
        en = self.enabled.tolist()
        lost = {}
        for i in range(4):
            if en[i] and DOFS[i] in dof_faults:
                lost[i] = dof_faults[DOFS[i]]
            elif en[i] and not valid[i]:
                lost[i] = self._why_invalid(DOFS[i], stale_sensors, suspect)
        if lost:
            self._lose(now, lost)
        if self.mode.thrusting:
            self._open_loop_tick(now, state, valid)
        if self.mode.thrusting:
            self._check_area(now, state, x, xd, valid)

    def _why_invalid(self, dof: str, stale: Sequence[str], suspect: Mapping[str, str]) -> str:
        """Why ``dof``'s state is not valid: its sensors that are stale or suspect."""
        deps = self.cfg.daemon.depends_on.get(dof, [])  # type: ignore[call-overload]
        why = [f"{s} suspect ({suspect[s]})" for s in deps if s in suspect]
        why += [f"{s} stale" for s in deps if s in stale]
        return ", ".join(why) or "invalid stale"

    def _lose(self, now: float, lost: dict[int, str]) -> None:
        """Enabled DOFs that can no longer be flown closed loop: each out, and its class's
        action (``safe_state.LOST_CLASS``): x3 ascends open loop, a position or heading class
        set to "ascend" sends depth up; "stop" on any: fault."""
        fs = self.cfg.daemon.failsafe
        for i, why in lost.items():
            cls = LOST_CLASS[i]
            if getattr(fs, cls) == "stop":
                self.fault(f"{DOFS[i]}: {why} (daemon.failsafe.{cls} = stop)")
                return
        ascend = False
        for i, why in lost.items():
            self.enabled[i] = False
            self.refs[i] = None
            self.safe[i] = None
            self._sat_since[i] = np.inf
            self._event(logging.WARNING, f"{DOFS[i]} disabled: {why}")
            ascend = ascend or (i != 2 and getattr(fs, LOST_CLASS[i]) == "ascend")
        if 2 in lost:
            self._fly_open_loop(now, lost[2])
        elif ascend and self.enabled[2]:
            self._ascend(now, "; ".join(f"{DOFS[i]}: {w}" for i, w in lost.items()))
        if not self._thrusting_any():
            whys = "; ".join(f"{DOFS[i]}: {w}" for i, w in lost.items())
            self.fault(f"no DOF left with a valid state ({whys})")

    def _fly_open_loop(self, now: float, why: str) -> None:
        """Heave without its state (``depth_lost``): "ascend", the open-loop ascent of
        ``safe_state.OpenLoopAscent`` from the last depth and heave velocity known (braked at
        the move limit, risen at ``ascent_rate`` to the safe depth, then the buoyancy
        cancelled), or "neutral", the buoyancy cancelled at once."""
        fs, env = self.cfg.daemon.failsafe, self.cfg.daemon.envelope
        psi = self.cfg.vehicle.model["x3"].psi  # type: ignore[index]
        if fs.depth_lost == "neutral":
            self.open_loop[2], self.safe[2] = steady_force(psi, 0.0), NEUTRAL
            self._ascent = None
            self._enter_safe(f"x3: {why}: buoyancy cancelled open loop")
            return
        # From the last depth known, or, never known, from the deepest the band allows.
        depth = self._last_x[2] if math.isfinite(self._last_x[2]) else env.bounds(2)[1]
        a = self.cfg.daemon.move_a_max[2]
        plan = OpenLoopAscent.plan(
            now, depth, self._last_v[2], fs.safe_depth_in(env), fs.ascent_rate, a, psi
        )
        self._ascent = plan
        self.open_loop[2], self.safe[2] = plan.force(now), ASCEND_OPEN
        self._enter_safe(
            f"x3: {why}: ascending open loop at {fs.ascent_rate:g} m/s for "
            f"{plan.t_end - now:.0f} s (from {depth:.2f} m)"
        )

    def _open_loop_tick(self, now: float, state: State, valid: list[bool]) -> None:
        """An open-loop ascent's force at ``now``, the buoyancy cancelled when it is over; a
        heave whose state is valid again goes on closed loop (the same ascent, from the
        measured state)."""
        if self.open_loop[2] is None:
            return
        if valid[2]:
            self.open_loop[2], self._ascent = None, None
            self._ascend(now, "x3 state valid again: the ascent goes on closed loop", state)
            return
        plan = self._ascent
        if plan is None:
            return
        self.open_loop[2] = plan.force(now)
        if now >= plan.t_end:
            self._ascent, self.safe[2] = None, NEUTRAL
            self._event(logging.WARNING, "x3: open-loop ascent over: buoyancy cancelled")

    def _ascend(self, now: float, why: str, state: State | None = None) -> None:
        """x3 to the safe depth at ``ascent_rate`` and held there; from its reference, or from
        ``state`` (bumpless) when it was not under its law; every other DOF holds."""
        fs, env = self.cfg.daemon.failsafe, self.cfg.daemon.envelope
        target = fs.safe_depth_in(env)
        limits = Limits(fs.ascent_rate, self.cfg.daemon.move_a_max[2])
        spec = HoldSpec(kind="hold", setpoint=target)
        if state is not None or not self.enabled[2]:
            assert state is not None
            x0, v0 = float(state.x[2]), float(state.x_dot[2])
            ref = build_reference(spec, x0, v0, 0.0, limits, now, join=Join.STATE)
        else:
            r = self.refs[2].sample(now)  # type: ignore[union-attr]
            ref = build_reference(spec, float(r.x), float(r.v), float(r.a), limits, now)
        self._hold_others(now, keep=(2,))
        self.refs[2], self.enabled[2], self.safe[2] = ref, True, ASCEND
        self._enter_safe(f"{why}: ascending to {target:g} m at {fs.ascent_rate:g} m/s")

    def _hold_others(self, now: float, keep: Sequence[int]) -> None:
        """Every enabled DOF not in ``keep`` and not already in a safe action stops smoothly
        (from its reference, within the move limits) and holds where it stops."""
        for i in np.flatnonzero(self.enabled):
            if i in keep or self.safe[i] is not None:
                continue
            self.refs[i] = self._stop_reference(int(i), now)
            self.safe[i] = HOLD

    def _stop_reference(self, i: int, now: float) -> Reference:
        """DOF ``i`` brakes from its reference at the move limit and holds where it stops."""
        r = self.refs[i].sample(now)  # type: ignore[union-attr]
        x, v = float(r.x), float(r.v)
        spec = HoldSpec(kind="hold", setpoint=self._stop_point(i, x, v))
        # Not as a heading: the stop lies on this reference's own winding already.
        return build_reference(spec, x, v, float(r.a), self._limits(i), now, join=Join.REFERENCE)

    def _enter_safe(self, reason: str) -> None:
        """A soft fault's safe state is flown: mode SAFE (latched until reset) with the reason;
        an identification trial ends (its profile is no part of a safe state)."""
        if self.trial is not None or self.identify_mode:
            self._end_identification(f"safe state: {reason}")
        if self.mode is Mode.SAFE:
            self._event(logging.WARNING, f"safe: {reason}")
        else:
            self._set_mode(Mode.SAFE, reason)

    def _check_area(
        self, now: float, state: State, x: list[float], xd: list[float], valid: list[bool]
    ) -> None:
        """Failsafe 3: a position outside the box or band that no reference brings back."""
        found = self._outside_unreturned(x, xd, valid, now, set())
        if found is None:
            return
        i, why = found
        fs = self.cfg.daemon.failsafe
        if fs.envelope == "stop":
            self.fault(why)
        elif fs.envelope == "ascend":
            self._ascend(now, why, state if not self.enabled[2] else None)
        else:
            lo, hi = self.cfg.daemon.envelope.bounds(i)
            target = return_target(self._stop_point(i, x[i], xd[i]), lo, hi, fs.return_margin)
            spec = HoldSpec(kind="hold", setpoint=target)
            ref = build_reference(spec, x[i], xd[i], 0.0, self._limits(i), now, join=Join.STATE)
            self._hold_others(now, keep=(i,))
            self.refs[i], self.enabled[i], self.safe[i] = ref, True, RETURN
            self._sat_since[i] = np.inf
            self._enter_safe(f"{why}: returning to {target:.2f} m")

    def _stop_point(self, i: int, x: float, v: float) -> float:
        """Where DOF ``i`` at ``x`` moving at ``v`` stops braking at the move limit
        (``x + v|v| / 2 a_max``; a rate not known counts as rest)."""
        v = v if math.isfinite(v) else 0.0
        return x + v * abs(v) / (2 * self.cfg.daemon.move_a_max[i])

    def _outside_unreturned(
        self, x: list[float], xd: list[float], valid: list[bool], now: float, enabling: set[int]
    ) -> tuple[int, str] | None:
        """The DOF and why, when the vehicle is outside the box or band, or will be before it
        can stop, with nothing bringing it back, or None.

        A position DOF neither enabled nor in ``enabling`` is judged by where it would stop
        braking at the move limit from its measured rate (``x + v|v| / 2 a_max``): a heavy
        vehicle sinking at 0.13 m/s needs 0.17 m to stop, so waiting until it is outside
        leaves it that much further out. An enabled one is left to its reference while that
        is inside or ends inside (an operator's was checked when commanded, the supervisor's
        own returns and ascents end inside by construction)."""
        env, en = self.cfg.daemon.envelope, self.enabled.tolist()
        for i in (2, 0, 1):
            lo, hi = env.bounds(i)
            if not valid[i] or i in enabling or (lo == -math.inf and hi == math.inf):
                continue
            if en[i]:
                if excess(x[i], lo, hi) <= 0.0 or self.safe[i] in (RETURN, ASCEND):
                    continue
                ref = self.refs[i]
                r_now = ref.sample(now)  # type: ignore[union-attr]
                r_end = ref.sample(now + horizon(ref, now))  # type: ignore[union-attr, arg-type]
                if excess(float(r_now.x), lo, hi) <= 0.0 or excess(float(r_end.x), lo, hi) <= 0.0:
                    continue
                at = x[i]
            else:
                at = self._stop_point(i, x[i], xd[i])
                if excess(at, lo, hi) <= 0.0:
                    continue
            what = _area_name(i)
            where = f"{x[i]:.2f} m" if at == x[i] else f"{x[i]:.2f} m (stopping at {at:.2f} m)"
            return i, f"{DOFS[i]} at {where} is outside {what} [{lo:g}, {hi:g}] m"
        return None

    def _reference_problem(self, i: int, ref: Reference, now: float) -> str | None:
        """Why DOF ``i`` may not fly ``ref`` from ``now``: out of the envelope's area, or more
        force than the thrusters have (``rovd.control.envelope``), or None."""
        env = self.cfg.daemon.envelope
        samples = course(ref, now)
        if i < 3:
            lo, hi = env.bounds(i)
            problem = area_problem(samples, lo, hi, _area_name(i))
            if problem is not None:
                return problem
        if env.thrust_margin is None:
            return None
        psi = self.cfg.vehicle.model[DOFS[i]].psi  # type: ignore[index]
        unit = "N m" if i == 3 else "N"
        return thrust_problem(
            samples, psi, lambda sign: self._thrust_capacity(i, sign), env.thrust_margin, unit
        )

    def _thrust_capacity(self, i: int, sign: float) -> float:
        """The most force DOF ``i`` gets in direction ``sign`` with the others at zero [N | N m]
        (the allocator, the one owner of the thrust limits, asked once)."""
        key = (i, sign)
        if key not in self._capacity:
            tau = np.zeros(4)
            tau[i] = sign * 1e9
            try:
                alloc = self.allocator.allocate(tau)
                ok = getattr(alloc, "valid", True)
                got = abs(float(alloc.tau_delivered[i])) if ok else math.inf
            except Exception:  # no delivered wrench to read: no bound known here (the tick's
                got = math.inf  # own allocation failsafe still catches a broken allocator)
            self._capacity[key] = got
        return self._capacity[key]

    def _check_output(self, now: float, state: State, out: ControlOutput) -> None:
        """Failsafes 4 and 5 on the control law's output: non-finite input or estimate,
        tracking error beyond the envelope."""
        if self.mode.thrusting:
            en, ok = self.enabled.tolist(), out.valid.tolist()
            bad = [DOFS[i] for i in range(4) if en[i] and not ok[i]]
            if bad:
                self.fault(f"non-finite state or reference in {', '.join(bad)}")
        if self.mode.thrusting:
            self._check_envelope(now, state, out)
        if self.mode.thrusting:
            self._check_estimates()

    def _allocate_and_freeze(
        self, out: ControlOutput, freeze: list[bool]
    ) -> tuple[ControlOutput, Array, Array, NDArray[np.bool_]]:
        """The enabled DOFs' τ allocated to currents; where that saturates a DOF that adapted
        on this tick, the update is taken back and τ recomputed and allocated again with the
        held estimates, so the freeze acts on the tick that saturated. Returns the (possibly
        recomputed) output, τ, the currents and the saturated DOFs; zero currents on a fault.
        A DOF flown open loop by a safe state gets its force in τ (never flagged saturated:
        there is no law to tell)."""
        en = self.enabled.tolist()
        tau_l = self._tau_applied(out, en)
        tau = np.array(tau_l)
        currents = self.zero_currents
        if not self.mode.thrusting:
            return out, tau, currents, np.zeros(4, dtype=bool)
        if not all(map(math.isfinite, tau_l)):
            self.fault("non-finite force: " + np.array2string(tau))
            return out, tau, currents, np.zeros(4, dtype=bool)
        sat = [False] * 4
        alloc = self._allocate(tau)
        if alloc is not None:
            sat = [s and e for s, e in zip(alloc.saturated.tolist(), en, strict=True)]
            if any(sat):  # the usual tick saturates nothing: no undo to work out
                adaptive, sat_freeze = self.controller.adaptive.tolist(), self._sat_freeze.tolist()
                undo = [
                    s and not f and a and z
                    for s, f, a, z in zip(sat, freeze, adaptive, sat_freeze, strict=True)
                ]
                if any(undo):
                    out = self.controller.undo_adaptation(np.array(undo))
                    tau_l = self._tau_applied(out, en)
                    tau = np.array(tau_l)
                    alloc = self._allocate(tau)
                    if alloc is not None:
                        again = alloc.saturated.tolist()
                        sat = [s or (a and e) for s, a, e in zip(sat, again, en, strict=True)]
            if alloc is not None:
                currents = alloc.currents
        return out, tau, currents, np.array(sat, dtype=bool)

    def _tau_applied(self, out: ControlOutput, en: list[bool]) -> list[float]:
        """τ as applied: the law's in an enabled DOF, a safe state's open-loop force, else 0."""
        ol = self.open_loop
        return [
            (t if e else 0.0) if f is None else f
            for t, e, f in zip(out.tau.tolist(), en, ol, strict=True)
        ]

    def _allocate(self, tau: Array) -> Any:
        """The allocation of ``tau``, or None after a fault when it has no usable currents."""
        try:
            alloc = self.allocator.allocate(tau)
        except Exception as e:  # a broken allocation must end in zero current, not a crash
            self.fault(f"allocation failed: {e!r}")
            return None
        if not getattr(alloc, "valid", True):
            self.fault("allocation refused the force " + np.array2string(tau))
            return None
        if not all(map(math.isfinite, alloc.currents.tolist())):
            self.fault("non-finite current from allocation")
            return None
        return alloc

    def _check_envelope(self, now: float, state: State, out: ControlOutput) -> None:
        """Failsafe 5: a tracking error beyond ``daemon.envelope`` in an enabled DOF."""
        env = self.cfg.daemon.envelope
        dx, dv, en = out.dx.tolist(), out.dv.tolist(), self.enabled.tolist()
        for i in (i for i in range(4) if en[i]):
            ex, ev = abs(dx[i]), abs(dv[i])
            ux, uv = ("rad", "rad/s") if i == 3 else ("m", "m/s")
            if ex > env.max_position_error[i]:
                lim = env.max_position_error[i]
                why = f"{DOFS[i]} tracking error {ex:.2f} {ux} > {lim:g} {ux}"
            elif ev > env.max_velocity_error[i]:
                lim = env.max_velocity_error[i]
                why = f"{DOFS[i]} velocity error {ev:.2f} {uv} > {lim:g} {uv}"
            else:
                continue
            self._cannot_follow(now, state, i, why, self.cfg.daemon.failsafe.tracking)
            return

    def _cannot_follow(self, now: float, state: State, i: int, why: str, action: str) -> None:
        """DOF ``i`` does not follow its reference (``why``): the class's ``action``. "hold":
        every DOF stops and holds, ``i`` from where the vehicle is (bumpless from its state, so
        its error starts again at zero); "ascend": the same with depth going up; "stop":
        fault. A DOF that fails while already in a safe action cannot be held at all: it is
        taken out (x3 to the open-loop ascent)."""
        if action == "stop":
            self.fault(why)
            return
        self._sat_since[i] = np.inf
        if self.safe[i] is not None:
            self._lose(now, {i: f"cannot hold ({why})"})
            return
        x0, v0 = float(state.x[i]), float(state.x_dot[i])
        spec = HoldSpec(kind="hold")
        self.refs[i] = self._reference(i, spec, x0, v0, 0.0, now, Join.STATE)
        self.safe[i] = HOLD
        self._hold_others(now, keep=(i,))
        if action == "ascend" and i != 2 and self.enabled[2]:
            self._ascend(now, why)
        else:
            self._enter_safe(f"{why}: holding station")

    def _check_estimates(self) -> None:
        """A non-finite estimate in an enabled DOF -> fault (it would make τ NaN next)."""
        psi = self.controller.psi
        rows, en = psi.tolist(), self.enabled.tolist()
        bad = [DOFS[i] for i in range(4) if en[i] and not all(map(math.isfinite, rows[i]))]
        if bad:
            self.fault(f"non-finite estimate in {', '.join(bad)}: " + np.array2string(psi))

    def _track_saturation(self, now: float, state: State, saturated: NDArray[np.bool_]) -> None:
        """Hold adaptation after saturation; saturation without a break for too long -> the
        ``saturation`` failsafe (``_cannot_follow``)."""
        sat = saturated.tolist()
        if any(sat):
            for i in np.flatnonzero(saturated & self._sat_freeze):
                self._adapt_hold_until[i] = now + self._adapt_hold_s[i]
            self._sat_since = np.where(saturated, np.minimum(self._sat_since, now), np.inf)
        elif not self._sat_clear:  # nothing saturated: every clock stops (the usual tick)
            self._sat_since = np.full(4, np.inf)
        self._sat_clear = not any(sat)
        limit = self.cfg.daemon.envelope.max_saturated_s
        if limit is not None and not self._sat_clear:
            long = np.flatnonzero(now - self._sat_since > limit)
            if long.size:
                i = int(long[0])
                why = f"{DOFS[i]} saturated for {now - self._sat_since[i]:.1f} s > {limit:g} s"
                self._cannot_follow(now, state, i, why, self.cfg.daemon.failsafe.saturation)

    # ---- operator changes (the command interface's public API) --------------------------
    # Called at a tick boundary, between two steps; each is validated and all-or-nothing.

    def set_law(self, dof: str, law: Law) -> None:
        """Select the controller of ``dof`` (see ``TrackingController.set_law`` for Ψ).

        Raises:
            ValueError: an unknown DOF or law; nothing is changed.
        """
        i = DOFS.index(dof)
        law = Law(law)
        new = self._dof_cfg_with(dof, controller=law.name)
        self.controller.set_law(i, law, self.cfg.vehicle.model[dof].psi)  # type: ignore[index]
        self._store_dof_cfg(dof, new)

    def set_gains(
        self,
        dof: str,
        kp: float | None = None,
        kd: float | None = None,
        gamma: Sequence[float] | None = None,
        eps: float | None = None,
        ramp_s: float = 0.0,
    ) -> None:
        """Set gains of ``dof``: kp, kd of eq. (8), diag(Γ) and ε of eqs. (23)/(29)/(32).

        Γ and ε apply at once (they change dΨ̂/dt, not τ). kp and kd of an enabled DOF move
        linearly from their values now to the new ones over ``ramp_s`` [s], from the next
        step on, so τ does not jump; a gain not given keeps its value now. In a disabled DOF
        (no force is applied, so no jump to avoid) or with ``ramp_s = 0`` they apply at once,
        ending any ramp under way. ``cfg`` (what ``config`` reports) has the new values at once.

        The new gains, and every point of the ramp to them, must lie in the DOF's stability
        region (``rovd.control.stability``, on the DOF's trajectory), whatever the config's
        ``gain_region``: an operator's command is refused, never clipped.

        Raises:
            GainsOutsideRegion: the gains, or a point of the ramp, outside the region; it
                names the bound; nothing is changed.
            ValueError: nothing to set, a gain out of its range (kp, kd > 0, γ_i, ε >= 0, all
                finite; ``DofControl``) or ``ramp_s`` not a finite value >= 0; nothing is
                changed.
        """
        i = DOFS.index(dof)
        if kp is None and kd is None and gamma is None and eps is None:
            raise ValueError("give at least one of kp, kd, gamma, eps")
        if not (math.isfinite(ramp_s) and ramp_s >= 0):
            raise ValueError(f"ramp_s = {ramp_s!r}: must be a finite time >= 0 s")
        ctl = self.controller
        kp0, kd0 = float(ctl.kp[i]), float(ctl.kd[i])
        changes: dict[str, Any] = {
            "kp": kp0 if kp is None else kp,
            "kd": kd0 if kd is None else kd,
        }
        if gamma is not None:
            changes["gamma"] = tuple(gamma)
        if eps is not None:
            changes["eps"] = eps
        new = self._dof_cfg_with(dof, **changes)  # validates before anything changes
        kp1, kd1 = float(new.kp), float(new.kd)
        ramp = bool(self.enabled[i] and ramp_s > 0)
        self._check_region(dof, new, (kp0, kd0) if ramp else None)
        ctl.set_gains(i, gamma=gamma, eps=eps)
        if ramp:
            self._ramps[i] = _Ramp(None, ramp_s, kp0, kp1, kd0, kd1)
        else:
            self._ramps.pop(i, None)
            ctl.set_gains(i, kp=kp1, kd=kd1)
        self._store_dof_cfg(dof, new)

    def _check_region(
        self, dof: str, new: DofControl, ramp_from: tuple[float, float] | None
    ) -> None:
        """``new`` inside ``dof``'s stability region, and the straight ramp to it from
        ``ramp_from`` (kp, kd now) too (the region need not be convex): checked at its quarter
        points. Raises ``GainsOutsideRegion``."""
        points = [(new.kp, new.kd)]
        if ramp_from is not None:
            kp0, kd0 = ramp_from
            points += [
                ((1 - a) * kp0 + a * new.kp, (1 - a) * kd0 + a * new.kd) for a in (0.25, 0.5, 0.75)
            ]
        for kp, kd in points:
            bound = self.cfg.gains_problem(dof, new.model_copy(update={"kp": kp, "kd": kd}))
            if bound is not None:
                where = "" if (kp, kd) == points[0] else f" on the ramp to them, at kp = {kp:g}"
                raise GainsOutsideRegion(dof, bound, where, self.cfg)

    def set_trajectory(self, dof: str, spec: TrajectorySpec, now: float) -> None:
        """Give ``dof`` a new trajectory. An enabled DOF moves to it from where its reference is
        now (position, velocity and acceleration continuous, so τ does not jump); a disabled one
        starts it when enabled (from its state, as always). A sinusoid without an offset is
        centred where the DOF's reference is now.

        All or nothing: the new reference is built and checked before anything changes: it must
        stay in the envelope's area and within the thrust (``rovd.control.envelope``); for a
        disabled DOF what can be known before the start (a setpoint, a target, a sinusoid with
        its offset) is checked now, the rest at the enable.

        Raises:
            ValueError: no finite reference reaches ``spec`` from the current one, it leaves the
                envelope or no thrust can follow it, or a safe state is being flown.
        """
        i = DOFS.index(dof)
        if self.mode is Mode.SAFE:
            raise ValueError(f"in a safe state ({self.reason}); reset first")
        if self.trial is not None and self.trial.index == i:
            raise ValueError(f"{dof} is in an identification trial: stop it first")
        ref = None
        if self.enabled[i]:
            r = self.refs[i].sample(now)  # type: ignore[union-attr]
            x0, v0, a0 = float(r.x), float(r.v), float(r.a)
            try:
                ref = self._reference(i, spec, x0, v0, a0, now, Join.REFERENCE)
            except (ArithmeticError, ValueError) as e:
                raise ValueError(f"no reference reaches it from here ({e})") from None
            check_finite(ref, now)
            problem = self._reference_problem(i, ref, now)
        else:
            problem = self._spec_problem(i, spec, now)
        if problem is not None:
            raise ValueError(problem)
        self.cfg = self.cfg.model_copy(update={"trajectory": {**self.cfg.trajectory, dof: spec}})
        if ref is not None:
            self.refs[i] = ref

    def _spec_problem(self, i: int, spec: TrajectorySpec, now: float) -> str | None:
        """What the envelope refuses in ``spec`` before it is known where DOF ``i`` will start
        it: the trajectory itself (a hold at its setpoint, a move from rest at its target, a
        sinusoid about its offset), or None when that needs the start (no setpoint or offset)."""
        anchor = getattr(spec, "setpoint", None)
        if anchor is None:
            anchor = getattr(spec, "target", None)
        if anchor is None:
            anchor = getattr(spec, "offset", None)
        if anchor is None:
            return None
        try:
            ref = self._reference(i, spec, float(anchor), 0.0, 0.0, now, Join.DIRECT)
        except (ArithmeticError, ValueError) as e:
            return f"no reference follows it ({e})"
        return self._reference_problem(i, ref, now)

    def hold_station(self, now: float) -> None:
        """Every enabled DOF stops smoothly (within the move limits) and holds where it stops.

        Raises:
            ValueError: a stop that cannot be reached; nothing is changed.
        """
        if self.trial is not None:
            self._finish_trial(now, "station held")
        new = {int(i): self._stop_reference(int(i), now) for i in np.flatnonzero(self.enabled)}
        for i, ref in new.items():
            self.refs[i] = ref

    def set_psi(self, dof: str, psi: Sequence[float]) -> None:
        """Set the adaptive estimates Ψ̂ = [m, d_q, d_l, b] of ``dof``.

        Raises:
            ValueError: an entry outside its physical range (``RovdConfig.psi_bounds``) or not
                finite; the message names it and nothing is changed.
        """
        problem = self.cfg.psi_problem(dof, psi)
        if problem is not None:
            raise ValueError(f"{dof}: {problem}")
        self.controller.psi[DOFS.index(dof)] = np.asarray(psi, dtype=float)

    # ---- identification trials (paper §II; rovd.control.excitation) ----------------------

    def set_identify_mode(self, on: bool, now: float) -> None:
        """Allow identification trials, or not; turning it off ends a trial under way (its DOF
        holds station). A fault turns it off.

        Raises:
            ValueError: turned on in fault, or with no profile configured.
        """
        if on and self.mode is Mode.FAULT:
            raise ValueError(f"in fault ({self.reason}); reset first")
        if on and not self.cfg.identify.profiles:
            raise ValueError("no identification profiles configured ([identify.profiles.NAME])")
        if not on and self.trial is not None:
            self._finish_trial(now, "identification mode turned off")
        if on != self.identify_mode:
            self._event(logging.INFO, f"identification mode {'on' if on else 'off'}")
        self.identify_mode = on

    def start_trial(self, dof: str, profile: str, state: State, now: float) -> Trial:
        """Start identification profile ``profile`` on ``dof``: a thrust profile sets its
        controller aside (open loop), a chirp gives it the chirp to track; every other enabled
        DOF holds station. The trial ends at its duration (the DOF then holds station where it
        is), or early at zero thrust on the DOF (disabled) when it leaves the trial's envelope.

        Raises:
            RuntimeError: identification mode off, the DOF not enabled or its state invalid,
                its reference moving, or a trial already running.
            ValueError: see ``rovd.control.excitation.plan_trial``; nothing is changed.
        """
        i = DOFS.index(dof)
        if not self.identify_mode:
            raise RuntimeError("identification mode is off: turn it on first (identify-mode on)")
        if self.trial is not None:
            raise RuntimeError(f"a trial is running on {self.trial.dof} ({self.trial.name!r})")
        if self.mode is not Mode.ACTIVE or not self.enabled[i]:
            raise RuntimeError(f"{dof} is not enabled: a trial starts from station keeping")
        if not bool(state.valid[i]):
            raise RuntimeError(f"{dof}: state not valid (sensor stale)")
        r = self.refs[i].sample(now)  # type: ignore[union-attr]
        if abs(float(r.v)) > 1e-9:
            raise RuntimeError(f"{dof} is moving on its trajectory: hold station first")
        x0, v0 = float(state.x[i]), float(state.v[i])
        trial = plan_trial(self.cfg, dof, profile, x0, float(r.x), now)
        problem = trial.envelope_problem(x0, v0)
        if problem is not None:
            raise RuntimeError(f"already outside the trial's envelope: {problem}")
        self.hold_station(now)  # the other DOFs keep station under their controllers
        self.refs[i] = Hold(x0) if trial.reference is None else trial.reference
        self.trial = trial
        self._trial_state = (x0, float(state.x_dot[i]))
        self._event(
            logging.INFO,
            f"identification {dof} {profile!r} ({trial.profile.kind}) started for "
            f"{trial.profile.duration_s:g} s",
        )
        return trial

    def stop_trial(self, dof: str, now: float) -> None:
        """End the trial on ``dof`` now; the DOF holds station where it is.

        Raises:
            RuntimeError: no trial running on ``dof``.
        """
        if self.trial is None or self.trial.dof != dof:
            raise RuntimeError(f"no identification trial running on {dof}")
        self._finish_trial(now, "stopped by operator")

    def identification_status(self) -> dict[str, Any]:
        """Identification mode, the trial under way (or None) and the profiles configured."""
        t = self.trial
        return {
            "mode": self.identify_mode,
            "trial": None if t is None else t.describe(),
            "profiles": sorted(self.cfg.identify.profiles),
        }

    def _trial_tick(self, now: float, state: State) -> None:
        """The trial's rules at ``now``: it ends with its DOF (disabled, or the vehicle not
        active), early at zero thrust when the DOF leaves its envelope, or at its duration."""
        t = self.trial
        assert t is not None
        i = t.index
        self._trial_state = (float(state.x[i]), float(state.x_dot[i]))
        if self.mode is not Mode.ACTIVE or not self.enabled[i]:
            self._end_identification(f"{t.dof} disabled ({self.reason})", keep_mode=True)
            return
        problem = t.envelope_problem(float(state.x[i]), float(state.v[i]))
        if problem is not None:
            self.trial = None
            self._event(
                logging.WARNING,
                f"identification {t.dof} {t.name!r} ended early: {problem}; zero thrust on {t.dof}",
            )
            self.disable([t.dof], f"identification envelope: {problem}")
        elif t.over(now):
            self._finish_trial(now, f"done after {t.profile.duration_s:g} s")

    def _finish_trial(self, now: float, why: str) -> None:
        """End the trial; its DOF goes back to its controller, holding where it is (bumpless
        from its state after open loop, from the chirp's reference after a chirp)."""
        t = self.trial
        assert t is not None
        self.trial = None
        i = t.index
        if self.enabled[i]:
            ref = self.refs[i].sample(now)  # type: ignore[union-attr]
            if t.open_loop:
                (x0, v0), a0, join = self._trial_state, 0.0, Join.STATE
            else:
                x0, v0, a0, join = float(ref.x), float(ref.v), float(ref.a), Join.REFERENCE
            self.refs[i] = self._reference(i, HoldSpec(kind="hold"), x0, v0, a0, now, join)
        self._event(logging.INFO, f"identification {t.dof} {t.name!r} ended: {why}")

    def _end_identification(self, why: str, keep_mode: bool = False) -> None:
        """The trial (if any) ends without handing its DOF back; identification mode off."""
        if self.trial is not None:
            t, self.trial = self.trial, None
            self._event(logging.WARNING, f"identification {t.dof} {t.name!r} ended: {why}")
        if not keep_mode and self.identify_mode:
            self.identify_mode = False
            self._event(logging.INFO, "identification mode off")

    def checkpoint(self) -> Checkpoint:
        """The control state (mode, enables, references, controller, estimates, ramps, cfg)
        now, for ``restore``: a command that fails half-way is undone with it."""
        ctl = self.controller
        return Checkpoint(
            {k: _copy(v) for k, v in vars(self).items() if k not in ("controller", "events")},
            {k: _copy(v) for k, v in vars(ctl).items()},
            len(self.events),
        )

    def restore(self, cp: Checkpoint) -> None:
        """Back to ``cp``; the events logged since are dropped (nothing to log of a change
        undone)."""
        events = self.events[: cp.events]
        vars(self).update({k: _copy(v) for k, v in cp.core.items()})
        self.events = events
        vars(self.controller).clear()
        vars(self.controller).update({k: _copy(v) for k, v in cp.controller.items()})

    def _dof_cfg_with(self, dof: str, **changes: Any) -> DofControl:
        """``control.dof.<dof>`` with ``changes``, validated.

        Raises:
            ValueError: a value the config would refuse, named.
        """
        old = self.cfg.control.dof[dof]  # type: ignore[index]
        try:
            return DofControl.model_validate({**old.model_dump(), **changes})
        except ValidationError as e:
            where, why = validation_problems(e, f"control.dof.{dof}")[0]
            raise ValueError(f"{where}: {why}") from None

    def _store_dof_cfg(self, dof: str, new: DofControl) -> None:
        """Keep ``cfg`` (what ``config`` reports) in step with a change made while running."""
        dofs = {**self.cfg.control.dof, dof: new}
        control = self.cfg.control.model_copy(update={"dof": dofs})
        self.cfg = self.cfg.model_copy(update={"control": control})


class GainsOutsideRegion(ValueError):
    """Gains refused by the stability region: ``dof``, the ``bound`` broken
    (``rovd.control.stability.Bound``) and ``limits``, the largest kp and kd at the DOF's
    configured gains (what the operator may ask instead)."""

    def __init__(self, dof: str, bound: Any, where: str, cfg: RovdConfig):
        from rovd.control.stability import config_limits

        self.dof, self.bound = dof, bound
        self.limits = config_limits(cfg, dof)
        super().__init__(
            f"{dof}{where}: outside the stability region ({bound.name}): {bound.message}"
        )


def _area_name(i: int) -> str:
    """What bounds world coordinate ``i`` (0..2) in the envelope, for a reason."""
    return "the depth band" if i == 2 else f"the box's {DOFS[i]} range"


def _open_loop(out: ControlOutput, i: int, thrust: float) -> ControlOutput:
    """``out`` with DOF ``i``'s τ replaced by an open-loop thrust (all of it feedforward)."""
    tau, ff, p, d = (np.array(a, dtype=float) for a in (out.tau, out.tau_ff, out.tau_p, out.tau_d))
    tau[i], ff[i], p[i], d[i] = thrust, thrust, 0.0, 0.0
    return replace(out, tau=tau, tau_ff=ff, tau_p=p, tau_d=d)


def _copy(v: Any) -> Any:
    """A copy deep enough that an in-place change to the original does not reach it; immutable
    values (the frozen config, references, numbers, ramps) are shared."""
    if isinstance(v, np.ndarray):
        return v.copy()
    if isinstance(v, list | dict | set):
        return copy.copy(v)
    return v


def _floats(a: Any) -> list[float]:
    """Four numbers as Python floats (``tolist`` for an array: one call, the same values)."""
    return a.tolist() if isinstance(a, np.ndarray) else [float(e) for e in a]


def _bools(a: Any) -> list[bool]:
    """Four flags as Python bools."""
    return a.tolist() if isinstance(a, np.ndarray) else [bool(e) for e in a]
