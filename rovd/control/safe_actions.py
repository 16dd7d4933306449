"""The supervisor's actions after a soft fault, flown on the per-DOF references.

A soft fault leaves the thrusters sound (``daemon.failsafe``, ``docs/RELIABILITY.md``), so each
DOF is given an action instead of zero current: ``hold`` (stop smoothly and hold where it
stops), ``return`` (back inside the envelope's box or band), ``ascend`` (heave to the safe
depth, closed loop) or, for heave without its state, ``ascend (open loop)`` / ``neutral (open
loop)``: the force of eq. (3) flown open loop (``rovd.control.safe_state.OpenLoopAscent``).
``SafeActions`` keeps each DOF's action and open-loop force and flies them on the references of
``rovd.control.commands``; the supervisor (``rovd.control.supervisor``) decides when, and is
told through ``fault`` and ``enter_safe`` what came of it.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Sequence
from typing import ClassVar

import numpy as np

from rovd import DOFS
from rovd.config import HoldSpec, RovdConfig
from rovd.control.commands import Commands, State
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


class SafeActions:
    """Each DOF's safe action (None: the operator's reference) and open-loop force."""

    # Not state of its own for a checkpoint: the fixed config sections, the other parts and the
    # supervisor's two callbacks.
    LINKS: ClassVar[tuple[str, ...]] = (
        "cfg",
        "commands",
        "saturation",
        "events",
        "fault",
        "enter_safe",
    )

    def __init__(
        self,
        cfg: RovdConfig,
        commands: Commands,
        saturation: SaturationWatch,
        events: list[tuple[int, str]],
        fault: Callable[[str], None],
        enter_safe: Callable[[str], None],
    ):
        """``cfg``: its ``daemon`` and ``vehicle`` sections (no command changes them);
        ``fault(why)``: zero current, latched; ``enter_safe(why)``: the safe mode, latched."""
        self.cfg = cfg
        self.commands = commands
        self.saturation = saturation
        self.events = events
        self.fault = fault
        self.enter_safe = enter_safe
        # The action flying each DOF after a soft fault (None: the operator's reference), and
        # the force of a DOF flown open loop (no state to close the loop on).
        self.safe: list[str | None] = [None] * 4
        self.open_loop: list[float | None] = [None] * 4
        self._ascent: OpenLoopAscent | None = None  # heave's open-loop ascent under way
        # Each DOF's last valid position and world rate (an open-loop ascent starts there).
        self._last_x = [math.nan] * 4
        self._last_v = [math.nan] * 4

    def thrusting_any(self) -> bool:
        """Some DOF gets force: enabled under its law, or flown open loop."""
        return bool(self.commands.enabled.any()) or any(f is not None for f in self.open_loop)

    def clear(self) -> None:
        """No action on any DOF (a fault: zero current everywhere)."""
        self.safe = [None] * 4
        self.open_loop = [None] * 4
        self._ascent = None

    def released(self, idx: Iterable[int]) -> None:
        """The DOFs of ``idx`` are the operator's again (enabled or taken out): no action,
        no open-loop force on them."""
        idx = list(idx)
        for i in idx:
            self.safe[i] = None
            self.open_loop[i] = None
        if 2 in idx:
            self._ascent = None

    def remember(self, i: int, x: float, x_dot: float) -> None:
        """DOF ``i``'s last valid position and world rate."""
        self._last_x[i], self._last_v[i] = x, x_dot

    def lose(self, now: float, lost: dict[int, str]) -> None:
        """Enabled DOFs that can no longer be flown closed loop: each out, and its class's
        action (``safe_state.LOST_CLASS``): x3 ascends open loop, a position or heading class
        set to "ascend" sends depth up; "stop" on any: fault."""
        failsafe = self.cfg.daemon.failsafe
        for i, why in lost.items():
            fault_class = LOST_CLASS[i]
            if getattr(failsafe, fault_class) == "stop":
                self.fault(f"{DOFS[i]}: {why} (daemon.failsafe.{fault_class} = stop)")
                return
        ascend = False
        for i, why in lost.items():
            self.commands.release((i,))
            self.safe[i] = None
            self.saturation.restart(i)
            self.events.append((logging.WARNING, f"{DOFS[i]} disabled: {why}"))
            ascend = ascend or (i != 2 and getattr(failsafe, LOST_CLASS[i]) == "ascend")
        if 2 in lost:
            self._fly_open_loop(now, lost[2])
        elif ascend and self.commands.enabled[2]:
            self.ascend(now, "; ".join(f"{DOFS[i]}: {w}" for i, w in lost.items()))
        if not self.thrusting_any():
            whys = "; ".join(f"{DOFS[i]}: {w}" for i, w in lost.items())
            self.fault(f"no DOF left with a valid state ({whys})")

    def _fly_open_loop(self, now: float, why: str) -> None:
        """Heave without its state (``depth_lost``): "ascend", the open-loop ascent of
        ``safe_state.OpenLoopAscent`` from the last depth and heave velocity known (braked at
        the move limit, risen at ``ascent_rate`` to the safe depth, then the buoyancy
        cancelled), or "neutral", the buoyancy cancelled at once."""
        failsafe, env = self.cfg.daemon.failsafe, self.cfg.daemon.envelope
        psi = self.cfg.vehicle.model["x3"].psi  # type: ignore[index]
        if failsafe.depth_lost == "neutral":
            self.open_loop[2], self.safe[2] = steady_force(psi, 0.0), NEUTRAL
            self._ascent = None
            self.enter_safe(f"x3: {why}: buoyancy cancelled open loop")
            return
        # From the last depth known, or, never known, from the deepest the band allows.
        depth = self._last_x[2] if math.isfinite(self._last_x[2]) else env.bounds(2)[1]
        a_max = self.cfg.daemon.move_a_max[2]
        plan = OpenLoopAscent.plan(
            now,
            depth,
            self._last_v[2],
            failsafe.safe_depth_in(env),
            failsafe.ascent_rate,
            a_max,
            psi,
        )
        self._ascent = plan
        self.open_loop[2], self.safe[2] = plan.force(now), ASCEND_OPEN
        self.enter_safe(
            f"x3: {why}: ascending open loop at {failsafe.ascent_rate:g} m/s for "
            f"{plan.t_end - now:.0f} s (from {depth:.2f} m)"
        )

    def open_loop_tick(self, now: float, state: State, valid: list[bool]) -> None:
        """An open-loop ascent's force at ``now``, the buoyancy cancelled when it is over; a
        heave whose state is valid again goes on closed loop (the same ascent, from the
        measured state)."""
        if self.open_loop[2] is None:
            return
        if valid[2]:
            self.open_loop[2], self._ascent = None, None
            self.ascend(now, "x3 state valid again: the ascent goes on closed loop", state)
            return
        plan = self._ascent
        if plan is None:
            return
        self.open_loop[2] = plan.force(now)
        if now >= plan.t_end:
            self._ascent, self.safe[2] = None, NEUTRAL
            self.events.append((logging.WARNING, "x3: open-loop ascent over: buoyancy cancelled"))

    def ascend(self, now: float, why: str, state: State | None = None) -> None:
        """x3 to the safe depth at ``ascent_rate`` and held there; from its reference, or from
        ``state`` (bumpless) when it was not under its law; every other DOF holds."""
        failsafe, env = self.cfg.daemon.failsafe, self.cfg.daemon.envelope
        commands = self.commands
        target = failsafe.safe_depth_in(env)
        limits = Limits(failsafe.ascent_rate, self.cfg.daemon.move_a_max[2])
        spec = HoldSpec(kind="hold", setpoint=target)
        if state is not None or not commands.enabled[2]:
            assert state is not None
            x0, v0 = float(state.x[2]), float(state.x_dot[2])
            ref = build_reference(spec, x0, v0, 0.0, limits, now, join=Join.STATE)
        else:
            sampled = commands.refs[2].sample(now)  # type: ignore[union-attr]
            x0, v0, a0 = float(sampled.x), float(sampled.v), float(sampled.a)
            ref = build_reference(spec, x0, v0, a0, limits, now)
        self._hold_others(now, keep=(2,))
        commands.refs[2], commands.enabled[2], self.safe[2] = ref, True, ASCEND
        self.enter_safe(f"{why}: ascending to {target:g} m at {failsafe.ascent_rate:g} m/s")

    def return_inside(self, now: float, i: int, why: str, x: float, x_dot: float) -> None:
        """DOF ``i``, at ``x`` moving at ``x_dot`` outside the box or band (``why``), back to
        ``return_margin`` inside it, bumpless from its state; every other DOF holds."""
        failsafe, commands = self.cfg.daemon.failsafe, self.commands
        lo, hi = self.cfg.daemon.envelope.bounds(i)
        target = return_target(commands.stop_point(i, x, x_dot), lo, hi, failsafe.return_margin)
        spec = HoldSpec(kind="hold", setpoint=target)
        limits = commands.limits(i)
        ref = build_reference(spec, x, x_dot, 0.0, limits, now, join=Join.STATE)
        self._hold_others(now, keep=(i,))
        commands.refs[i], commands.enabled[i], self.safe[i] = ref, True, RETURN
        self.saturation.restart(i)
        self.enter_safe(f"{why}: returning to {target:.2f} m")

    def cannot_follow(self, now: float, state: State, i: int, why: str, action: str) -> None:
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
            self.lose(now, {i: f"cannot hold ({why})"})
            return
        commands = self.commands
        x0, v0 = float(state.x[i]), float(state.x_dot[i])
        spec = HoldSpec(kind="hold")
        commands.refs[i] = commands.reference(i, spec, x0, v0, 0.0, now, Join.STATE)
        self.safe[i] = HOLD
        self._hold_others(now, keep=(i,))
        if action == "ascend" and i != 2 and commands.enabled[2]:
            self.ascend(now, why)
        else:
            self.enter_safe(f"{why}: holding station")

    def _hold_others(self, now: float, keep: Sequence[int]) -> None:
        """Every enabled DOF not in ``keep`` and not already in a safe action stops smoothly
        (from its reference, within the move limits) and holds where it stops."""
        commands = self.commands
        for i in np.flatnonzero(commands.enabled):
            if i in keep or self.safe[i] is not None:
                continue
            commands.refs[i] = commands.stop_reference(int(i), now)
            self.safe[i] = HOLD
