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
:meth:`Supervisor.check_saturation` (the allocation's own in ``rovd.control.forces``). Every
failsafe is an event at WARNING. The safe states' forces and targets are
``rovd.control.safe_state``'s; ``rovd.control.safe_actions`` flies them on the per-DOF
references of ``rovd.control.commands``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from enum import StrEnum
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from rovd import DOFS
from rovd.config import RovdConfig
from rovd.control.commands import Commands, State
from rovd.control.controllers import ControlOutput
from rovd.control.envelope import area_name, excess, horizon
from rovd.control.safe_actions import SafeActions
from rovd.control.safe_state import ASCEND, RETURN
from rovd.control.saturation import SaturationWatch


class Mode(StrEnum):
    OFF = "off"
    ACTIVE = "active"
    SAFE = "safe"
    FAULT = "fault"

    @property
    def thrusting(self) -> bool:
        """The thrusters get current in this mode."""
        return self is Mode.ACTIVE or self is Mode.SAFE


def as_floats(a: Any) -> list[float]:
    """Four numbers as Python floats (``tolist`` for an array: one call, the same values)."""
    return a.tolist() if isinstance(a, np.ndarray) else [float(e) for e in a]


def as_bools(a: Any) -> list[bool]:
    """Four flags as Python bools."""
    return a.tolist() if isinstance(a, np.ndarray) else [bool(e) for e in a]


class Supervisor:
    """The mode and the failsafes of one vehicle; the safe states flown by ``actions``."""

    # Not state of its own for a checkpoint: the fixed config sections and the other parts.
    LINKS: ClassVar[tuple[str, ...]] = (
        "cfg",
        "commands",
        "saturation",
        "actions",
        "events",
        "on_takeover",
    )

    def __init__(
        self,
        cfg: RovdConfig,
        commands: Commands,
        saturation: SaturationWatch,
        events: list[tuple[int, str]],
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
        self.actions = SafeActions(
            cfg, commands, saturation, events, fault=self.fault, enter_safe=self._enter_safe
        )
        self.mode = Mode.OFF
        self.reason = "not enabled"
        # DOF -> why it may not thrust (the daemon's thrust-direction check), as of the last step
        self.dof_faults: dict[str, str] = {}

    # ---- modes ----------------------------------------------------------------------------

    def set_mode(self, mode: Mode, reason: str) -> None:
        self.mode, self.reason = mode, reason
        hard = mode is Mode.FAULT or mode is Mode.SAFE
        self.event(logging.WARNING if hard else logging.INFO, f"{mode.value}: {reason}")

    def event(self, level: int, line: str) -> None:
        self.events.append((level, line))

    def fault(self, reason: str) -> None:
        """Trip the failsafe: everything disabled, zero current, ``reason`` kept until reset."""
        self.commands.release(range(4))
        self.actions.clear()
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
            safe = self.actions.safe
            for i in range(4):
                if self.commands.enabled[i]:
                    safe[i] = None
            self.saturation.restart_all()
            if self.actions.thrusting_any():
                left = [f"{DOFS[i]} {a}" for i, a in enumerate(safe) if a is not None]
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
            self.actions.released((i,))
            self.actions.remember(i, float(state.x[i]), float(state.x_dot[i]))
        if self.commands.enabled.any():
            self.set_mode(Mode.ACTIVE, "enabled " + ",".join(DOFS[i] for i in idx))

    def released(self, idx: Iterable[int], reason: str) -> None:
        """The DOFs of ``idx`` were taken out: no safe action on them; off when nothing
        thrusts any more."""
        self.actions.released(idx)
        if self.mode.thrusting and not self.actions.thrusting_any():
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
        # A stall first: it is the cause when the amplifiers' own watchdogs then drop out.
        if lateness > self.cfg.daemon.overrun_limit_s:
            self.fault(f"loop overrun: tick {lateness * 1e3:.1f} ms late")
        if amplifier_faults:
            self.fault("; ".join(amplifier_faults))
        if not self.mode.thrusting:
            return
        x, valid = as_floats(state.x), as_bools(state.valid)
        xd = as_floats(state.x_dot)
        for i in range(4):
            if valid[i]:
                self.actions.remember(i, x[i], xd[i])
        enabled = self.commands.enabled.tolist()
        lost = {}
        for i in range(4):
            if enabled[i] and DOFS[i] in dof_faults:
                lost[i] = dof_faults[DOFS[i]]
            elif enabled[i] and not valid[i]:
                lost[i] = self._why_invalid(DOFS[i], stale_sensors, suspect, state)
        if lost:
            self.actions.lose(now, lost)
        if self.mode.thrusting:
            self.actions.open_loop_tick(now, state, valid)
        if self.mode.thrusting:
            self._check_area(now, state, x, xd, valid)

    def _why_invalid(
        self, dof: str, stale: Sequence[str], suspect: Mapping[str, str], state: State
    ) -> str:
        """Why ``dof``'s state is not valid: the estimator's own reason when it gives one (a
        position σ above its bound), else its sensors (``daemon.depends_on``, else the
        estimation suite's) that are stale or suspect."""
        own = getattr(state, "why_invalid", None)
        if own and dof in own:
            return own[dof]
        given = self.cfg.daemon.depends_on
        sensors = given[dof] if dof in given else self.cfg.estimation.sources()[dof]
        why = [f"{s} suspect ({suspect[s]})" for s in sensors if s in suspect]
        why += [f"{s} stale" for s in sensors if s in stale]
        return ", ".join(why) or "invalid stale"

    def _check_area(
        self, now: float, state: State, x: list[float], xd: list[float], valid: list[bool]
    ) -> None:
        """Failsafe 3: a position outside the box or band that no reference brings back."""
        found = self._outside_unreturned(x, xd, valid, now, set())
        if found is None:
            return
        i, why = found
        action = self.cfg.daemon.failsafe.envelope
        if action == "stop":
            self.fault(why)
        elif action == "ascend":
            self.actions.ascend(now, why, state if not self.commands.enabled[2] else None)
        else:
            self.actions.return_inside(now, i, why, x[i], xd[i])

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
                if excess(x[i], lo, hi) <= 0.0 or self.actions.safe[i] in (RETURN, ASCEND):
                    continue
                ref = self.commands.refs[i]
                ref_now = ref.sample(now)  # type: ignore[union-attr]
                ref_end = ref.sample(now + horizon(ref, now))  # type: ignore[union-attr, arg-type]
                if (
                    excess(float(ref_now.x), lo, hi) <= 0.0
                    or excess(float(ref_end.x), lo, hi) <= 0.0
                ):
                    continue
                at = x[i]
            else:
                at = self.commands.stop_point(i, x[i], xd[i])
                if excess(at, lo, hi) <= 0.0:
                    continue
            where = f"{x[i]:.2f} m" if at == x[i] else f"{x[i]:.2f} m (stopping at {at:.2f} m)"
            return i, f"{DOFS[i]} at {where} is outside {area_name(i)} [{lo:g}, {hi:g}] m"
        return None

    def adaptation_frozen(self, now: float, state: State) -> list[bool]:
        """Per DOF, whether its estimates must not move on this tick: it is disabled, its state
        is invalid, it saturated less than ``adapt_hold_s`` ago (``rovd.control.saturation``),
        or a safe state is flown."""
        # Plain bools: four flags do not pay numpy's per-call overhead.
        hold = self.saturation.hold_until.tolist()
        # A safe state's motions are not the operator's to learn from, and its cause may be
        # in the estimates: nothing adapts until the operator has reset it.
        safe = self.mode is Mode.SAFE
        return [
            safe or not (enabled and valid) or now < held_until
            for enabled, valid, held_until in zip(
                self.commands.enabled.tolist(), as_bools(state.valid), hold, strict=True
            )
        ]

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
                self.actions.cannot_follow(now, state, i, why, self.cfg.daemon.failsafe.tracking)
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
            self.actions.cannot_follow(now, state, i, why, self.cfg.daemon.failsafe.saturation)


def tracking_breach(
    cfg: RovdConfig, enabled: list[bool], out: ControlOutput
) -> tuple[int, str] | None:
    """Failsafe 5's first DOF (of the ``enabled``) whose tracking error in ``out`` is beyond
    ``daemon.envelope``, and why, or None."""
    env = cfg.daemon.envelope
    dx, dv = out.dx.tolist(), out.dv.tolist()
    for i in (i for i in range(4) if enabled[i]):
        pos_error, vel_error = abs(dx[i]), abs(dv[i])
        pos_unit, vel_unit = ("rad", "rad/s") if i == 3 else ("m", "m/s")
        if pos_error > env.max_position_error[i]:
            limit = env.max_position_error[i]
            why = f"tracking error {pos_error:.2f} {pos_unit} > {limit:g} {pos_unit}"
            return i, f"{DOFS[i]} {why}"
        if vel_error > env.max_velocity_error[i]:
            limit = env.max_velocity_error[i]
            why = f"velocity error {vel_error:.2f} {vel_unit} > {limit:g} {vel_unit}"
            return i, f"{DOFS[i]} {why}"
    return None
