"""The thrust-direction check on the running daemon: fed every tick, its verdict takes DOFs out.

:class:`rovd.control.thrust_check.ThrustCheck` judges, per thruster, whether the vehicle moves
the way the thrust sent says (eq. 3 integrated over a window); this is its place in the daemon:
built from ``daemon.thrust_check``, fed the estimator's state and the thrust sent after every
tick's frames, started over when a Kalman filter restarts, and its first verdict held (the DOFs
the doubted thruster serves are out, with the reason) until the operator's reset.
"""

from __future__ import annotations

import logging
from typing import Any

from rovd import DOFS
from rovd.config import RovdConfig
from rovd.control.allocation import Allocator
from rovd.control.thrust_check import Doubt, ThrustCheck, ThrustCheckParams
from rovd.estimation import Estimator
from rovd.estimation.estimator import accel_bounds

log = logging.getLogger("rovd")


class ThrustWatch:
    """The check (None when ``daemon.thrust_check.enabled`` is false), its verdict and the
    DOFs it takes out (``dof_faults``: DOF -> reason, handed to the core every tick)."""

    def __init__(self, cfg: RovdConfig, allocator: Allocator, estimator: Estimator):
        self.estimator = estimator
        check_cfg = cfg.daemon.thrust_check
        self.check: ThrustCheck | None = None
        if not check_cfg.enabled and cfg.thrusters.backend == "pwm":
            # ESCs on PWM report nothing back: this check is the only sign of thrust there is.
            log.warning(
                "daemon.thrust_check is off and the PWM ESCs give no feedback: nothing will "
                "notice a thruster that does not push"
            )
        if check_cfg.enabled:
            amax = accel_bounds(cfg)
            self.check = ThrustCheck(
                allocator.b.tolist(),
                allocator.names,
                [cfg.vehicle.model[d].psi for d in DOFS],  # type: ignore[index]
                [amax[d] for d in DOFS],
                ThrustCheckParams(
                    window_s=check_cfg.window_s,
                    model_error=check_cfg.model_error,
                    velocity_lag_s=check_cfg.velocity_lag_s,
                    sigma_factor=check_cfg.sigma_factor,
                    llr_alarm=check_cfg.llr_alarm,
                    hold_s=check_cfg.hold_s,
                    warmup_s=check_cfg.warmup_s,
                ),
            )
        self.doubt: Doubt | None = None
        self.dof_faults: dict[str, str] = {}
        self._kf_restarts = 0

    def update(self, now: float, state: Any, forces: list[float], sigma: list[float]) -> None:
        """Feed the check the state now and the thrust sent from now on (``forces`` [N, N m]
        per thruster, ``sigma``: the velocity estimate's σ per DOF); a new verdict takes out
        the DOFs the thruster serves from the next tick on (until reset)."""
        check = self.check
        assert check is not None
        restarts = sum(kf.restarts for kf in self.estimator.kf.values())
        if restarts != self._kf_restarts:  # a filter restarted at a fix: v jumped, not the ROV
            self._kf_restarts = restarts
            check.restart()
        doubt = check.update(now, state.v.tolist(), state.valid.tolist(), forces, sigma)
        if doubt is not None and self.doubt is None:
            self.doubt = doubt
            self.dof_faults = {d: doubt.reason for d in doubt.dofs}
            log.warning(
                "thrust check: %s; %s out (zero force) until reset",
                doubt.reason,
                ",".join(doubt.dofs),
            )

    def reset(self) -> None:
        """The operator's reset: the doubted DOFs may be enabled again, the check starts over."""
        if self.check is not None:
            self.check.reset()
        if self.doubt is not None:
            log.info("thrust check reset (was: %s)", self.doubt.reason)
        self.doubt = None
        self.dof_faults = {}

    def status(self) -> dict[str, Any]:
        """For status: whether it is judging (armed: its window full, the warm-up over), the
        verdict (or None) and each thruster's ĝ, z, Λ over the last window."""
        check = self.check
        if check is None:
            return {"enabled": False}
        doubt = self.doubt
        return {
            "enabled": True,
            "armed": check.armed,
            "doubt": None
            if doubt is None
            else {
                "thrusters": list(doubt.thrusters),
                "dofs": list(doubt.dofs),
                "gain": doubt.gain,
                "z": doubt.z,
                "since": doubt.since,
                "reason": doubt.reason,
            },
            "gain": dict(zip(check.names, check.gain, strict=True)),
            "z": dict(zip(check.names, check.z, strict=True)),
            "llr": dict(zip(check.names, check.llr, strict=True)),
        }
