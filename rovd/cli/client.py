"""The client side of the command socket, shared by ``rovctl`` and ``rovd commission``: one
REQ socket per request with a bounded wait, the session and sequence numbers every command
carries, the telemetry subscription, and the CURVE keys. Light on imports (zmq, no pydantic):
an e-stop typed as a new process goes through here.
"""

from __future__ import annotations

import getpass
import itertools
import json
import os
from pathlib import Path
from typing import Any

import zmq


class NoDaemon(Exception):
    """Nothing answered at the endpoint."""


def load_key(value: str, secret: bool = False) -> bytes:
    """A Z85 key given inline or as a ZeroMQ certificate file."""
    import zmq.auth

    if Path(value).is_file():
        public, sec = zmq.auth.load_certificate(value)
        key = sec if secret else public
        if key is None:
            raise ValueError(f"{value}: no {'secret' if secret else 'public'} key in it")
        return key
    return value.encode()


def curve_keys(
    server_key: str | None, client_cert: str | None
) -> tuple[bytes, bytes, bytes] | None:
    """The CURVE keys of a client, ``(server public, client public, client secret)``, from the
    daemon's public key (Z85 or a certificate file) and this client's secret certificate file;
    None when neither is given (no CURVE).

    Raises:
        ValueError: only one of the two is given, or the certificate holds no secret key.
        OSError: a file cannot be read.
    """
    if not (server_key or client_cert):
        return None
    if not (server_key and client_cert):
        raise ValueError("CURVE needs both --server-key and --client-cert")
    import zmq.auth

    public, secret = zmq.auth.load_certificate(client_cert)
    if secret is None:
        raise ValueError(f"{client_cert}: not a secret certificate")
    return load_key(server_key), public, secret


class Client:
    """One REQ socket per request to the command endpoint, with a bounded wait per request.

    Each Client is one session: a random id and a sequence number counting from 1, so nothing
    depends on the wall clock or on what another rovctl sent.
    """

    def __init__(self, endpoint: str, timeout_s: float, curve: tuple[bytes, bytes, bytes] | None):
        self.endpoint = endpoint
        self.timeout_s = timeout_s
        self.ctx = zmq.Context()
        self.curve = curve
        # os.uname and os.urandom: what socket.gethostname and secrets.token_hex return, without
        # importing those modules (milliseconds an e-stop would wait for)
        self.client = f"rovctl:{getpass.getuser()}@{os.uname().nodename}"[:64]
        self.session = os.urandom(8).hex()
        self._seq = itertools.count(1)

    def _socket(self, kind: int) -> zmq.Socket:
        s = self.ctx.socket(kind)
        s.setsockopt(zmq.LINGER, 0)
        if self.curve is not None:
            s.curve_serverkey, s.curve_publickey, s.curve_secretkey = self.curve
        return s

    def request(self, body: dict[str, Any]) -> dict[str, Any]:
        _check_ipc(self.endpoint)
        body = {**body, "client": self.client, "session": self.session, "seq": next(self._seq)}
        s = self._socket(zmq.REQ)
        try:
            s.connect(self.endpoint)
            s.send(json.dumps(body).encode())
            if not s.poll(int(self.timeout_s * 1000)):
                raise NoDaemon(f"no reply from {self.endpoint} within {self.timeout_s:g} s")
            return json.loads(s.recv())
        finally:
            s.close(linger=0)

    def subscribe(self, endpoint: str) -> zmq.Socket:
        from rovd.ops.telemetry import TOPIC

        _check_ipc(endpoint)
        s = self._socket(zmq.SUB)
        # Keep only the newest record: a slow reader sees the latest state, not a backlog.
        s.setsockopt(zmq.CONFLATE, 1)
        s.subscribe(TOPIC)
        s.connect(endpoint)
        return s

    def close(self) -> None:
        self.ctx.term()


def _check_ipc(endpoint: str) -> None:
    if endpoint.startswith("ipc://") and not endpoint.startswith("ipc://@"):
        path = endpoint[len("ipc://") :]
        if not os.path.exists(path):
            raise NoDaemon(f"no daemon at {endpoint} (no such socket; is rovd running?)")
