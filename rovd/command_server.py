"""The command server: a ZeroMQ ROUTER on ``ops.command_endpoint`` in the daemon's event loop.

Clients send one JSON request per message (a REQ socket, as ``rovctl`` does, or a DEALER with an
empty delimiter frame); every request gets exactly one reply on the same envelope. The server
only moves bytes: ``submit(payload, reply)`` (``rovd.operations``) validates and queues the
request, and calls ``reply(dict)`` when it is answered, at once or at the next tick boundary.

CURVE (``ops.curve``): the sockets get the server's key pair and a ZAP authenticator admits only
the configured client public keys; an unknown client's handshake fails and it gets nothing.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import socket
from collections.abc import Callable
from pathlib import Path
from typing import Any

import zmq
import zmq.asyncio
import zmq.auth
from zmq.auth.asyncio import AsyncioAuthenticator

from .command import encode
from .config import CurveConfig

log = logging.getLogger("rovd.command")

MAX_REQUEST_BYTES = 64 * 1024  # ZeroMQ drops a longer message (and the peer) before we see it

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
    ):
        self.endpoint = endpoint
        self.submit = submit
        prepare_ipc(endpoint)
        self.sock = ctx.socket(zmq.ROUTER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.setsockopt(zmq.MAXMSGSIZE, MAX_REQUEST_BYTES)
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

    def start(self) -> None:
        self._tasks = [
            asyncio.create_task(self._receive(), name="command-recv"),
            asyncio.create_task(self._send(), name="command-send"),
        ]
        log.info("command server on %s", self.endpoint)

    async def _receive(self) -> None:
        while True:
            frames = await self.sock.recv_multipart()
            if len(frames) < 2:  # a ROUTER message always starts with the peer's identity
                continue
            envelope, payload = frames[:-1], frames[-1]
            self.received += 1

            def reply(doc: dict[str, Any], envelope: list[bytes] = envelope) -> None:
                self._out.put_nowait((envelope, doc))  # encoded by _send, outside the tick

            self.submit(payload, reply)
            # Awaiting a message that is already queued does not yield to the event loop; yield
            # so a burst of requests cannot hold off the control loop's timer past a deadline.
            await asyncio.sleep(0)

    async def _send(self) -> None:
        while True:
            envelope, doc = await self._out.get()
            try:
                await self.sock.send_multipart([*envelope, encode(doc)], flags=zmq.NOBLOCK)
            except zmq.Again:  # the peer's queue is full: it loses this reply, the loop goes on
                log.warning("reply dropped: client not reading")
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
