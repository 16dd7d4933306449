"""``rovd run``: the asyncio daemon on the vehicle computer.

One task per sensor driver keeps each sensor's latest measurement; the control loop wakes on an
absolute grid (``rovd.runtime.clock``) and, per tick, runs

    latest measurements -> estimator -> ControlCore (reference, controllers, failsafes,
    allocation) -> amplifiers (one setpoint per amplifier, every tick) -> run log

A tick that wakes late is run at once with the measured ``dt``; ticks it slept through are
skipped, not replayed, and counted (``missed``); one later than ``daemon.overrun_limit_s`` trips
the failsafe. Every way out (run_for_s, a signal of ``rovd.runtime.signals``, an exception)
zeroes every amplifier and logs the reason; the run log is best-effort and never one of them.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
import time
from typing import Any

import numpy as np

from rovd import DOFS, SENSORS
from rovd.config import RovdConfig
from rovd.control.allocation import Allocator
from rovd.control.core import ControlCore, Mode, TickResult
from rovd.control.gain_region import dof_gains_problem
from rovd.drivers import sensor_driver_class
from rovd.drivers.can import StartupError
from rovd.drivers.can.factory import make_backend
from rovd.estimation import make_estimator
from rovd.ops.operations import NullOps, Operations
from rovd.records.tick import TickRecord
from rovd.runtime.clock import LockstepClock, Tick, TimerfdClock
from rovd.runtime.commissioning import CommissionRun
from rovd.runtime.realtime import GcWatch, SlackCollector, apply_realtime, freeze_heap
from rovd.runtime.runlogs import RunLogs, open_run_logs
from rovd.runtime.signals import SignalPlan, exit_status, signal_name
from rovd.runtime.stages import StageTimes, format_summary
from rovd.runtime.status import belief_status, sensor_status
from rovd.runtime.supply import SupplyFeed
from rovd.runtime.thrustwatch import ThrustWatch

log = logging.getLogger("rovd")

SENSOR_NAMES = SENSORS


class Daemon:
    """The running controller: drivers, estimator, control core, thruster backend, run log.

    Size: the composition, and so longer than a part (about 400 lines): the wiring (``__init__``),
    the lifecycle (``run``, signals, shutdown) and the tick (``step``, kept whole because it is
    the order of the stages of ``rovd.runtime.stages``, read top to bottom). What it drives is
    each a class of its own: the thrust-direction check (:mod:`.thrustwatch`), the
    commissioning test (:mod:`.commissioning`), the run logs (:mod:`.runlogs`), the operator's
    interface (:mod:`rovd.ops.operations`), the status parts (:mod:`.status`).
    """

    def __init__(self, cfg: RovdConfig, clock: TimerfdClock | LockstepClock | None = None):
        self.cfg = cfg
        self.period = 1.0 / cfg.control.rate_hz
        self.allocator = Allocator(cfg.thrusters)
        self.core = ControlCore(cfg, self.allocator)
        for dof in DOFS:  # accepted outside the stability region only by an explicit "warn"
            if cfg.control.dof[dof].gain_region == "warn":  # type: ignore[index]
                bound = dof_gains_problem(cfg, dof)
                if bound is not None:
                    log.warning(
                        "control.dof.%s: gains outside the stability region (%s), run as "
                        'gain_region = "warn" says: %s',
                        dof,
                        bound.name,
                        bound.message,
                    )
        self.estimator = make_estimator(cfg)
        # Thrust-direction supervision: the estimator's state against the thrust sent.
        self.thrust_watch = ThrustWatch(cfg, self.allocator, self.estimator)
        self.commissioning = CommissionRun(cfg, self.core, self.allocator)  # ``rovd commission``
        # The supply voltage into the thrust curves (None: no curve thrusters, nothing to feed).
        self.supply = SupplyFeed.for_vehicle(cfg, self.allocator)
        self.drivers = {}
        for name in SENSOR_NAMES:
            sensor = cfg.sensors.get(name)
            if sensor.enabled:
                driver_class = sensor_driver_class(name)
                self.drivers[name] = driver_class(sensor.port, **sensor.driver_kwargs())
        # Amplifier status every few ticks (thrusters.can.status_period, 20 Hz by default),
        # not every tick: each received frame costs the CAN notifier thread ~100 µs of GIL
        # time that the loop then waits for; faults still arrive at once by EMCY and loss by
        # the heartbeat deadline. The drives' heartbeat watch outlasts any stall the loop
        # itself accepts.
        can_cfg = cfg.thrusters.can
        backend_settings = (
            {
                "status_period": can_cfg.status_period,
                "enable_timeout": can_cfg.enable_timeout,
                "stall_tolerance": cfg.daemon.overrun_limit_s,
            }
            if cfg.thrusters.backend == "cia402"
            else {}
        )
        self.backend = make_backend(cfg.thrusters, **backend_settings)
        self.clock = clock
        self.runlog: RunLogs | None = None
        self.realtime: dict[str, str] = {}
        self.stop_reason: str | None = None
        self.stop_signal: int | None = None
        self.signals_seen: dict[str, int] = {}
        self._stop = asyncio.Event()
        self.ticks = 0
        self.late_ticks = 0
        self.missed_ticks = 0
        self._prev_now: float | None = None
        self._start_t = 0.0
        self._enable_pending = list(cfg.daemon.enable_on_start)
        self.last: TickResult | None = None
        self.gc = GcWatch()
        self.slack_gc = SlackCollector()
        self._seen: dict[str, float] = {}
        self.worst_tick: tuple[float, float, int] = (0.0, 0.0, 0)  # lateness, compute, tick
        # Where each tick's time goes, by stage (rovctl status, the run's summary).
        self.stages = StageTimes()
        # Commands, telemetry, sd_notify: hooks that do nothing until ``run`` starts them.
        self.ops: Operations | NullOps = NullOps()

    # ---- lifecycle ----------------------------------------------------------------------

    def request_stop(self, reason: str) -> None:
        if self.stop_reason is None:
            self.stop_reason = reason
        self._stop.set()

    def _on_stop_signal(self, signum: int) -> None:
        name = signal_name(signum)
        self.signals_seen[name] = self.signals_seen.get(name, 0) + 1
        level = logging.INFO if exit_status(signum) == 0 else logging.WARNING
        log.log(level, "signal %s: stopping, zero current on every amplifier", name)
        if self.stop_signal is None and self.stop_reason is None:
            self.stop_signal = signum
        self.request_stop(f"signal {name}")

    def _on_reload_signal(self, signum: int) -> None:
        name = signal_name(signum)
        self.signals_seen[name] = self.signals_seen.get(name, 0) + 1
        log.warning(
            "signal %s: nothing reloaded, control goes on (gains, laws and estimates change "
            "through rovctl; a config change needs a restart)",
            name,
        )

    def status(self) -> dict[str, Any]:
        now = time.monotonic()
        return {
            "mode": self.core.mode.value,
            "reason": self.core.reason,
            "enabled": [DOFS[i] for i in range(4) if self.core.enabled[i]],
            "controllers": {d: law.label for d, law in zip(DOFS, self.core.laws, strict=True)},
            "ticks": self.ticks,
            "late_ticks": self.late_ticks,
            "missed_ticks": self.missed_ticks,
            "realtime": self.realtime,
            "sensors": {
                # at the last tick's time: what the loop decided (and simulated time in lock-step)
                n: sensor_status(
                    self.estimator, n, d, now if self._prev_now is None else self._prev_now
                )
                for n, d in self.drivers.items()
            },
            "estimation": belief_status(self.estimator),
            "amplifiers": [dataclasses.asdict(s) for s in self.backend.status()],
            "backend": self.backend.diagnostics(),
            "log": None if self.runlog is None else self.runlog.stats(),
            "tick_stages": self.stages.status(),
            "signals": dict(self.signals_seen),
            "thrust_check": self.thrust_status(),
            "supply": None if self.supply is None else self.supply.status(),
        }

    async def run(self) -> int:
        """Start everything, run the loop until stopped, zero the thrusters. Exit code."""
        held = [f"{n}: {e}" for n, d in self.drivers.items() if (e := d.held_elsewhere())]
        if held:  # another daemon reads these lines: starting would fight it for the vehicle
            log.error("refusing to start, serial port(s) in use: %s", "; ".join(held))
            return 2
        # First of all: from here on no signal ends the process with current flowing.
        signals = SignalPlan(self._on_stop_signal, self._on_reload_signal)
        signals.install()
        for name, why in signals.refused.items():
            log.warning("signal %s: cannot be handled here (%s)", name, why)
        self.realtime = apply_realtime(self.cfg.daemon.realtime)
        for k, v in self.realtime.items():
            (log.warning if v.startswith("refused") else log.info)("realtime %s: %s", k, v)
        tasks = [
            asyncio.create_task(d.run(lambda m: None), name=f"sensor-{n}")
            for n, d in self.drivers.items()
        ]
        code = 0
        try:
            await self.backend.start()
            self.backend.receive_in(asyncio.get_running_loop())
            log.info(
                "amplifiers ready, out of operation until a DOF is enabled: nodes %s",
                self.allocator.node_ids,
            )
            self.runlog = open_run_logs(self.cfg, isinstance(self.clock, LockstepClock))
            self.ops = Operations(self, self.cfg)
            await self.ops.start()
            # Freeze before the clock is armed: the collection it runs must not make tick 0 late.
            frozen = freeze_heap(self.cfg.daemon.realtime)
            if frozen:
                self.realtime["gc_freeze"] = frozen
            if self.cfg.daemon.realtime.gc_after_tick:
                self.slack_gc.start(frozen=bool(frozen))
                self.realtime["gc_after_tick"] = (
                    "ok" if self.slack_gc.active else "off (needs gc_freeze and the collector on)"
                )
                log.info("realtime gc_after_tick: %s", self.realtime["gc_after_tick"])
            if self.clock is None:
                early = self.cfg.daemon.realtime.wake_early(self.period)
                self.clock = TimerfdClock(self.period, wake_early=early)
                if early:
                    self.realtime["wake_early"] = f"ok {early * 1e6:.0f} µs"
                    log.info("realtime wake_early: %s", self.realtime["wake_early"])
            self._start_t = time.monotonic()
            self.gc.in_loop = True
            log.info("control loop at %.0f Hz", self.cfg.control.rate_hz)
            await self._loop()
        except Exception as e:  # every failure ends in zero current and a stated reason
            if isinstance(e, StartupError):  # expected (no bus, a drive silent): its message
                log.error("stopping: %s", e)  # names it; a traceback would bury it
            else:
                log.exception("stopping on exception: %r", e)
            self.core.fault(f"exception: {e!r}")
            self.stop_reason = self.stop_reason or f"exception: {e!r}"
            code = 1
        finally:
            self.slack_gc.stop()
            await self._shutdown(tasks)
            signals.restore()
        if code == 0 and self.stop_signal is not None:
            code = exit_status(self.stop_signal)
        self.gc.close()
        log.info(
            "loop: %d ticks, %d late, %d missed; worst lateness %.2f ms (compute %.2f ms, tick %d);"
            " spun %.2f s waiting for grid points; gc %s",
            self.ticks,
            self.late_ticks,
            self.missed_ticks,
            self.worst_tick[0] * 1e3,
            self.worst_tick[1] * 1e3,
            self.worst_tick[2],
            getattr(self.clock, "spun_s", 0.0),
            self.gc.summary(),
        )
        log.info(
            "tick stages p50/p99/max [µs] over the run: %s",
            format_summary(self.stages.summary("run")),
        )
        log.info(
            "stopped (%s); thrusters at zero current; exit %d", self.stop_reason or "done", code
        )
        return code

    async def _shutdown(self, tasks: list[asyncio.Task]) -> None:
        self.ops.stopping(self.stop_reason or "done")  # STOPPING=1, refuse queued requests
        with contextlib.suppress(Exception):
            self.backend.zero()
        with contextlib.suppress(Exception):
            await self.backend.stop()
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        for d in self.drivers.values():
            with contextlib.suppress(Exception):
                d.close()
        if self.clock is not None:
            self.clock.close()
        if self.runlog is not None:
            with contextlib.suppress(Exception):  # best-effort: close() does not raise anyway
                self.runlog.write_summary("stages", self.stages.summary("run"))
                self.runlog.close()
        with contextlib.suppress(Exception):
            await self.ops.close()

    # ---- the loop -----------------------------------------------------------------------

    async def _loop(self) -> None:
        run_for = self.cfg.daemon.run_for_s
        assert self.clock is not None
        while not self._stop.is_set():
            tick = await self.clock.next_tick()
            if run_for is not None and tick.now - self._start_t >= run_for:
                self.request_stop(f"run_for_s = {run_for:g} s elapsed")
                break
            self.gc.in_tick = True
            try:
                self.step(tick)
            finally:
                self.gc.in_tick = False
            self.slack_gc.collect_due()  # after the setpoints went: never inside a tick

    def _try_enable(self, state: Any, now: float) -> None:
        want = self._enable_pending
        idx = [DOFS.index(d) for d in want]
        if all(bool(state.valid[i]) for i in idx):
            self._enable_pending = []
            try:
                self.core.enable(want, state, now)
            except RuntimeError as e:  # the envelope refuses it: say why, stay off
                log.error("not enabling %s: %s", ",".join(want), e)
                return
            log.info("enabled %s (bumpless, from the current state)", ",".join(want))
        elif now - self._start_t > self.cfg.daemon.start_timeout_s:
            bad = [DOFS[i] for i in idx if not state.valid[i]]
            log.error(
                "not enabling %s: no fresh state after %.0f s",
                ",".join(bad),
                self.cfg.daemon.start_timeout_s,
            )
            self._enable_pending = []

    def step(self, tick: Tick) -> TickResult:
        """One tick: the whole path from measurements to amplifier setpoints."""
        ns = time.perf_counter_ns
        marks = self.stages.marks  # stage boundaries, see rovd.runtime.stages.STAGES
        marks[0] = t_wake = ns()
        now = tick.now
        dt = 0.0 if self._prev_now is None else now - self._prev_now
        self._prev_now = now
        latest = {n: d.latest for n, d in self.drivers.items()}
        marks[1] = ns()
        state = self.estimator.update(latest, now)
        stale = self.estimator.stale_sensors(self.drivers, now)  # the one freshness rule
        suspect = self.estimator.suspect_sensors(self.drivers, now)  # physically impossible
        if self.supply is not None:  # curve thrusters: this tick's voltage, before allocation
            self.supply.update(self.estimator, latest.get("power"), now)
        marks[2] = ns()
        if self._enable_pending and self.core.mode is not Mode.FAULT:
            self._try_enable(state, now)
        self.ops.before_tick(state, now)  # queued requests apply at the tick boundary
        marks[3] = ns()
        lateness = tick.lateness + tick.missed * self.period
        if self.last is not None and self.last.mode is Mode.FAULT and self.core.mode is Mode.OFF:
            self.backend.reinit()  # the operator's reset: bring back drives that dropped out
        amp_faults = self.backend.faults(now, lateness)
        marks[4] = ns()
        # The core's tick in its three stages, each timed here (the core reads no clock).
        frame = self.core.step_references(
            now,
            dt,
            state,
            stale,
            amp_faults,
            lateness,
            suspect_sensors=suspect,
            dof_faults=self.thrust_watch.dof_faults,
        )
        marks[5] = ns()
        self.core.step_control(frame)
        marks[6] = ns()
        res = self.core.step_allocation(frame)
        marks[7] = t_send = ns()
        if self.commissioning.running:
            res = self.commissioning.tick(res, now)
        tx0 = getattr(self.backend, "transmit_ns", 0)
        asked = res.currents.tolist()  # Python floats: the backend does scalar work on them
        sent = self.backend.send(asked, enable=res.mode.thrusting)
        if list(sent) != asked:
            # Log and telemetry show what the amplifiers were sent (zeros while they are
            # being enabled or are unhealthy), not what the controllers asked for.
            res = dataclasses.replace(res, currents=np.asarray(sent, dtype=float))
        t_sent = time.monotonic()
        marks[8] = marks[9] = t_done = ns()
        # Supervision of what was just sent (after the frames: it never delays a setpoint).
        if self.thrust_watch.check is not None or self.commissioning.test is not None:
            forces = self.allocator.forces_for(sent).tolist()
            sigma = [self.estimator.kf[d].sigma[1] for d in DOFS]
            if self.thrust_watch.check is not None:
                self.thrust_watch.update(now, state, forces, sigma)
            if self.commissioning.running:
                self.commissioning.update(now, state, forces, sigma)
        marks[10] = ns()
        send_ns = getattr(self.backend, "transmit_ns", 0) - tx0
        compute = (t_done - t_wake) * 1e-9
        send = (t_done - t_send) * 1e-9
        self.ticks += 1
        if lateness > self.worst_tick[0]:
            self.worst_tick = (lateness, compute, self.ticks)
        if tick.missed or tick.lateness > self.period:
            self.late_ticks += 1
            self.missed_ticks += tick.missed
            timeout = self.cfg.thrusters.command_timeout
            if res.mode.thrusting and timeout is not None and lateness > timeout:
                # Below the overrun limit no failsafe trips, but the drives' own command
                # timeout did: thrust was off meanwhile, and the operator is told.
                log.warning(
                    "loop stalled: tick %.0f ms late (%d grid points missed), past the drives' "
                    "command timeout (%.0f ms): they held zero current for up to %.0f ms",
                    lateness * 1e3,
                    tick.missed,
                    timeout * 1e3,
                    (lateness - timeout + self.period) * 1e3,
                )
        for events in (self.estimator.events, self.core.events):  # the estimator's come first
            for level, event in events:
                log.log(level, "%s", event)
            events.clear()
        # Sample age: how old the samples that arrived since the last tick are when their
        # effect leaves on CAN (the oldest of them; NaN when none arrived).
        fresh = [m.t for n, m in latest.items() if m is not None and m.t > self._seen.get(n, -1)]
        for n, m in latest.items():
            if m is not None:
                self._seen[n] = m.t
        age_ms = (t_sent - min(fresh)) * 1e3 if fresh else math.nan
        if self.runlog is not None and self.ticks % self.cfg.daemon.log.decimation == 0:
            self._log_row(res, state, tick, compute, send, age_ms)
        self.last = res
        marks[11] = ns()
        self.ops.after_tick(res, state, tick.lateness, tick.missed, compute, stale)
        marks[12] = ns()
        self.stages.record(send_ns, lateness, now)
        return res

    # ---- for the operator's commands (rovd.ops.handler) ---------------------------------

    def commission_start(self, now: float) -> dict[str, Any]:
        """Start the commissioning test (:meth:`.commissioning.CommissionRun.start`).

        Raises:
            RuntimeError: a test is running, not every DOF is enabled, or a trial is running.
        """
        return self.commissioning.start(now)

    def commission_abort(self, why: str = "aborted by operator") -> None:
        """End the commissioning test now (the pulse under way stops at once)."""
        self.commissioning.abort(why)

    def commission_report(self) -> dict[str, Any] | None:
        """The commissioning test's state and results (None if none was started)."""
        return self.commissioning.report()

    def reset_thrust_check(self) -> None:
        """The operator's reset: the doubted DOFs may be enabled again, the check starts over."""
        self.thrust_watch.reset()
        self.core.dof_faults = {}

    def thrust_status(self) -> dict[str, Any]:
        """The thrust-direction check for status (:meth:`.thrustwatch.ThrustWatch.status`)."""
        return self.thrust_watch.status()

    def _log_row(
        self, res: TickResult, state: Any, tick: Tick, compute: float, send: float, age_ms: float
    ) -> None:
        # Numbers only, here on the loop's thread; the writer threads format them.
        lateness = tick.lateness + tick.missed * self.period
        belief = self.estimator.belief()
        rec = TickRecord.of(res, state, lateness, tick.missed, compute, send, age_ms, belief)
        assert self.runlog is not None
        self.runlog.write(tick.now, rec)
