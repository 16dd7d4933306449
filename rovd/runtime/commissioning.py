"""``rovd commission``'s test on the running daemon: each thruster pulsed in turn while held.

:class:`rovd.control.commission.Commissioning` is the test (the pulses and the verdict of each,
eq. 3 integrated); this is its place in the daemon: started and aborted by an operator's
command, its pulse added to the tick's currents (within each thruster's limit) while every DOF
holds station, fed the state and the thrust sent after the tick's frames, its results logged.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any

import numpy as np

from rovd import DOFS
from rovd.config import RovdConfig
from rovd.control.allocation import Allocator
from rovd.control.commission import Commissioning
from rovd.control.core import ControlCore, Mode, TickResult

log = logging.getLogger("rovd")


class CommissionRun:
    """The commissioning test of ``daemon.commission`` (``test``: None until one starts)."""

    def __init__(self, cfg: RovdConfig, core: ControlCore, allocator: Allocator):
        self.cfg = cfg
        self.core = core
        self.allocator = allocator
        self.test: Commissioning | None = None

    @property
    def running(self) -> bool:
        return self.test is not None and self.test.state == "running"

    def start(self, now: float) -> dict[str, Any]:
        """Start the test: every DOF holds station, then each thruster is pulsed in turn.

        Raises:
            RuntimeError: a test is running, not every DOF is enabled, or a trial is running.
        """
        core = self.core
        if self.running:
            raise RuntimeError("a commissioning test is running (abort it first)")
        if core.mode is not Mode.ACTIVE or not core.enabled.all():
            raise RuntimeError(
                "commissioning needs every DOF enabled and holding station: enable x1,x2,x3,x4"
            )
        if core.trial is not None:
            raise RuntimeError("an identification trial is running: stop it first")
        core.hold_station(now)
        cfg = self.cfg
        self.test = Commissioning(
            self.allocator.b.tolist(),
            self.allocator.names,
            [cfg.vehicle.model[d].psi for d in DOFS],  # type: ignore[index]
            self.allocator.i_limit.tolist(),
            cfg.daemon.commission,
            now,
        )
        pulse = cfg.daemon.commission
        log.info(
            "commissioning: station held; each thruster +%.2g %s for %.2g s in turn (%.0f s)",
            pulse.current_a if pulse.command is None else pulse.command,
            "A" if pulse.command is None else "(command)",
            pulse.pulse_s,
            self.test.period * self.allocator.n,
        )
        return self.test.report()

    def abort(self, why: str = "aborted by operator") -> None:
        """End the test now (the pulse under way stops at once)."""
        if self.test is not None and self.test.state == "running":
            self.test.stop(why)
            log.warning("commissioning aborted: %s", why)

    def report(self) -> dict[str, Any] | None:
        """The test's state and results (None if none was started)."""
        return None if self.test is None else self.test.report()

    def tick(self, res: TickResult, now: float) -> TickResult:
        """Add the pulse under way to the tick's currents; stop when the vehicle is not held."""
        test = self.test
        assert test is not None
        if res.mode is not Mode.ACTIVE:
            test.stop(f"vehicle not active ({res.reason})")
            log.warning("commissioning stopped: vehicle not active (%s)", res.reason)
            return res
        if not res.enabled.all():
            out = ", ".join(d for d, e in zip(DOFS, res.enabled.tolist(), strict=True) if not e)
            test.vehicle_not_held(f"{out} no longer held")
        extra = test.extra(now)
        if not any(extra):
            return res
        limit = self.allocator.i_limit
        currents = np.clip(res.currents + np.asarray(extra), -limit, limit)
        return dataclasses.replace(res, currents=currents)

    def update(self, now: float, state: Any, forces: list[float], sigma: list[float]) -> None:
        """Feed the test the state now and the thrust sent; log each new result."""
        test = self.test
        assert test is not None
        before = len(test.results)
        test.update(now, state.v.tolist(), state.valid.tolist(), forces, sigma)
        for r in test.results[before:]:
            level = logging.INFO if r.verdict == "ok" else logging.WARNING
            gain = "n/a" if r.gain is None else f"{r.gain:+.2f}"
            log.log(
                level,
                "commissioning: thruster %s %s (gain %s) %s",
                r.thruster,
                r.verdict,
                gain,
                r.note,
            )
        if test.state != "running":
            log.info("commissioning %s%s", test.state, f": {test.why}" if test.why else "")
