"""The supervisor: the operating mode, the failsafes, and what may thrust.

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

1-3 are :meth:`Supervisor.check_inputs`, 4-5 :meth:`Supervisor.check_output` and
:meth:`Supervisor.check_saturation` (the allocation's own in ``rovd.control.core``). Every
failsafe is an event at WARNING. The safe states' forces and targets are
``rovd.control.safe_state``'s; the supervisor flies them on the per-DOF references of
``rovd.control.commands``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from enum import StrEnum
from typing import Any, ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray

from rovd import DOFS
from rovd.config import HoldSpec, RovdConfig
from rovd.control.commands import Commands
from rovd.control.controllers import ControlOutput
from rovd.control.envelope import area_name, excess, horizon
from rovd.control.references import Join, Limits, build_reference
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
from rovd.control.saturation import SaturationWatch

Array = NDArray[np.float64]
Events = list[tuple[int, str]]  # (logging level, line), for the daemon's log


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


def as_floats(a: Any) -> list[float]:
    """Four numbers as Python floats (``tolist`` for an array: one call, the same values)."""
    return a.tolist() if isinstance(a, np.ndarray) else [float(e) for e in a]


def as_bools(a: Any) -> list[bool]:
    """Four flags as Python bools."""
    return a.tolist() if isinstance(a, np.ndarray) else [bool(e) for e in a]


class Supervisor:
    """The mode and the failsafes of one vehicle; the safe states flown on ``commands``."""

    # Not state of its own for a checkpoint: the fixed config sections and the other parts.
    LINKS: ClassVar[tuple[str, ...]] = ("cfg", "commands", "saturation", "events", "on_takeover")

    def __init__(
        self,
        cfg: RovdConfig,
        commands: Commands,
        saturation: SaturationWatch,
        events: Events,
        on_takeover: Callable[[str], None],
    ):
        """``cfg``: its ``daemon`` and ``vehicle`` sections (no command changes them);
        ``on_takeover(why)``: called when a fault or a safe state takes the vehicle from the
        operator (an identification trial ends)."""
        self.cfg = cfg
        self.commands = commands
        self.saturation = saturation
        # Every failsafe at WARNING, so ``journalctl -p warning`` shows them all.
        self.events = events
        self.on_takeover = on_takeover
        self.mode = Mode.OFF
        self.reason = "not enabled"
        # The supervisor's action flying each DOF after a soft fault (None: the operator's
        # reference), and the force of a DOF flown open loop (no state to close the loop on).
        self.safe: list[str | None] = [None] * 4
        self.open_loop: list[float | None] = [None] * 4
        self._ascent: OpenLoopAscent | None = None  # heave's open-loop ascent under way
        # Each DOF's last valid position and world rate (an open-loop ascent starts there).
        self._last_x = [math.nan] * 4
        self._last_v = [math.nan] * 4
        # DOF -> why it may not thrust (the daemon's thrust-direction check), as of the last step
        self.dof_faults: dict[str, str] = {}

    # ---- modes ----------------------------------------------------------------------------

    def thrusting_any(self) -> bool:
        """Some DOF gets force: enabled under its law, or flown open loop."""
        return bool(self.commands.enabled.any()) or any(f is not None for f in self.open_loop)

    def set_mode(self, mode: Mode, reason: str) -> None:
        self.mode, self.reason = mode, reason
        hard = mode is Mode.FAULT or mode is Mode.SAFE
        self.event(logging.WARNING if hard else logging.INFO, f"{mode.value}: {reason}")

    def event(self, level: int, line: str) -> None:
        self.events.append((level, line))

    def fault(self, reason: str) -> None:
        """Trip the failsafe: everything disabled, zero current, ``reason`` kept until reset."""
        self.commands.release(range(4))
        self.safe = [None] * 4
        self.open_loop = [None] * 4
        self._ascent = None
        self.on_takeover(f"fault: {reason}")
        if self.mode is not Mode.FAULT:
            self.set_mode(Mode.FAULT, reason)

    def reset(self) -> None:
        """Acknowledge a fault (to off) or a safe state (to active: the DOFs the supervisor
        flies closed loop are the operator's again, where their references are; a DOF flown
        open loop stays so until it is enabled)."""
        if self.mode is Mode.FAULT:
            self.set_mode(Mode.OFF, "reset")
        elif self.mode is Mode.SAFE:
            for i in range(4):
                if self.commands.enabled[i]:
                    self.safe[i] = None
            self.saturation.restart_all()
            if self.thrusting_any():
                left = [f"{DOFS[i]} {a}" for i, a in enumerate(self.safe) if a is not None]
                why = "reset from the safe state" + (
                    f" ({', '.join(left)} goes on)" if left else ""
                )
                self.set_mode(Mode.ACTIVE, why)
            else:
                self.set_mode(Mode.OFF, "reset")

    def check_enable(self, dofs: Iterable[str], state: State) -> list[int]:
        """The indices of ``dofs``, when they may be enabled from ``state``.

        Raises:
            RuntimeError: in fault or in a safe state (``reset()`` first), a DOF's state is
                invalid, or the thrust check doubts it.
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
        return idx

    def check_enable_area(self, idx: Sequence[int], state: State, now: float) -> None:
        """Refuse an enable that the area failsafe would act on at its next tick: a position
        outside the box or band that no enabled DOF's reference brings back.

        Raises:
            RuntimeError: saying which DOF to enable too.
        """
        x, xd, valid = as_floats(state.x), as_floats(state.x_dot), as_bools(state.valid)
        outside = self._outside_unreturned(x, xd, valid, now, set(idx))
        if outside is not None:
            j, why = outside
            raise RuntimeError(
                f"cannot enable {','.join(DOFS[i] for i in idx)}: {why}, and nothing brings it "
                f"back: enable {DOFS[j]} too, with a trajectory back inside "
                f"(traj {DOFS[j]} move ...)"
            )

    def engaged(self, new: Iterable[int], state: State, idx: Sequence[int]) -> None:
        """The DOFs ``new`` were enabled (of those asked, ``idx``): a DOF flown open loop by a
        safe state is under its law again; the mode is active."""
        for i in new:
            self.open_loop[i] = None
            self.safe[i] = None
            if i == 2:
                self._ascent = None
            self._last_x[i], self._last_v[i] = float(state.x[i]), float(state.x_dot[i])
        if self.commands.enabled.any():
            self.set_mode(Mode.ACTIVE, "enabled " + ",".join(DOFS[i] for i in idx))

    def released(self, idx: Iterable[int], reason: str) -> None:
        """The DOFs of ``idx`` were taken out: no safe action on them; off when nothing
        thrusts any more."""
        idx = list(idx)
        for i in idx:
            self.safe[i] = None
            self.open_loop[i] = None
        if 2 in idx:
            self._ascent = None
        if self.mode.thrusting and not self.thrusting_any():
            self.set_mode(Mode.OFF, reason)

    def _enter_safe(self, reason: str) -> None:
        """A soft fault's safe state is flown: mode SAFE (latched until reset) with the reason;
        an identification trial ends (its profile is no part of a safe state)."""
        self.on_takeover(f"safe state: {reason}")
        if self.mode is Mode.SAFE:
            self.event(logging.WARNING, f"safe: {reason}")
        else:
            self.set_mode(Mode.SAFE, reason)

    # ---- failsafes 1-3: the tick's inputs -------------------------------------------------

    def check_inputs(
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
        if dof_faults or self.dof_faults:
            self.dof_faults = dict(dof_faults)
        d = self.cfg.daemon
        # A stall first: it is the cause when the amplifiers' own watchdogs then drop out.
        if lateness > d.overrun_limit_s:
            self.fault(f"loop overrun: tick {lateness * 1e3:.1f} ms late")
        if amplifier_faults:
            self.fault("; ".join(amplifier_faults))
        if not self.mode.thrusting:
            return
        x, valid = as_floats(state.x), as_bools(state.valid)
        xd = as_floats(state.x_dot)
        for i in range(4):
            if valid[i]:
                self._last_x[i], self._last_v[i] = x[i], xd[i]
        enabled = self.commands.enabled.tolist()
        lost = {}
        for i in range(4):
            if enabled[i] and DOFS[i] in dof_faults:
                lost[i] = dof_faults[DOFS[i]]
            elif enabled[i] and not valid[i]:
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
            self.commands.release((i,))
            self.safe[i] = None
            self.saturation.restart(i)
            self.event(logging.WARNING, f"{DOFS[i]} disabled: {why}")
            ascend = ascend or (i != 2 and getattr(fs, LOST_CLASS[i]) == "ascend")
        if 2 in lost:
            self._fly_open_loop(now, lost[2])
        elif ascend and self.commands.enabled[2]:
            self._ascend(now, "; ".join(f"{DOFS[i]}: {w}" for i, w in lost.items()))
        if not self.thrusting_any():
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
            self.event(logging.WARNING, "x3: open-loop ascent over: buoyancy cancelled")

    def _ascend(self, now: float, why: str, state: State | None = None) -> None:
        """x3 to the safe depth at ``ascent_rate`` and held there; from its reference, or from
        ``state`` (bumpless) when it was not under its law; every other DOF holds."""
        fs, env = self.cfg.daemon.failsafe, self.cfg.daemon.envelope
        commands = self.commands
        target = fs.safe_depth_in(env)
        limits = Limits(fs.ascent_rate, self.cfg.daemon.move_a_max[2])
        spec = HoldSpec(kind="hold", setpoint=target)
        if state is not None or not commands.enabled[2]:
            assert state is not None
            x0, v0 = float(state.x[2]), float(state.x_dot[2])
            ref = build_reference(spec, x0, v0, 0.0, limits, now, join=Join.STATE)
        else:
            r = commands.refs[2].sample(now)  # type: ignore[union-attr]
            ref = build_reference(spec, float(r.x), float(r.v), float(r.a), limits, now)
        self._hold_others(now, keep=(2,))
        commands.refs[2], commands.enabled[2], self.safe[2] = ref, True, ASCEND
        self._enter_safe(f"{why}: ascending to {target:g} m at {fs.ascent_rate:g} m/s")

    def _hold_others(self, now: float, keep: Sequence[int]) -> None:
        """Every enabled DOF not in ``keep`` and not already in a safe action stops smoothly
        (from its reference, within the move limits) and holds where it stops."""
        commands = self.commands
        for i in np.flatnonzero(commands.enabled):
            if i in keep or self.safe[i] is not None:
                continue
            commands.refs[i] = commands.stop_reference(int(i), now)
            self.safe[i] = HOLD

    def _check_area(
        self, now: float, state: State, x: list[float], xd: list[float], valid: list[bool]
    ) -> None:
        """Failsafe 3: a position outside the box or band that no reference brings back."""
        found = self._outside_unreturned(x, xd, valid, now, set())
        if found is None:
            return
        i, why = found
        fs, commands = self.cfg.daemon.failsafe, self.commands
        if fs.envelope == "stop":
            self.fault(why)
        elif fs.envelope == "ascend":
            self._ascend(now, why, state if not commands.enabled[2] else None)
        else:
            lo, hi = self.cfg.daemon.envelope.bounds(i)
            stop = commands.stop_point(i, x[i], xd[i])
            target = return_target(stop, lo, hi, fs.return_margin)
            spec = HoldSpec(kind="hold", setpoint=target)
            limits = commands.limits(i)
            ref = build_reference(spec, x[i], xd[i], 0.0, limits, now, join=Join.STATE)
            self._hold_others(now, keep=(i,))
            commands.refs[i], commands.enabled[i], self.safe[i] = ref, True, RETURN
            self.saturation.restart(i)
            self._enter_safe(f"{why}: returning to {target:.2f} m")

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
        env, enabled = self.cfg.daemon.envelope, self.commands.enabled.tolist()
        for i in (2, 0, 1):
            lo, hi = env.bounds(i)
            if not valid[i] or i in enabling or (lo == -math.inf and hi == math.inf):
                continue
            if enabled[i]:
                if excess(x[i], lo, hi) <= 0.0 or self.safe[i] in (RETURN, ASCEND):
                    continue
                ref = self.commands.refs[i]
                r_now = ref.sample(now)  # type: ignore[union-attr]
                r_end = ref.sample(now + horizon(ref, now))  # type: ignore[union-attr, arg-type]
                if excess(float(r_now.x), lo, hi) <= 0.0 or excess(float(r_end.x), lo, hi) <= 0.0:
                    continue
                at = x[i]
            else:
                at = self.commands.stop_point(i, x[i], xd[i])
                if excess(at, lo, hi) <= 0.0:
                    continue
            where = f"{x[i]:.2f} m" if at == x[i] else f"{x[i]:.2f} m (stopping at {at:.2f} m)"
            return i, f"{DOFS[i]} at {where} is outside {area_name(i)} [{lo:g}, {hi:g}] m"
        return None

    # ---- failsafes 4-5: the control law's output ------------------------------------------

    def check_output(self, now: float, state: State, out: ControlOutput) -> None:
        """Failsafes 4 and 5 on the control law's output: non-finite input or estimate,
        tracking error beyond the envelope."""
        if self.mode.thrusting:
            enabled, ok = self.commands.enabled.tolist(), out.valid.tolist()
            bad = [DOFS[i] for i in range(4) if enabled[i] and not ok[i]]
            if bad:
                self.fault(f"non-finite state or reference in {', '.join(bad)}")
        if self.mode.thrusting:
            breach = tracking_breach(self.cfg, self.commands.enabled.tolist(), out)
            if breach is not None:
                i, why = breach
                self._cannot_follow(now, state, i, why, self.cfg.daemon.failsafe.tracking)
        if self.mode.thrusting:
            psi = self.commands.controller.psi
            rows, enabled = psi.tolist(), self.commands.enabled.tolist()
            bad = [DOFS[i] for i in range(4) if enabled[i] and not all(map(math.isfinite, rows[i]))]
            if bad:  # it would make τ NaN next
                self.fault(f"non-finite estimate in {', '.join(bad)}: " + np.array2string(psi))

    def check_saturation(self, now: float, state: State, saturated: NDArray[np.bool_]) -> None:
        """Saturation's clocks on this tick's saturated DOFs; saturation without a break for
        too long -> the ``saturation`` failsafe."""
        long = self.saturation.update(now, saturated)
        if long is not None:
            i, why = long
            self._cannot_follow(now, state, i, why, self.cfg.daemon.failsafe.saturation)

    def _cannot_follow(self, now: float, state: State, i: int, why: str, action: str) -> None:
        """DOF ``i`` does not follow its reference (``why``): the class's ``action``. "hold":
        every DOF stops and holds, ``i`` from where the vehicle is (bumpless from its state, so
        its error starts again at zero); "ascend": the same with depth going up; "stop":
        fault. A DOF that fails while already in a safe action cannot be held at all: it is
        taken out (x3 to the open-loop ascent)."""
        if action == "stop":
            self.fault(why)
            return
        self.saturation.restart(i)
        if self.safe[i] is not None:
            self._lose(now, {i: f"cannot hold ({why})"})
            return
        commands = self.commands
        x0, v0 = float(state.x[i]), float(state.x_dot[i])
        spec = HoldSpec(kind="hold")
        commands.refs[i] = commands.reference(i, spec, x0, v0, 0.0, now, Join.STATE)
        self.safe[i] = HOLD
        self._hold_others(now, keep=(i,))
        if action == "ascend" and i != 2 and commands.enabled[2]:
            self._ascend(now, why)
        else:
            self._enter_safe(f"{why}: holding station")


def tracking_breach(
    cfg: RovdConfig, enabled: list[bool], out: ControlOutput
) -> tuple[int, str] | None:
    """Failsafe 5's first DOF (of the ``enabled``) whose tracking error in ``out`` is beyond
    ``daemon.envelope``, and why, or None."""
    env = cfg.daemon.envelope
    dx, dv = out.dx.tolist(), out.dv.tolist()
    for i in (i for i in range(4) if enabled[i]):
        ex, ev = abs(dx[i]), abs(dv[i])
        ux, uv = ("rad", "rad/s") if i == 3 else ("m", "m/s")
        if ex > env.max_position_error[i]:
            lim = env.max_position_error[i]
            return i, f"{DOFS[i]} tracking error {ex:.2f} {ux} > {lim:g} {ux}"
        if ev > env.max_velocity_error[i]:
            lim = env.max_velocity_error[i]
            return i, f"{DOFS[i]} velocity error {ev:.2f} {uv} > {lim:g} {uv}"
    return None
