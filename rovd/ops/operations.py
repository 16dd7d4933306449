"""The daemon's operations side: commands, telemetry and sd_notify, hooked into the loop.

``Daemon`` owns one ``Operations``; the hooks are

- ``await start()`` in ``Daemon.run`` once the amplifiers are up: loads saved Ψ̂, binds the
  command and telemetry sockets (with CURVE if configured);
- ``before_tick(state, now)`` in ``Daemon.step`` after the state estimate: applies at most
  ``ops.max_requests_per_tick`` queued requests, watches the heartbeat (gain ramps advance in
  the core's tick, ``ControlCore.step_references``);
- ``after_tick(...)`` at the end of ``Daemon.step``: telemetry, ``READY=1`` after the first tick,
  ``STATUS=`` on a mode change, ``WATCHDOG=1`` while the tick is on time;
- ``stopping(reason)`` and ``await close()`` in the shutdown path.

``NullOps`` has the same hooks doing nothing, so the daemon calls them unconditionally.

Validation happens as a request arrives (in the server task, between ticks); the tick only
applies requests already validated, so a flood costs a tick at most a bounded number of
cheap applications. An ``estop`` is the exception: it is applied as it arrives (never queued,
never ``busy``) and refuses every change still queued, which was sent before it.

If the command server cannot be kept running (``CommandServer`` restarts its tasks a bounded
number of times), the vehicle is faulted: nobody could e-stop it any more.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import zmq
import zmq.asyncio

from rovd import DOFS
from rovd.config import RovdConfig, resolve_endpoint
from rovd.control.core import TickResult
from rovd.ops.handler import CommandHandler, Target
from rovd.ops.messages import READ_ONLY, CommandError, ErrorCode, error_reply
from rovd.ops.sdnotify import SdNotifier
from rovd.ops.server import CommandServer, Curve, prepare_ipc
from rovd.ops.telemetry import TelemetryPublisher, tick_record

log = logging.getLogger("rovd.ops")

TELEMETRY_HWM = 100  # records queued per subscriber: 1 s at 100 Hz

Reply = Callable[[dict[str, Any]], None]


class NullOps:
    """The operations hooks doing nothing: the daemon's until ``Operations`` starts, and for a
    daemon stepped without them (the lock-step bench). Each takes what its namesake takes."""

    async def start(self) -> None:
        return None

    def stopping(self, *_: Any) -> None:
        return None

    async def close(self) -> None:
        return None

    def before_tick(self, *_: Any) -> None:
        return None

    def after_tick(self, *_: Any) -> None:
        return None


class Operations:
    """Commands, telemetry and sd_notify of one daemon (the hooks above)."""

    def __init__(self, daemon: Target, cfg: RovdConfig, notifier: SdNotifier | None = None):
        self.daemon = daemon
        self.cfg = cfg
        self.ops = cfg.ops
        self.handler = CommandHandler(daemon, cfg.ops)
        self.notifier = SdNotifier.from_env() if notifier is None else notifier
        self.queue: deque[tuple[Any, Reply]] = deque()
        self.ctx: zmq.asyncio.Context | None = None
        self.curve: Curve | None = None
        self.server: CommandServer | None = None
        self.telemetry: TelemetryPublisher | None = None
        self.ticks = 0
        self.closing = False
        self._status: tuple[str, str] | None = None
        self.overrun_limit_s = cfg.daemon.overrun_limit_s
        self.period = 1.0 / cfg.control.rate_hz
        estimator = getattr(daemon, "estimator", None)  # its beliefs go into the telemetry
        self._belief = None if estimator is None else estimator.belief

    # ---- lifecycle -----------------------------------------------------------------------

    async def start(self) -> None:
        """Load saved estimates, bind the sockets. Raises on a socket that cannot be bound (an
        operator must be able to e-stop a running vehicle)."""
        if self.ops.params_file and Path(self.ops.params_file).exists():
            try:
                self.handler.params.load(Path(self.ops.params_file))
            except CommandError as e:
                log.error("not loading saved estimates: %s", e.message)
        for dof in DOFS:  # the stability limits status shows, computed before the loop runs
            self.handler.gain_limits(dof)
        if self.ops.command_endpoint is None and self.ops.telemetry_endpoint is None:
            return
        self.ctx = zmq.asyncio.Context()
        if self.ops.curve.enabled:
            self.curve = Curve(self.ctx, self.ops.curve)
            log.info("CURVE on; %d client key(s) admitted", len(self.ops.curve.client_public_keys))
        if self.ops.command_endpoint is not None:
            ep = resolve_endpoint(self.ops.command_endpoint)
            self.server = CommandServer(
                self.ctx, ep, self.submit, self.curve, on_fatal=self.server_failed
            )
            self.server.start()
        if self.ops.telemetry_endpoint is not None:
            ep = resolve_endpoint(self.ops.telemetry_endpoint)
            # A plain (blocking-API) socket on the same context: sent from the tick, NOBLOCK.
            # XPUB: the publisher sees whether anyone subscribes (no record built otherwise).
            pub = zmq.Context.shadow(self.ctx.underlying).socket(zmq.XPUB)
            pub.setsockopt(zmq.LINGER, 0)
            # A small queue per subscriber: one that cannot keep up loses old records rather
            # than reading ever older ones (``rovctl watch`` also conflates on its side).
            pub.setsockopt(zmq.SNDHWM, TELEMETRY_HWM)
            if self.curve is not None:
                self.curve.secure(pub)
            try:
                prepare_ipc(ep)
                pub.bind(ep)
            except BaseException:
                pub.close(linger=0)
                raise
            self.telemetry = TelemetryPublisher(pub, self.ops.telemetry_decimation)
            log.info("telemetry on %s, every %d tick(s)", ep, self.ops.telemetry_decimation)

    def stopping(self, reason: str) -> None:
        """The daemon is stopping: tell systemd, refuse what is still queued."""
        self.closing = True
        self.notifier.stopping(f"stopping: {reason}")
        self._refuse_queued(CommandError(ErrorCode.STOPPING, reason))

    def _refuse_queued(self, err: CommandError) -> None:
        while self.queue:
            req, reply = self.queue.popleft()
            self.handler.refused += 1
            self.handler.release(req, applied=False)
            reply(error_reply(err, req.cmd, req.seq))

    def server_failed(self, reason: str) -> None:
        """The command server is down for good: no operator can reach the vehicle, so it is
        faulted (zero current), with the reason."""
        log.error("command server down (%s): faulting, zero current", reason)
        self.daemon.core.fault(f"command server down: {reason}")

    async def close(self) -> None:
        if self.server is not None:
            await self.server.close()
        if self.telemetry is not None:
            self.telemetry.sock.close(linger=0)
        if self.curve is not None:
            self.curve.stop()
        if self.ctx is not None:
            self.ctx.destroy(linger=0)  # also closes a socket left by a failed start

    # ---- requests ------------------------------------------------------------------------

    def submit(self, raw: bytes, reply: Reply) -> None:
        """Validate ``raw`` now; answer a read-only request now, apply an e-stop now (and
        refuse the changes queued before it), queue any other change for the next tick
        boundary; refuse with ``busy`` past ``ops.max_pending``. Every request is answered:
        an unexpected error is logged and answered ``internal``."""
        try:
            req = self.handler.admit(raw)
        except CommandError as e:
            self.handler.refused += 1
            reply(error_reply(e))
            return
        except Exception as e:  # a decoder bug must cost one request, never the server
            self.handler.refused += 1
            log.exception("internal error admitting a request of %d bytes", len(raw))
            reply(error_reply(CommandError(ErrorCode.INTERNAL, repr(e)[:200])))
            return
        if req.cmd in READ_ONLY:
            reply(self.handler.apply(req, None, 0.0))
        elif req.cmd == "estop":
            reply(self.handler.apply(req, None, 0.0))
            core = self.daemon.core
            if self._status is not None:  # READY=1 waits for the first tick
                self._report_status(core.mode.value, core.reason)  # now, not at the next tick
            self._refuse_queued(CommandError(ErrorCode.REFUSED, "superseded by an e-stop"))
        elif self.closing:
            self.handler.release(req, applied=False)
            err = CommandError(ErrorCode.STOPPING, "daemon stopping")
            reply(error_reply(err, req.cmd, req.seq))
        elif len(self.queue) >= self.ops.max_pending:
            self.handler.release(req, applied=False)
            self.handler.refused += 1
            msg = f"{len(self.queue)} requests queued; try again"
            reply(error_reply(CommandError(ErrorCode.BUSY, msg), req.cmd, req.seq))
        else:
            self.queue.append((req, reply))

    # ---- the tick hooks -------------------------------------------------------------------

    def before_tick(self, state: Any, now: float) -> None:
        """At the tick boundary: apply queued requests, watch the heartbeat.

        At most ``ops.max_requests_per_tick`` requests, and no new one once
        ``ops.apply_budget_s`` has been spent (one is always applied): a trajectory or enable
        builds a move, which costs milliseconds, so a burst of them spreads over ticks.
        """
        t0 = time.perf_counter()
        budget = self.ops.apply_budget_s
        for k in range(min(len(self.queue), self.ops.max_requests_per_tick)):
            if k and time.perf_counter() - t0 > budget:
                break
            req, reply = self.queue.popleft()
            reply(self.handler.apply(req, state, now))
        self.handler.tick(now)

    def _report_status(self, mode: str, reason: str) -> None:
        """sd_notify ``READY=1`` with the first status, ``STATUS=`` on every change after."""
        if (mode, reason) == self._status:
            return
        text = f"{mode}: {reason}"
        if self._status is None:
            self.notifier.ready(text)
        else:
            self.notifier.status(text)
        self._status = (mode, reason)

    def after_tick(
        self,
        res: TickResult,
        state: Any,
        lateness_s: float,
        missed: int,
        compute_s: float,
        stale: Sequence[str],
    ) -> None:
        """After the setpoints went out: telemetry, sd_notify status and watchdog."""
        self.ticks += 1
        if self.telemetry is not None and self.telemetry.due():
            belief = None if self._belief is None else self._belief()
            rec = tick_record(self.ticks, res, state, stale, lateness_s, compute_s, missed, belief)
            self.telemetry.publish(rec)
        self._report_status(res.mode.value, res.reason)
        late = lateness_s + missed * self.period
        self.notifier.watchdog(healthy=late <= self.overrun_limit_s)
