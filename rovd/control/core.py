"""One tick of the control loop, without I/O: state -> reference -> controllers -> allocation.

``ControlCore`` owns the operating mode, the per-DOF enables, the references and the failsafes;
the asyncio daemon (``rovd.runtime.daemon``) feeds it the estimator's state and the amplifiers'
health and sends what it returns. The same object runs against the bench in real time or lock-step.

Modes (thrusters get zero current in every mode but ACTIVE):

- ``off``: nothing enabled (the start state: thrusters off until enabled);
- ``active``: at least one DOF enabled and tracking;
- ``fault``: a failsafe tripped; latched until ``reset()``; the reason is kept.

Failsafes, checked every tick in this order:

1. an amplifier fault reported by the backend (lost, out of operation, not tracking its
   command, a foreign frame on the bus), or a loop overrun past ``daemon.overrun_limit_s``
   -> fault;
2. every position sensor (``daemon.position_sensors``) stale -> fault;
3. an enabled DOF whose state is invalid (a sensor it depends on is stale) -> that DOF is
   disabled (``stale_action = "zero"``: zero force, adaptation frozen); the others go on; if
   none is left, fault;
4. depth outside ``daemon.envelope``'s band while active -> fault;
5. a non-finite state, reference, estimate, force or current in an enabled DOF, or an
   allocation that fails -> fault; NaN never reaches an amplifier;
6. a tracking error beyond ``daemon.envelope`` in an enabled DOF, or a DOF saturated without a
   break for longer than ``envelope.max_saturated_s`` -> fault.

Every failsafe is an event at WARNING. Adaptation is projected onto the estimates' physical
ranges (``RovdConfig.psi_bounds``) and frozen in a DOF that is disabled, invalid, saturated on
this tick (the allocation runs first; a saturated tick's update is taken back) or saturated
less than ``adapt_hold_s`` ago: right after saturation the error still holds what the missing
force did, and adapting on it would blame the parameters for the actuators' limit.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from rovd import DOFS
from rovd.config import HoldSpec, MoveSpec, RovdConfig, SinusoidSpec, TrajectorySpec
from rovd.control.controllers import ControlOutput, Law, TrackingController
from rovd.control.factory import controller_from_config
from rovd.control.trajectory import Chain, Hold, Move, Reference, Sinusoid

Array = NDArray[np.float64]


class Mode(StrEnum):
    OFF = "off"
    ACTIVE = "active"
    FAULT = "fault"


class State(Protocol):
    """What the core needs of the estimator's ``VehicleState``."""

    x: Array  # world positions [x1, x2, x3, psi] [m, m, m, rad]
    v: Array  # body velocities [m/s, m/s, m/s, rad/s]
    valid: NDArray[np.bool_]
    x_dot: Array  # world-frame rates of x


class Allocating(Protocol):
    n: int

    def allocate(self, tau: Array): ...


def wrap(angle: float | Array) -> float | Array:
    """Angle into [-pi, pi)."""
    return (np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi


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
        self._zeros4 = np.zeros(4)
        # (logging level, line) per failsafe or mode change, for the log: every failsafe at
        # WARNING, so ``journalctl -p warning`` shows them all.
        self.events: list[tuple[int, str]] = []
        self._adapt_hold_s = np.array([self._hold_time(dof) for dof in DOFS])
        self._adapt_hold_until = np.full(4, -np.inf)
        self._sat_since = np.full(4, np.inf)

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

    # ---- operator actions ---------------------------------------------------------------

    def enable(self, dofs: Iterable[str], state: State, now: float) -> None:
        """Enable DOFs; each reference starts from the DOF's current state (bumpless).

        Raises:
            RuntimeError: in fault mode (``reset()`` first), or a DOF's state is invalid.
        """
        if self.mode is Mode.FAULT:
            raise RuntimeError(f"in fault ({self.reason}); reset first")
        idx = [DOFS.index(d) for d in dofs]
        bad = [DOFS[i] for i in idx if not bool(state.valid[i])]
        if bad:
            raise RuntimeError(f"cannot enable {', '.join(bad)}: state not valid (sensor stale)")
        for i in idx:
            if not self.enabled[i]:
                self.refs[i] = self._bumpless_reference(i, state, now)
                self.enabled[i] = True
        if self.enabled.any():
            self._set_mode(Mode.ACTIVE, "enabled " + ",".join(DOFS[i] for i in idx))

    def disable(self, dofs: Iterable[str] | None = None, reason: str = "disabled") -> None:
        idx = range(4) if dofs is None else [DOFS.index(d) for d in dofs]
        for i in idx:
            self.enabled[i] = False
            self.refs[i] = None
        if not self.enabled.any() and self.mode is Mode.ACTIVE:
            self._set_mode(Mode.OFF, reason)

    def fault(self, reason: str) -> None:
        """Trip the failsafe: everything disabled, zero current, ``reason`` kept until reset."""
        self.enabled[:] = False
        self.refs = [None] * 4
        if self.mode is not Mode.FAULT:
            self._set_mode(Mode.FAULT, reason)

    def reset(self) -> None:
        if self.mode is Mode.FAULT:
            self._set_mode(Mode.OFF, "reset")

    def _set_mode(self, mode: Mode, reason: str) -> None:
        self.mode, self.reason = mode, reason
        self._event(
            logging.WARNING if mode is Mode.FAULT else logging.INFO, f"{mode.value}: {reason}"
        )

    def _event(self, level: int, line: str) -> None:
        self.events.append((level, line))

    # ---- references ---------------------------------------------------------------------

    def _spec(self, i: int) -> TrajectorySpec:
        spec = self.cfg.trajectory.get(DOFS[i])  # type: ignore[call-overload]
        return HoldSpec(kind="hold") if spec is None else spec

    def _bumpless_reference(self, i: int, state: State, now: float) -> Reference:
        x0 = float(state.x[i])
        v0 = float(state.x_dot[i]) if math.isfinite(float(state.x_dot[i])) else 0.0
        vmax = self.cfg.daemon.move_v_max[i]
        amax = self.cfg.daemon.move_a_max[i]
        spec = self._spec(i)

        def approach(target: float, v1: float = 0.0, a1: float = 0.0) -> Move:
            if i == 3:  # the nearest equivalent heading
                target = x0 + float(wrap(target - x0))
            v_start = float(np.clip(v0, -vmax, vmax))
            return Move(x0, target, vmax, amax, t0=now, v0=v_start, v1=v1, a1=a1)

        if isinstance(spec, HoldSpec):
            return Hold(x0) if spec.setpoint is None else approach(spec.setpoint)
        if isinstance(spec, MoveSpec):
            return approach(spec.target)
        assert isinstance(spec, SinusoidSpec)
        centre = x0 if spec.offset is None else spec.offset
        start = centre + spec.amplitude * math.cos(spec.phase)
        # End the approach in the sinusoid's own start state (velocity and acceleration), so
        # the feedforward m*a_d does not step at the hand-over.
        v1 = -spec.amplitude * spec.omega * math.sin(spec.phase)
        a1 = -spec.amplitude * spec.omega**2 * math.cos(spec.phase)
        mv = approach(start, v1, a1)
        t1 = now + mv.duration
        offset = centre + (mv.target - start)  # keep the heading's winding from approach
        return Chain(mv, Sinusoid(spec.amplitude, spec.omega, offset, spec.phase, t1), t1)

    # ---- the tick -----------------------------------------------------------------------

    def step(
        self,
        now: float,
        dt: float,
        state: State,
        stale_sensors: Sequence[str] = (),
        amplifier_faults: Sequence[str] = (),
        lateness: float = 0.0,
    ) -> TickResult:
        """Decide this tick's currents from the state at ``now``; ``dt`` is the time since the
        previous tick (the controllers integrate their estimates over it). ``amplifier_faults``:
        the thruster backend's reasons to stop, each naming the amplifier and what was seen."""
        d = self.cfg.daemon
        # A stall first: it is the cause when the amplifiers' own watchdogs then drop out.
        if lateness > d.overrun_limit_s:
            self.fault(f"loop overrun: tick {lateness * 1e3:.1f} ms late")
        if amplifier_faults:
            self.fault("; ".join(amplifier_faults))
        elif self.mode is Mode.ACTIVE and all(s in stale_sensors for s in d.position_sensors):
            self.fault("all position sensors stale: " + ", ".join(d.position_sensors))
        if self.mode is Mode.ACTIVE:
            lost_state = np.flatnonzero(self.enabled & ~np.asarray(state.valid, dtype=bool))
            whys = []
            for i in lost_state:
                dof = DOFS[i]
                why = [s for s in d.depends_on.get(dof, []) if s in stale_sensors] or ["invalid"]
                whys.append(f"{dof}: {', '.join(why)} stale")
                self.enabled[i] = False
                self.refs[i] = None
                self._event(logging.WARNING, f"{dof} disabled: {', '.join(why)} stale")
            # The DOFs' states can go invalid a tick before the drivers call their sensors
            # stale; when that empties the vehicle it is the same failure: fault, not just off.
            if lost_state.size and not self.enabled.any():
                self.fault("no DOF left with a valid state (" + "; ".join(whys) + ")")
        if self.mode is Mode.ACTIVE:
            self._check_depth(state)

        # Per-DOF bookkeeping in plain floats: four numbers do not pay numpy's call overhead.
        x = [float(e) for e in state.x]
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
        dx = [x_d[i] - x[i] for i in range(4)]
        dx[3] = (dx[3] + math.pi) % (2 * math.pi) - math.pi
        # World -> body (Table I): x1/x2 errors and reference rates rotate with the heading.
        c, s = math.cos(x[3]), math.sin(x[3])
        dxb = np.array([c * dx[0] + s * dx[1], -s * dx[0] + c * dx[1], dx[2], dx[3]])
        vdb = np.array([c * v_d[0] + s * v_d[1], -s * v_d[0] + c * v_d[1], v_d[2], v_d[3]])
        adb = np.array([c * a_d[0] + s * a_d[1], -s * a_d[0] + c * a_d[1], a_d[2], a_d[3]])
        v = np.asarray(state.v, dtype=float)
        held = now < self._adapt_hold_until
        freeze = ~self.enabled | held | ~np.asarray(state.valid, dtype=bool)
        out = self.controller.step(dxb, vdb, adb, self._zeros4, v, dt, freeze)
        tau = np.where(self.enabled, out.tau, 0.0)
        currents = self.zero_currents
        saturated = np.zeros(4, dtype=bool)
        bad = self.enabled & ~out.valid
        if self.mode is Mode.ACTIVE and bad.any():
            names = ", ".join(DOFS[i] for i in np.flatnonzero(bad))
            self.fault(f"non-finite state or reference in {names}")
        if self.mode is Mode.ACTIVE:
            self._check_envelope(out)
        if self.mode is Mode.ACTIVE:
            self._check_estimates()
        if self.mode is Mode.ACTIVE:
            if not np.all(np.isfinite(tau)):
                self.fault("non-finite force: " + np.array2string(tau))
            else:
                alloc = self._allocate(tau)
                if alloc is not None:
                    saturated = np.asarray(alloc.saturated, dtype=bool) & self.enabled
                    undo = saturated & ~freeze & self.controller.adaptive
                    if undo.any():
                        # Saturated on this very tick: the update just made is taken back and
                        # the force recomputed (and allocated again) with the held estimates.
                        out = self.controller.undo_adaptation(undo)
                        tau = np.where(self.enabled, out.tau, 0.0)
                        alloc = self._allocate(tau)
                        if alloc is not None:
                            saturated |= np.asarray(alloc.saturated, dtype=bool) & self.enabled
                    if alloc is not None:
                        currents = alloc.currents
        if self.mode is Mode.ACTIVE:
            self._track_saturation(now, saturated)
        if self.mode is not Mode.ACTIVE:
            currents = self.zero_currents
            tau = np.zeros(4)
        self.saturated = saturated
        return TickResult(
            now,
            self.mode,
            self.reason,
            self.enabled.copy(),
            currents,
            tau,
            np.array(x_d),
            np.array(v_d),
            dxb,
            out,
            saturated,
            self.controller.psi.copy(),
            np.array(tracking),
        )

    # ---- failsafes of the tick ----------------------------------------------------------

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
        if not np.all(np.isfinite(alloc.currents)):
            self.fault("non-finite current from allocation")
            return None
        return alloc

    def _check_depth(self, state: State) -> None:
        """Depth (x3, positive down) outside ``daemon.envelope``'s band -> fault."""
        env = self.cfg.daemon.envelope
        if not bool(state.valid[2]):
            return
        z = float(state.x[2])
        if env.max_depth is not None and not z <= env.max_depth:
            self.fault(f"depth {z:.2f} m below the band's limit {env.max_depth:g} m")
        elif env.min_depth is not None and not z >= env.min_depth:
            self.fault(f"depth {z:.2f} m above the band's limit {env.min_depth:g} m")

    def _check_envelope(self, out: ControlOutput) -> None:
        """A tracking error beyond ``daemon.envelope`` in an enabled DOF -> fault."""
        env = self.cfg.daemon.envelope
        for i in np.flatnonzero(self.enabled):
            ex, ev = abs(float(out.dx[i])), abs(float(out.dv[i]))
            ux, uv = ("rad", "rad/s") if i == 3 else ("m", "m/s")
            if ex > env.max_position_error[i]:
                lim = env.max_position_error[i]
                self.fault(f"{DOFS[i]} tracking error {ex:.2f} {ux} > {lim:g} {ux}")
                return
            if ev > env.max_velocity_error[i]:
                lim = env.max_velocity_error[i]
                self.fault(f"{DOFS[i]} velocity error {ev:.2f} {uv} > {lim:g} {uv}")
                return

    def _check_estimates(self) -> None:
        """A non-finite estimate in an enabled DOF -> fault (it would make τ NaN next)."""
        psi = self.controller.psi
        bad = [DOFS[i] for i in np.flatnonzero(self.enabled) if not np.all(np.isfinite(psi[i]))]
        if bad:
            self.fault(f"non-finite estimate in {', '.join(bad)}: " + np.array2string(psi))

    def _track_saturation(self, now: float, saturated: NDArray[np.bool_]) -> None:
        """Hold adaptation after saturation; saturation without a break for too long -> fault."""
        for i in np.flatnonzero(saturated):
            self._adapt_hold_until[i] = now + self._adapt_hold_s[i]
        self._sat_since = np.where(saturated, np.minimum(self._sat_since, now), np.inf)
        limit = self.cfg.daemon.envelope.max_saturated_s
        if limit is not None:
            long = np.flatnonzero(now - self._sat_since > limit)
            if long.size:
                i = int(long[0])
                self.fault(
                    f"{DOFS[i]} saturated for {now - self._sat_since[i]:.1f} s > {limit:g} s"
                )

    # ---- operator changes from the command interface (issue 6) ------------------------
    # Called at a tick boundary, between two steps; each is all-or-nothing.

    def set_law(self, dof: str, law: Law) -> None:
        """Select the controller of ``dof`` (see ``TrackingController.set_law`` for Ψ)."""
        i = DOFS.index(dof)
        self.controller.set_law(i, law, self.cfg.vehicle.model[dof].psi)  # type: ignore[index]
        self._update_dof_cfg(dof, controller=Law(law).name)

    def set_trajectory(self, dof: str, spec: TrajectorySpec, now: float) -> None:
        """Give ``dof`` a new trajectory. An enabled DOF moves to it from where its reference is
        now (position, velocity and acceleration continuous, so τ does not jump); a disabled one
        starts it when enabled (from its state, as always). A sinusoid without an offset is
        centred where the DOF's reference is now.

        All or nothing: the new reference is built and checked before anything changes.

        Raises:
            ValueError: no finite reference reaches ``spec`` from the current one.
        """
        i = DOFS.index(dof)
        ref = None
        if self.enabled[i]:
            r = self.refs[i].sample(now)  # type: ignore[union-attr]
            try:
                ref = self._reference_from(i, spec, float(r.x), float(r.v), float(r.a), now)
            except (ArithmeticError, ValueError) as e:
                raise ValueError(f"no reference reaches it from here ({e})") from None
            self._check_finite(ref, now)
        self.cfg = self.cfg.model_copy(update={"trajectory": {**self.cfg.trajectory, dof: spec}})
        if ref is not None:
            self.refs[i] = ref

    def hold_station(self, now: float) -> None:
        """Every enabled DOF stops smoothly (within the move limits) and holds where it stops."""
        for i in np.flatnonzero(self.enabled):
            r = self.refs[i].sample(now)  # type: ignore[union-attr]
            x, v = float(r.x), float(r.v)
            a_max = self.cfg.daemon.move_a_max[i]
            stop = x + v * abs(v) / (2 * a_max)  # where a constant a_max brakes to rest
            v_max = max(self.cfg.daemon.move_v_max[i], abs(v))
            self.refs[i] = Move(x, stop, v_max, a_max, t0=now, v0=v, a0=float(r.a))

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

    def _reference_from(
        self, i: int, spec: TrajectorySpec, x0: float, v0: float, a0: float, now: float
    ) -> Reference:
        """The reference of DOF ``i`` from reference state (x0, v0, a0) at ``now`` to ``spec``."""
        vmax = max(self.cfg.daemon.move_v_max[i], abs(v0))
        amax = max(self.cfg.daemon.move_a_max[i], abs(a0))

        def approach(target: float) -> Move:
            if i == 3:  # the nearest equivalent heading
                target = x0 + float(wrap(target - x0))
            return Move(x0, target, vmax, amax, t0=now, v0=v0, a0=a0)

        if isinstance(spec, HoldSpec):
            return approach(x0 if spec.setpoint is None else spec.setpoint)
        if isinstance(spec, MoveSpec):
            # A move uses its own limits (``approach`` reads vmax, amax when called).
            vmax, amax = max(spec.v_max, abs(v0)), max(spec.a_max, abs(a0))
            return approach(spec.target)
        assert isinstance(spec, SinusoidSpec)
        centre = x0 if spec.offset is None else spec.offset  # none: about the reference now
        start = centre + spec.amplitude * math.cos(spec.phase)
        mv = approach(start)
        t1 = now + mv.duration
        offset = centre + (mv.target - start)
        return Chain(mv, Sinusoid(spec.amplitude, spec.omega, offset, spec.phase, t1), t1)

    @staticmethod
    def _check_finite(ref: Reference, now: float) -> None:
        """Raise ValueError unless ``ref`` is finite now, at its hand-over and after it."""
        times = [now]
        if isinstance(ref, Chain):
            times += [ref.switch_t, ref.switch_t + 1.0]
        elif isinstance(ref, Move):
            times.append(now + ref.duration)
        for t in times:
            if not math.isfinite(t) or not all(math.isfinite(float(v)) for v in ref.sample(t)):
                raise ValueError(f"no finite reference at t = {t:g} s")

    def _update_dof_cfg(self, dof: str, **changes: object) -> None:
        """Keep ``cfg`` (what ``config`` reports) in step with a change made while running."""
        dofs = dict(self.cfg.control.dof)
        dofs[dof] = dofs[dof].model_copy(update=changes)  # type: ignore[index]
        control = self.cfg.control.model_copy(update={"dof": dofs})
        self.cfg = self.cfg.model_copy(update={"control": control})
