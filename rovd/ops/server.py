"""The command server: a ZeroMQ ROUTER on ``ops.command_endpoint`` in the daemon's event loop.

Clients send one JSON request per message (a REQ socket, as ``rovctl`` does, or a DEALER with an
empty delimiter frame); every request gets exactly one reply on the same envelope. The server
only moves bytes: ``submit(payload, reply)`` (``rovd.ops.operations``) validates and queues the
request, and calls ``reply(dict)`` when it is answered, at once or at the next tick boundary.

CURVE (``ops.curve``): the sockets get the server's key pair and a ZAP authenticator admits only
the configured client public keys; an unknown client's handshake fails and it gets nothing.

Every message is answered or dropped with a logged, counted reason (``dropped``): a message up to
``SOCKET_MAX_BYTES`` reaches ``submit``, which refuses one over ``MAX_REQUEST_BYTES`` with
``too_large``; only a longer one is cut by ZeroMQ itself (with the connection: the bound on what
one peer can make the daemon buffer). The receive and send tasks are supervised: an unexpected
exception is logged and the task restarted, at most ``MAX_RESTARTS`` times in
``RESTART_WINDOW_S``; past that ``on_fatal(reason)`` is called (the daemon faults).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import socket
import time
from collections import deque
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

import zmq
import zmq.asyncio
import zmq.auth
from zmq.auth.asyncio import AsyncioAuthenticator

from rovd.config import CurveConfig
from rovd.ops.messages import MAX_REQUEST_BYTES, CommandError, ErrorCode, encode, error_reply

log = logging.getLogger("rovd.command")

# Above MAX_REQUEST_BYTES, so a request too long still arrives and is refused with a reply.
SOCKET_MAX_BYTES = 16 * MAX_REQUEST_BYTES
MAX_RESTARTS = 10
RESTART_WINDOW_S = 60.0

Submit = Callable[[bytes, Callable[[dict[str, Any]], None]], None]


class _AllowedKeys:
    """ZAP credentials provider: admits exactly the listed Z85 public keys."""

    def __init__(self, keys: list[str]):
        self.keys = frozenset(k.encode() for k in keys)

    def callback(self, domain: str, key: bytes) -> bool:
        ok = key in self.keys
        if not ok:
            log.warning("CURVE client refused: unknown public key %s", key.decode(errors="replace"))
        return ok


class Curve:
    """The server side of CURVE for every socket of one context: key pair and ZAP handler."""

    def __init__(self, ctx: zmq.asyncio.Context, cfg: CurveConfig):
        assert cfg.server_secret_file is not None
        public, secret = zmq.auth.load_certificate(cfg.server_secret_file)
        if secret is None:
            raise ValueError(f"{cfg.server_secret_file}: no secret key in this certificate")
        self.public, self.secret = public, secret
        self.handshake_ms = int(cfg.handshake_timeout_s * 1000)
        self.auth = AsyncioAuthenticator(ctx)
        self.auth.start()
        self.auth.configure_curve_callback("*", _AllowedKeys(cfg.client_public_keys))

    def secure(self, sock: zmq.Socket) -> None:
        sock.curve_secretkey = self.secret
        sock.curve_publickey = self.public
        sock.curve_server = True
        sock.setsockopt(zmq.HANDSHAKE_IVL, self.handshake_ms)

    def stop(self) -> None:
        self.auth.stop()


def prepare_ipc(endpoint: str) -> None:
    """Create the directory of an ``ipc://`` socket (owner and group only).

    Raises:
        RuntimeError: another process is listening on that socket (ZeroMQ would silently take
            the path over, and that daemon's operators would reach this one instead).
    """
    if not endpoint.startswith("ipc://") or endpoint.startswith("ipc://@"):
        return
    path = Path(endpoint[len("ipc://") :])
    path.parent.mkdir(mode=0o750, parents=True, exist_ok=True)
    if path.exists():
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as probe:
            try:
                probe.connect(str(path))
            except OSError:
                return  # a stale socket file from a previous run: ZeroMQ replaces it
        raise RuntimeError(f"{endpoint}: another process is listening there (a second rovd?)")


class CommandServer:
    def __init__(
        self,
        ctx: zmq.asyncio.Context,
        endpoint: str,
        submit: Submit,
        curve: Curve | None = None,
        on_fatal: Callable[[str], None] | None = None,
    ):
        self.endpoint = endpoint
        self.submit = submit
        self.on_fatal = on_fatal
        prepare_ipc(endpoint)
        self.sock = ctx.socket(zmq.ROUTER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.setsockopt(zmq.MAXMSGSIZE, SOCKET_MAX_BYTES)
        if curve is not None:
            curve.secure(self.sock)
        try:
            self.sock.bind(endpoint)
        except zmq.ZMQError:
            self.sock.close(linger=0)
            raise
        self._out: asyncio.Queue[tuple[list[bytes], dict[str, Any]]] = asyncio.Queue()
        self._tasks: list[asyncio.Task] = []
        self.received = 0
        self.dropped = 0  # messages or replies given up, each with a logged reason
        self.restarts = 0
        self.failed: str | None = None  # why the server gave up, once it has

    def start(self) -> None:
        self._tasks = [
            asyncio.create_task(self._supervise("receive", self._receive), name="command-recv"),
            asyncio.create_task(self._supervise("send", self._send), name="command-send"),
        ]
        log.info("command server on %s", self.endpoint)

    async def _supervise(self, name: str, run: Callable[[], Awaitable[None]]) -> None:
        """Run ``run`` for ever: restart it after an exception, give up (``on_fatal``) after
        too many restarts in a short time (a socket that keeps failing will not recover)."""
        recent: deque[float] = deque()
        while True:
            try:
                await run()
                reason = f"{name} task ended"
            except asyncio.CancelledError:
                raise
            except Exception as e:
                reason = f"{name} task failed: {e!r}"
                log.exception("command server: %s", reason)
            now = time.monotonic()
            recent.append(now)
            while recent and now - recent[0] > RESTART_WINDOW_S:
                recent.popleft()
            if len(recent) > MAX_RESTARTS or self.sock.closed:
                self.failed = f"{reason}; {len(recent)} restarts in {RESTART_WINDOW_S:g} s"
                log.error("command server stopped: %s", self.failed)
                if self.on_fatal is not None:
                    self.on_fatal(self.failed)
                return
            self.restarts += 1
            log.warning("command server: restarting the %s task (%s)", name, reason)
            await asyncio.sleep(0.01 * len(recent))  # do not spin on a failing socket

    def _drop(self, why: str) -> None:
        self.dropped += 1
        log.warning("command dropped: %s (%d dropped so far)", why, self.dropped)

    async def _receive(self) -> None:
        while True:
            frames = await self.sock.recv_multipart()
            if len(frames) < 2:  # a ROUTER message always starts with the peer's identity
                self._drop("a message without an envelope")
                continue
            envelope, payload = frames[:-1], frames[-1]
            self.received += 1

            def reply(doc: dict[str, Any], envelope: list[bytes] = envelope) -> None:
                self._out.put_nowait((envelope, doc))  # encoded by _send, outside the tick

            try:
                self.submit(payload, reply)
            except Exception as e:  # submit answers every request; this is a bug in it
                log.exception("command server: submit failed on %d bytes", len(payload))
                reply(error_reply(CommandError(ErrorCode.INTERNAL, repr(e)[:200])))
            # Awaiting a message that is already queued does not yield to the event loop; yield
            # so a burst of requests cannot hold off the control loop's timer past a deadline.
            await asyncio.sleep(0)

    async def _send(self) -> None:
        while True:
            envelope, doc = await self._out.get()
            try:
                data = encode(doc)
            except Exception as e:  # a reply that cannot be encoded still gets an answer
                log.exception("command server: reply to %s not encodable", doc.get("cmd"))
                err = CommandError(ErrorCode.INTERNAL, f"reply not encodable: {e!r}"[:200])
                data = encode(error_reply(err, None, None))
            try:
                await self.sock.send_multipart([*envelope, data], flags=zmq.NOBLOCK)
            except zmq.Again:  # the peer's queue is full: it loses this reply, the loop goes on
                self._drop("reply not sent: client not reading")
            await asyncio.sleep(0)  # as in _receive: one reply, then let the loop tick

    async def close(self) -> None:
        # Replies already queued (e.g. "stopping") go out before the socket closes.
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(self._drain(), timeout=0.5)
        for t in self._tasks:
            t.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        self.sock.close(linger=0)

    async def _drain(self) -> None:
        while not self._out.empty():
            await asyncio.sleep(0.01)
