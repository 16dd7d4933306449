"""Identification trials (paper §II) in the running loop: the mode, the trial under way.

The operator turns identification mode on and starts a trial of one of the configured profiles
(``[identify.profiles.NAME]``, planned by ``rovd.control.excitation.plan_trial``) on an enabled
DOF holding station. A thrust profile sets the DOF's controller aside (open loop: its τ is the
profile's, nothing adapts), a chirp gives it the chirp to track; every other DOF holds station.
A trial ends at its duration (the DOF then holds where it is), early at zero thrust on its DOF
when the DOF leaves the trial's envelope, or when its DOF is disabled, the vehicle faults or a
safe state takes over. Trials run only while the vehicle is active: the mode is the
supervisor's (``rovd.control.supervisor``), handed in.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Any, ClassVar

import numpy as np

from rovd import DOFS
from rovd.config import HoldSpec, RovdConfig
from rovd.control.commands import Commands, State
from rovd.control.controllers import ControlOutput
from rovd.control.excitation import Trial, plan_trial
from rovd.control.references import Join
from rovd.control.supervisor import Mode
from rovd.control.trajectory import Hold


class Identification:
    """Whether trials are allowed, and the one under way (on the DOFs of ``commands``)."""

    # Not state of its own for a checkpoint: the other parts.
    LINKS: ClassVar[tuple[str, ...]] = ("commands", "events")

    def __init__(self, commands: Commands, events: list[tuple[int, str]]):
        self.commands = commands
        self.events = events
        self.on = False  # identification trials allowed; the operator turns it on
        self.trial: Trial | None = None
        self._last_state = (0.0, 0.0)  # the trial DOF's x and x_dot at its last tick

    @property
    def cfg(self) -> RovdConfig:
        return self.commands.cfg

    def set_mode(self, on: bool, now: float, mode: Mode, reason: str) -> None:
        """Allow identification trials, or not; turning it off ends a trial under way (its DOF
        holds station). ``mode`` and ``reason``: the supervisor's now.

        Raises:
            ValueError: turned on in fault, or with no profile configured.
        """
        if on and mode is Mode.FAULT:
            raise ValueError(f"in fault ({reason}); reset first")
        if on and not self.cfg.identify.profiles:
            raise ValueError("no identification profiles configured ([identify.profiles.NAME])")
        if not on and self.trial is not None:
            self.finish(now, "identification mode turned off")
        if on != self.on:
            self._event(logging.INFO, f"identification mode {'on' if on else 'off'}")
        self.on = on

    def start(self, dof: str, profile: str, state: State, now: float, mode: Mode) -> Trial:
        """Start identification profile ``profile`` on ``dof`` (the supervisor in ``mode``):
        every other enabled DOF holds station.

        Raises:
            RuntimeError: identification mode off, the DOF not enabled or its state invalid,
                its reference moving, or a trial already running.
            ValueError: see ``rovd.control.excitation.plan_trial``; nothing is changed.
        """
        i = DOFS.index(dof)
        commands = self.commands
        if not self.on:
            raise RuntimeError("identification mode is off: turn it on first (identify-mode on)")
        if self.trial is not None:
            raise RuntimeError(f"a trial is running on {self.trial.dof} ({self.trial.name!r})")
        if mode is not Mode.ACTIVE or not commands.enabled[i]:
            raise RuntimeError(f"{dof} is not enabled: a trial starts from station keeping")
        if not bool(state.valid[i]):
            raise RuntimeError(f"{dof}: state not valid (sensor stale)")
        sampled = commands.refs[i].sample(now)  # type: ignore[union-attr]
        if abs(float(sampled.v)) > 1e-9:
            raise RuntimeError(f"{dof} is moving on its trajectory: hold station first")
        x0, v0 = float(state.x[i]), float(state.v[i])
        trial = plan_trial(self.cfg, dof, profile, x0, float(sampled.x), now)
        problem = trial.envelope_problem(x0, v0)
        if problem is not None:
            raise RuntimeError(f"already outside the trial's envelope: {problem}")
        commands.hold_station(now)  # the other DOFs keep station under their controllers
        commands.refs[i] = Hold(x0) if trial.reference is None else trial.reference
        self.trial = trial
        self._last_state = (x0, float(state.x_dot[i]))
        self._event(
            logging.INFO,
            f"identification {dof} {profile!r} ({trial.profile.kind}) started for "
            f"{trial.profile.duration_s:g} s",
        )
        return trial

    def stop(self, dof: str, now: float) -> None:
        """End the trial on ``dof`` now; the DOF holds station where it is.

        Raises:
            RuntimeError: no trial running on ``dof``.
        """
        if self.trial is None or self.trial.dof != dof:
            raise RuntimeError(f"no identification trial running on {dof}")
        self.finish(now, "stopped by operator")

    def status(self) -> dict[str, Any]:
        """Identification mode, the trial under way (or None) and the profiles configured."""
        trial = self.trial
        return {
            "mode": self.on,
            "trial": None if trial is None else trial.describe(),
            "profiles": sorted(self.cfg.identify.profiles),
        }

    def tick(self, now: float, state: State, mode: Mode, reason: str) -> str | None:
        """The trial's rules at ``now`` (the supervisor in ``mode`` for ``reason``): it ends
        with its DOF (disabled, or the vehicle not active), at its duration, or early when the
        DOF leaves its envelope: then the reason to take the DOF out (zero thrust on it) is
        returned, for the caller to disable it; else None."""
        trial = self.trial
        assert trial is not None
        i = trial.index
        self._last_state = (float(state.x[i]), float(state.x_dot[i]))
        if mode is not Mode.ACTIVE or not self.commands.enabled[i]:
            self.abort(f"{trial.dof} disabled ({reason})", keep_mode=True)
            return None
        problem = trial.envelope_problem(float(state.x[i]), float(state.v[i]))
        if problem is not None:
            self.trial = None
            self._event(
                logging.WARNING,
                f"identification {trial.dof} {trial.name!r} ended early: {problem}; "
                f"zero thrust on {trial.dof}",
            )
            return f"identification envelope: {problem}"
        if trial.over(now):
            self.finish(now, f"done after {trial.profile.duration_s:g} s")
        return None

    def finish(self, now: float, why: str) -> None:
        """End the trial; its DOF goes back to its controller, holding where it is (bumpless
        from its state after open loop, from the chirp's reference after a chirp)."""
        trial = self.trial
        assert trial is not None
        self.trial = None
        i, commands = trial.index, self.commands
        if commands.enabled[i]:
            sampled = commands.refs[i].sample(now)  # type: ignore[union-attr]
            if trial.open_loop:
                (x0, v0), a0, join = self._last_state, 0.0, Join.STATE
            else:
                x0, v0, a0 = float(sampled.x), float(sampled.v), float(sampled.a)
                join = Join.REFERENCE
            commands.refs[i] = commands.reference(i, HoldSpec(kind="hold"), x0, v0, a0, now, join)
        self._event(logging.INFO, f"identification {trial.dof} {trial.name!r} ended: {why}")

    def abort(self, why: str, keep_mode: bool = False) -> None:
        """The trial (if any) ends without handing its DOF back; identification mode off
        unless ``keep_mode``."""
        trial, self.trial = self.trial, None
        if trial is not None:
            self._event(logging.WARNING, f"identification {trial.dof} {trial.name!r} ended: {why}")
        if not keep_mode and self.on:
            self.on = False
            self._event(logging.INFO, "identification mode off")

    def _event(self, level: int, line: str) -> None:
        self.events.append((level, line))


def with_open_loop_thrust(out: ControlOutput, i: int, thrust: float) -> ControlOutput:
    """``out`` with DOF ``i``'s τ replaced by an open-loop thrust (all of it feedforward)."""
    tau, ff, p, d = (np.array(a, dtype=float) for a in (out.tau, out.tau_ff, out.tau_p, out.tau_d))
    tau[i], ff[i], p[i], d[i] = thrust, thrust, 0.0, 0.0
    return replace(out, tau=tau, tau_ff=ff, tau_p=p, tau_d=d)
