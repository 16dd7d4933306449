"""What the operator has set in each DOF: enables, references, laws, gains and their ramps.

``Commands`` holds the per-DOF state the tick follows: which DOFs are enabled, each one's
reference (``rovd.control.trajectory``, built by ``rovd.control.references.build_reference``),
the tracking controller with its laws, gains and adaptive estimates Ψ̂ (eqs. 8-32), the gain
ramps under way, and the live config (what ``config`` reports, kept in step with every change).

Every change here is validated first and made all or nothing; what a change may not do in a
mode or during an identification trial is for the composition (``rovd.control.core``) to
refuse. A reference is checked against the envelope's area and the thrust when it is commanded
(``rovd.control.envelope``), never clipped.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray
from pydantic import ValidationError

from rovd import DOFS
from rovd.config import DofControl, HoldSpec, RovdConfig, TrajectorySpec
from rovd.config.base import validation_problems
from rovd.control.controllers import Law, TrackingController
from rovd.control.envelope import ReferenceCheck
from rovd.control.factory import controller_from_config
from rovd.control.gain_region import dof_gains_problem
from rovd.control.references import Join, Limits, build_reference, check_finite
from rovd.control.trajectory import Chain, Reference

Array = NDArray[np.float64]


class State(Protocol):
    """What the core needs of the estimator's ``VehicleState``."""

    x: Array  # world positions [x1, x2, x3, psi] [m, m, m, rad]
    v: Array  # body velocities [m/s, m/s, m/s, rad/s]
    valid: NDArray[np.bool_]
    x_dot: Array  # world-frame rates of x


class Allocating(Protocol):
    """What the core needs of the thrust allocator (``rovd.control.allocation.Allocator``)."""

    n: int

    def allocate(self, tau: Array): ...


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
    gain_set: str = "normal"  # or "degraded" (``rovd.control.gain_schedule``)


@dataclass(frozen=True, slots=True)
class GainRamp:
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
        done = min(max((now - self.t0) / self.duration, 0.0), 1.0)  # the fraction of the way
        # A convex combination, not kp0 + done*(kp1 - kp0): that cancels to 0 at done = 1 when
        # kp1 is tiny beside kp0, and kp must stay > 0 (eq. 8).
        kp = (1.0 - done) * self.kp0 + done * self.kp1
        kd = (1.0 - done) * self.kd0 + done * self.kd1
        # Gains near the smallest float can still round to 0 half-way: keep the smaller end.
        kp = kp if kp > 0 else min(self.kp0, self.kp1)
        kd = kd if kd > 0 else min(self.kd0, self.kd1)
        return kp, kd, done >= 1.0


class GainsOutsideRegion(ValueError):
    """Gains refused by the stability region: ``dof``, the ``bound`` broken
    (``rovd.control.stability.Bound``) and ``limits``, the largest kp and kd at the DOF's
    configured gains (what the operator may ask instead)."""

    def __init__(self, dof: str, bound: Any, where: str, cfg: RovdConfig):
        from rovd.control.gain_region import config_limits

        self.dof, self.bound = dof, bound
        self.limits = config_limits(cfg, dof)
        super().__init__(
            f"{dof}{where}: outside the stability region ({bound.name}): {bound.message}"
        )


class Commands:
    """The four DOFs' enables, references, controller and gain ramps, and the live config."""

    # Not state of its own for a checkpoint: the envelope's check (fixed) and the controller,
    # saved apart (``ControlCore.checkpoint``).
    LINKS: ClassVar[tuple[str, ...]] = ("check", "controller")

    def __init__(self, cfg: RovdConfig, allocator: Allocating):
        self.cfg = cfg
        self.check = ReferenceCheck(cfg, allocator)  # may a reference be flown
        self.controller: TrackingController = controller_from_config(
            [cfg.control.dof[d] for d in DOFS],  # type: ignore[index]
            [cfg.vehicle.model[d] for d in DOFS],  # type: ignore[index]
            bounds=[cfg.psi_bounds(d) for d in DOFS],
        )
        self.enabled = np.zeros(4, dtype=bool)
        self.refs: list[Reference | None] = [None] * 4
        self._ramps: dict[int, GainRamp] = {}

    @property
    def laws(self) -> list[Law]:
        return [Law(int(v)) for v in self.controller.law]

    def settings(self, dof: str) -> DofSettings:
        """The law, gains and estimates ``dof`` runs with now."""
        i, controller = DOFS.index(dof), self.controller
        return DofSettings(
            law=Law(int(controller.law[i])),
            kp=float(controller.kp[i]),
            kd=float(controller.kd[i]),
            gamma=np.broadcast_to(controller.gamma, controller.psi.shape)[i].tolist(),
            eps=float(np.broadcast_to(controller.eps, controller.law.shape)[i]),
            psi=controller.psi[i].tolist(),
            adaptive=bool(controller.adaptive[i]),
            ramping=i in self._ramps,
        )

    # ---- enables --------------------------------------------------------------------------

    def starting_references(
        self, idx: Iterable[int], state: State, now: float
    ) -> dict[int, Reference]:
        """The reference each DOF in ``idx`` not enabled yet starts from its ``state``,
        bumpless where its config says so.

        Raises:
            RuntimeError: a reference the envelope refuses (the reason names the DOF).
        """
        new: dict[int, Reference] = {}
        for i in idx:
            if not self.enabled[i]:
                bumpless = self.cfg.control.dof[DOFS[i]].bumpless_enable  # type: ignore[index]
                join = Join.STATE if bumpless else Join.DIRECT
                x0, v0 = float(state.x[i]), float(state.x_dot[i])
                ref = self.reference(i, self.spec(i), x0, v0, 0.0, now, join)
                problem = self.check.problem(i, ref, now)
                if problem is not None:
                    raise RuntimeError(f"cannot enable {DOFS[i]}: {problem}")
                new[i] = ref
        return new

    def engage(self, new: Mapping[int, Reference]) -> None:
        """Enable each DOF of ``new`` on its reference."""
        for i, ref in new.items():
            self.refs[i] = ref
            self.enabled[i] = True

    def release(self, idx: Iterable[int]) -> None:
        """Take the DOFs of ``idx`` out: not enabled, no reference."""
        for i in idx:
            self.enabled[i] = False
            self.refs[i] = None

    # ---- references -----------------------------------------------------------------------

    def spec(self, i: int) -> TrajectorySpec:
        """DOF ``i``'s configured trajectory (a hold where it is when none is)."""
        spec = self.cfg.trajectory.get(DOFS[i])  # type: ignore[call-overload]
        return HoldSpec(kind="hold") if spec is None else spec

    def limits(self, i: int) -> Limits:
        """DOF ``i``'s move limits (``daemon.move_v_max``, ``daemon.move_a_max``)."""
        daemon = self.cfg.daemon
        return Limits(daemon.move_v_max[i], daemon.move_a_max[i])

    def reference(
        self, i: int, spec: TrajectorySpec, x0: float, v0: float, a0: float, now: float, join: Join
    ) -> Reference:
        """DOF ``i``'s reference to ``spec`` within the daemon's move limits (x4: a heading)."""
        return build_reference(spec, x0, v0, a0, self.limits(i), now, heading=i == 3, join=join)

    def stop_point(self, i: int, x: float, v: float) -> float:
        """Where DOF ``i`` at ``x`` moving at ``v`` stops braking at the move limit
        (``x + v|v| / 2 a_max``; a rate not known counts as rest)."""
        v = v if math.isfinite(v) else 0.0
        return x + v * abs(v) / (2 * self.cfg.daemon.move_a_max[i])

    def stop_reference(self, i: int, now: float) -> Reference:
        """DOF ``i`` brakes from its reference at the move limit and holds where it stops."""
        sampled = self.refs[i].sample(now)  # type: ignore[union-attr]
        x, v, a = float(sampled.x), float(sampled.v), float(sampled.a)
        spec = HoldSpec(kind="hold", setpoint=self.stop_point(i, x, v))
        # Not as a heading: the stop lies on this reference's own winding already.
        return build_reference(spec, x, v, a, self.limits(i), now, join=Join.REFERENCE)

    # ---- the operator's changes -----------------------------------------------------------

    def set_law(self, dof: str, law: Law) -> None:
        """Select the controller of ``dof`` (see ``TrackingController.set_law`` for Ψ).

        Raises:
            ValueError: an unknown DOF or law; nothing is changed.
        """
        i = DOFS.index(dof)
        law = Law(law)
        new = _validated_dof_cfg(self.cfg, dof, controller=law.name)
        self.controller.set_law(i, law, self.cfg.vehicle.model[dof].psi)  # type: ignore[index]
        self.cfg = _with_dof_cfg(self.cfg, dof, new)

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
        controller = self.controller
        kp0, kd0 = float(controller.kp[i]), float(controller.kd[i])
        changes: dict[str, Any] = {
            "kp": kp0 if kp is None else kp,
            "kd": kd0 if kd is None else kd,
        }
        if gamma is not None:
            changes["gamma"] = tuple(gamma)
        if eps is not None:
            changes["eps"] = eps
        new = _validated_dof_cfg(self.cfg, dof, **changes)  # validates before anything changes
        kp1, kd1 = float(new.kp), float(new.kd)
        ramp = bool(self.enabled[i] and ramp_s > 0)
        _check_region(self.cfg, dof, new, (kp0, kd0) if ramp else None)
        controller.set_gains(i, gamma=gamma, eps=eps)
        if ramp:
            self._ramps[i] = GainRamp(None, ramp_s, kp0, kp1, kd0, kd1)
        else:
            self._ramps.pop(i, None)
            controller.set_gains(i, kp=kp1, kd=kd1)
        self.cfg = _with_dof_cfg(self.cfg, dof, new)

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
                envelope, or no thrust can follow it.
        """
        i = DOFS.index(dof)
        ref = None
        if self.enabled[i]:
            sampled = self.refs[i].sample(now)  # type: ignore[union-attr]
            x0, v0, a0 = float(sampled.x), float(sampled.v), float(sampled.a)
            try:
                ref = self.reference(i, spec, x0, v0, a0, now, Join.REFERENCE)
            except (ArithmeticError, ValueError) as e:
                raise ValueError(f"no reference reaches it from here ({e})") from None
            check_finite(ref, now)
            problem = self.check.problem(i, ref, now)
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
            ref = self.reference(i, spec, float(anchor), 0.0, 0.0, now, Join.DIRECT)
        except (ArithmeticError, ValueError) as e:
            return f"no reference follows it ({e})"
        return self.check.problem(i, ref, now)

    def hold_station(self, now: float) -> None:
        """Every enabled DOF stops smoothly (within the move limits) and holds where it stops.

        Raises:
            ValueError: a stop that cannot be reached; nothing is changed.
        """
        new = {int(i): self.stop_reference(int(i), now) for i in np.flatnonzero(self.enabled)}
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

    # ---- the tick -------------------------------------------------------------------------

    def ramp_gains(self, i: int, kp: float, kd: float, ramp_s: float) -> None:
        """kp, kd of DOF ``i`` to these over ``ramp_s`` [s] as ``set_gains`` moves them (at once
        in a disabled DOF or with ``ramp_s = 0``), the config unchanged: the degraded-gain
        schedule's, whose sets the config's check held to the region."""
        controller = self.controller
        if self.enabled[i] and ramp_s > 0:
            kp0, kd0 = float(controller.kp[i]), float(controller.kd[i])
            self._ramps[i] = GainRamp(None, ramp_s, kp0, kp, kd0, kd)
        else:
            self._ramps.pop(i, None)
            controller.set_gains(i, kp=kp, kd=kd)

    def advance_ramps(self, now: float) -> None:
        """kp and kd of a ramping DOF at ``now`` (τ moves continuously to the new gains)."""
        for i, ramp in list(self._ramps.items()):
            if ramp.t0 is None:
                ramp = self._ramps[i] = replace(ramp, t0=now)
            kp, kd, done = ramp.at(now)
            self.controller.set_gains(i, kp=kp, kd=kd)
            if done:
                del self._ramps[i]

    def sample(
        self, now: float, x: list[float]
    ) -> tuple[list[float], list[float], list[float], list[bool]]:
        """x_d, v_d, a_d of eq. (9) (world frame) and whether each DOF is past its approach; a
        disabled DOF's reference is where it is (``x``), at rest."""
        # Plain floats: four numbers do not pay numpy's call overhead.
        x_d = list(x)
        v_d = [0.0] * 4
        a_d = [0.0] * 4
        tracking = [False] * 4
        enabled = self.enabled.tolist()
        for i in range(4):
            if enabled[i]:
                ref = self.refs[i]
                sampled = ref.sample(now)  # type: ignore[union-attr]
                x_d[i], v_d[i], a_d[i] = float(sampled.x), float(sampled.v), float(sampled.a)
                tracking[i] = not isinstance(ref, Chain) or now >= ref.switch_t
        return x_d, v_d, a_d, tracking


def _check_region(
    cfg: RovdConfig, dof: str, new: DofControl, ramp_from: tuple[float, float] | None
) -> None:
    """``new`` inside ``dof``'s stability region, and the straight ramp to it from
    ``ramp_from`` (kp, kd now) too (the region need not be convex): checked at its quarter
    points. Raises ``GainsOutsideRegion``."""
    points = [(new.kp, new.kd)]
    if ramp_from is not None:
        kp0, kd0 = ramp_from
        points += [
            ((1 - f) * kp0 + f * new.kp, (1 - f) * kd0 + f * new.kd) for f in (0.25, 0.5, 0.75)
        ]
    for kp, kd in points:
        bound = dof_gains_problem(cfg, dof, new.model_copy(update={"kp": kp, "kd": kd}))
        if bound is not None:
            where = "" if (kp, kd) == points[0] else f" on the ramp to them, at kp = {kp:g}"
            raise GainsOutsideRegion(dof, bound, where, cfg)


def _validated_dof_cfg(cfg: RovdConfig, dof: str, **changes: Any) -> DofControl:
    """``control.dof.<dof>`` with ``changes``, validated.

    Raises:
        ValueError: a value the config would refuse, named.
    """
    old = cfg.control.dof[dof]  # type: ignore[index]
    try:
        return DofControl.model_validate({**old.model_dump(), **changes})
    except ValidationError as e:
        where, why = validation_problems(e, f"control.dof.{dof}")[0]
        raise ValueError(f"{where}: {why}") from None


def _with_dof_cfg(cfg: RovdConfig, dof: str, new: DofControl) -> RovdConfig:
    """``cfg`` with ``control.dof.<dof>`` replaced by ``new`` (a change made while running)."""
    dofs = {**cfg.control.dof, dof: new}
    control = cfg.control.model_copy(update={"dof": dofs})
    return cfg.model_copy(update={"control": control})
