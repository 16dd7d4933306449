"""Apply validated command requests to the running daemon; no sockets, no clocks.

``CommandHandler.admit(raw)`` validates a request and checks its sequence number (done as the
request arrives, outside the tick); ``apply(req, state, now)`` makes the change and returns the
reply (done at a tick boundary, with the tick's state estimate and time [s]); ``tick(now)``
watches the operator heartbeat, once per tick. Every change goes through ``ControlCore``'s
public operations (``enable``, ``set_law``, ``set_gains``, ``set_trajectory``, ``set_psi`` ...),
which validate it; the core owns the gain ramps. Every request gets a reply.

``apply`` is a transaction: the core's control state is checkpointed (``ControlCore.checkpoint``)
before the change and restored if the change raises, so a refused request, or one that fails
inside, changes nothing.

Sequence numbers are per session (:mod:`rovd.ops.sessions`): a change's ``seq`` must be above
the last one applied in its session and above any still queued from it. Read-only requests and
``estop`` are never checked and never advance it. The adaptive estimates' ``params`` command and
their file are :mod:`rovd.ops.params`.
"""

from __future__ import annotations

import json
import logging
from typing import Any, Protocol

from rovd import DOFS
from rovd.config import OpsConfig
from rovd.control.controllers import Law
from rovd.control.core import Checkpoint, ControlCore, GainsOutsideRegion, Mode, State
from rovd.control.gain_region import config_limits
from rovd.ops.messages import (
    READ_ONLY,
    UNSEQUENCED,
    CommandError,
    ErrorCode,
    GainsReq,
    ParamsReq,
    Request,
    error_reply,
    ok_reply,
    parse_request,
)
from rovd.ops.params import Estimates
from rovd.ops.sessions import Sessions

log = logging.getLogger("rovd.command")


class Target(Protocol):
    """What the handler needs of the daemon."""

    core: ControlCore

    def status(self) -> dict[str, Any]: ...


class CommandHandler:
    """The operator's commands on ``target`` (the daemon): admission, application as a
    transaction, the reply's snapshot and the operator heartbeat (see the module docstring)."""

    def __init__(self, target: Target, cfg: OpsConfig):
        self.target = target
        self.cfg = cfg
        self.sessions = Sessions(cfg.max_sessions)
        self.params = Estimates(lambda: self.target.core, cfg.params_file)
        self.heartbeat_t: float | None = None
        self.heartbeat_lost = False
        self.applied = 0
        self.refused = 0
        self._limits: dict[Any, dict[str, float | None]] = {}

    @property
    def core(self) -> ControlCore:
        return self.target.core

    # ---- admission (as requests arrive) -------------------------------------------------

    def admit(self, raw: bytes | str) -> Request:  # type: ignore[valid-type]
        """Validate ``raw`` and check its sequence number.

        A change admitted with a ``seq`` must then reach ``apply`` (or ``release``) so its
        session learns whether it was applied.

        Raises:
            CommandError: see ``rovd.ops.messages.parse_request``; missing_seq when
                ``ops.require_seq`` and a change has no ``session``/``seq``; stale_seq when
                ``seq`` is not above the last one applied or queued in its session.
        """
        req = parse_request(raw)
        if req.cmd in UNSEQUENCED:
            return req
        if req.seq is None:
            if self.cfg.require_seq:
                raise CommandError(
                    ErrorCode.MISSING_SEQ, "this daemon needs 'session' and 'seq'", "seq"
                )
            return req
        self.sessions.check(req.session, req.seq)
        return req

    def release(self, req: Any, applied: bool) -> None:
        """Tell the request's session whether its change was applied (no-op without seq)."""
        if req.seq is not None and req.session is not None and req.cmd not in UNSEQUENCED:
            self.sessions.done(req.session, req.seq, applied)

    def handle(self, raw: bytes | str, state: State | None, now: float) -> dict[str, Any]:
        """``admit`` then ``apply``, with any refusal turned into an error reply."""
        try:
            req = self.admit(raw)
        except CommandError as e:
            self.refused += 1
            return error_reply(e)
        return self.apply(req, state, now)

    # ---- application (at a tick boundary) -----------------------------------------------

    def apply(self, req: Any, state: State | None, now: float) -> dict[str, Any]:
        """Make the change, all or nothing, and return the reply."""
        # An e-stop is never rolled back: whatever happens, it ends in fault.
        saved = None if req.cmd in READ_ONLY or req.cmd == "estop" else self._checkpoint()
        try:
            extra = getattr(self, f"_do_{req.cmd}")(req, state, now)
        except CommandError as e:
            self._rollback(saved)
            self.refused += 1
            self.release(req, applied=False)
            log.info("refused %s: %s", req.cmd, e.message)
            return error_reply(e, req.cmd, req.seq)
        except Exception as e:  # a bug must not take the loop down; the request is refused
            self._rollback(saved)
            self.refused += 1
            self.release(req, applied=False)
            log.exception("internal error applying %s (nothing changed)", req.cmd)
            if req.cmd == "estop":
                self.core.fault(f"e-stop: {getattr(req, 'reason', '')}")
            return error_reply(CommandError(ErrorCode.INTERNAL, repr(e)[:200]), req.cmd, req.seq)
        self.applied += 1
        self.release(req, applied=True)
        if req.cmd not in READ_ONLY and req.cmd not in ("heartbeat", "params"):
            log.info("applied %s from %s", _summary(req), req.client or "anonymous")
        return ok_reply(req, {**self.snapshot(), **(extra or {})})

    def _checkpoint(self) -> tuple[Checkpoint, tuple[float | None, bool]]:
        """Everything a change may touch: the core's control state and the heartbeat watch."""
        return self.core.checkpoint(), (self.heartbeat_t, self.heartbeat_lost)

    def _rollback(self, saved: tuple[Checkpoint, tuple[float | None, bool]] | None) -> None:
        if saved is None:
            return
        self.core.restore(saved[0])
        self.heartbeat_t, self.heartbeat_lost = saved[1]

    def snapshot(self) -> dict[str, Any]:
        """The control state every reply carries."""
        core = self.core
        dofs = {}
        for d in DOFS:
            settings = core.settings(d)
            dofs[d] = {
                "law": settings.law.label,
                "kp": settings.kp,
                "kd": settings.kd,
                "gamma": settings.gamma,
                "eps": settings.eps,
                "psi": settings.psi,
                "trajectory": _spec_dump(core, d),
                "ramping": settings.ramping,
                "gains": settings.gain_set,  # "normal" or "degraded"
            }
        return {
            "mode": core.mode.value,
            "reason": core.reason,
            "enabled": [DOFS[i] for i in range(4) if core.enabled[i]],
            "safe": {DOFS[i]: a for i, a in enumerate(core.safe) if a is not None},
            # DOFs kept out by the thrust-direction check, with its reason (until reset)
            "dof_faults": dict(core.dof_faults),
            "dof": dofs,
            "identify": core.identification_status(),
        }

    def _do_status(self, req: Any, state: Any, now: float) -> dict[str, Any]:
        heartbeat = self.cfg.heartbeat
        return {
            "daemon": self.target.status(),
            "commands": {"applied": self.applied, "refused": self.refused},
            "gain_limits": {d: self.gain_limits(d) for d in DOFS},
            "heartbeat": {
                "timeout_s": heartbeat.timeout_s,
                "action": heartbeat.action,
                "seen": self.heartbeat_t is not None,
                "lost": self.heartbeat_lost,
            },
        }

    def _do_config(self, req: Any, state: Any, now: float) -> dict[str, Any]:
        return {"config": self.core.cfg.model_dump(mode="json")}

    def _do_enable(self, req: Any, state: State | None, now: float) -> None:
        if state is None:
            raise CommandError(ErrorCode.REFUSED, "no state estimate yet", "dofs")
        try:
            self.core.enable(req.dofs, state, now)
        except RuntimeError as e:
            raise CommandError(ErrorCode.REFUSED, str(e), "dofs") from None

    def _do_disable(self, req: Any, state: Any, now: float) -> None:
        self.core.disable(req.dofs, "disabled by operator")

    def _do_estop(self, req: Any, state: Any, now: float) -> None:
        self.core.fault(f"e-stop: {req.reason}")

    def _do_reset(self, req: Any, state: Any, now: float) -> None:
        self.core.reset()
        reset_check = getattr(self.target, "reset_thrust_check", None)
        if reset_check is not None:  # the thrust-direction verdict is the operator's to clear
            reset_check()

    def _do_controller(self, req: Any, state: Any, now: float) -> None:
        law = Law.parse(req.law)
        for d in req.dofs:
            self.core.set_law(d, law)

    def _do_gains(self, req: GainsReq, state: Any, now: float) -> dict[str, Any]:
        try:
            self.core.set_gains(
                req.dof, req.kp, req.kd, req.gamma, req.eps, ramp_s=self.cfg.gain_ramp_s
            )
        except GainsOutsideRegion as e:
            bound = e.bound
            field = {"loop_rate": "kd", "eps_step": "eps"}.get(bound.name)
            if field is None:
                field = "kp" if req.kp is not None else ("kd" if req.kd is not None else "gamma")
            detail = {"bound": bound.name, "value": bound.value, "limit": bound.limit, **e.limits}
            log.warning("refused gains %s: %s", req.dof, e)
            raise CommandError(ErrorCode.REFUSED, f"gains: {e}", field, detail) from None
        except ValueError as e:
            raise CommandError(ErrorCode.BAD_REQUEST, f"gains: {e}") from None
        return {"gain_limits": {req.dof: self.gain_limits(req.dof)}}

    def gain_limits(self, dof: str) -> dict[str, float | None]:
        """The stability region's limits at ``dof``'s configured gains and trajectory
        (``rovd.control.gain_region.config_limits``: kp_max, kd_max, margin); cached per
        configuration, a few ms each to compute."""
        cfg = self.core.cfg
        key = (dof, cfg.control.dof[dof], cfg.trajectory.get(dof))  # type: ignore[index, call-overload]
        hit = self._limits.get(key)
        if hit is None:
            if len(self._limits) > 64:
                self._limits.clear()
            hit = self._limits[key] = config_limits(cfg, dof)
        return hit

    def _do_trajectory(self, req: Any, state: Any, now: float) -> None:
        try:
            self.core.set_trajectory(req.dof, req.spec, now)
        except ValueError as e:  # no finite reference reaches that trajectory
            raise CommandError(ErrorCode.REFUSED, f"spec: {e}", "spec") from None

    def _do_identify_mode(self, req: Any, state: Any, now: float) -> None:
        try:
            self.core.set_identify_mode(req.on, now)
        except ValueError as e:
            raise CommandError(ErrorCode.REFUSED, str(e), "on") from None

    def _do_identify(self, req: Any, state: State | None, now: float) -> None:
        try:
            if req.stop:
                self.core.stop_trial(req.dof, now)
            elif state is None:
                raise RuntimeError("no state estimate yet")
            else:
                self.core.start_trial(req.dof, req.profile, state, now)
        except (RuntimeError, ValueError) as e:
            raise CommandError(
                ErrorCode.REFUSED, str(e), "stop" if req.stop else "profile"
            ) from None

    def _do_commission(self, req: Any, state: Any, now: float) -> dict[str, Any]:
        target = self.target
        report = getattr(target, "commission_report", None)
        if report is None:  # a target without thrusters of its own (an offline harness)
            raise CommandError(ErrorCode.REFUSED, "no thrusters to commission here", "action")
        if req.action == "start":
            try:
                target.commission_start(now)  # type: ignore[attr-defined]
            except RuntimeError as e:
                raise CommandError(ErrorCode.REFUSED, str(e), "action") from None
        elif req.action == "abort":
            target.commission_abort()  # type: ignore[attr-defined]
        return {"commission": report()}

    def _do_heartbeat(self, req: Any, state: Any, now: float) -> None:
        if self.heartbeat_lost:
            log.info("operator heartbeat back")
        self.heartbeat_t = now
        self.heartbeat_lost = False

    def _do_params(self, req: ParamsReq, state: Any, now: float) -> dict[str, Any] | None:
        return self.params.command(req)

    # ---- once per tick -------------------------------------------------------------------

    def tick(self, now: float) -> None:
        """Act on a lost operator heartbeat (the gain ramps advance in the core's step)."""
        heartbeat = self.cfg.heartbeat
        if (
            heartbeat.timeout_s is not None
            and self.heartbeat_t is not None
            and not self.heartbeat_lost
            and now - self.heartbeat_t > heartbeat.timeout_s
        ):
            self.heartbeat_lost = True
            gap = now - self.heartbeat_t
            if self.core.mode is Mode.ACTIVE:
                if heartbeat.action == "hold":
                    self.core.hold_station(now)
                else:
                    self.core.disable(None, "operator heartbeat lost")
            log.warning(
                "operator heartbeat lost: none for %.1f s; action %s", gap, heartbeat.action
            )


def _spec_dump(core: ControlCore, dof: str) -> dict[str, Any] | None:
    spec = core.cfg.trajectory.get(dof)  # type: ignore[call-overload]
    return None if spec is None else spec.model_dump(mode="json")


def _summary(req: Any) -> str:
    body = req.model_dump(exclude={"cmd", "client", "seq"}, exclude_none=True, mode="json")
    text = json.dumps(body, separators=(",", ":"))
    return f"{req.cmd} {text}" if body else req.cmd
