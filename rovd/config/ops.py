"""Operations: the command server, telemetry, CURVE authentication, operator link, sd_notify."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from rovd.config.base import Positive, StrictModel
from rovd.config.endpoints import (  # the endpoint rules, shared with the light client path
    COMMAND_ENDPOINT,
    TELEMETRY_ENDPOINT,
    check_endpoint,
    is_loopback_endpoint,
    resolve_endpoint,
    runtime_dir,
)

__all__ = [
    "CurveConfig",
    "HeartbeatConfig",
    "OpsConfig",
    "Z85Key",
    "is_loopback_endpoint",
    "resolve_endpoint",
    "runtime_dir",
]

_Z85 = r"^[0-9A-Za-z.\-:+=^!/*?&<>()\[\]{}@%$#]{40}$"  # ZeroMQ's Z85 alphabet (RFC 32)
Z85Key = Annotated[str, Field(pattern=_Z85)]
"""A CURVE public key in Z85 text (40 characters), as ``zmq.curve_keypair()`` prints it."""


class CurveConfig(StrictModel):
    """CURVE encryption and authentication of the command and telemetry sockets.

    server_secret_file: a ZeroMQ certificate holding the server's secret key (``*.key_secret``
    from ``zmq.auth.create_certificates``); client_public_keys: the Z85 public keys admitted (a
    ZAP handler refuses every other key: CURVE without ZAP would admit any client);
    handshake_timeout_s [s]: bound on a CURVE handshake (ZeroMQ's default is 30 s).
    """

    enabled: bool = False
    server_secret_file: str | None = None
    client_public_keys: list[Z85Key] = []
    handshake_timeout_s: Positive = 5.0

    @model_validator(mode="after")
    def _complete(self) -> CurveConfig:
        if self.enabled and not self.server_secret_file:
            raise ValueError("curve.enabled needs server_secret_file")
        if self.enabled and not self.client_public_keys:
            raise ValueError("curve.enabled needs at least one entry in client_public_keys")
        return self


class HeartbeatConfig(StrictModel):
    """Operator link: once an operator has sent a ``heartbeat``, a gap longer than
    ``timeout_s`` [s] triggers ``action`` once (``hold``: every enabled DOF stops smoothly and
    holds station; ``disable``: every DOF disabled, zero current). Off when timeout_s is none."""

    timeout_s: Positive | None = None
    action: Literal["hold", "disable"] = "hold"


class OpsConfig(StrictModel):
    """How operators drive and watch the daemon.

    command_endpoint: the ROUTER socket of JSON requests (``rovctl``); telemetry_endpoint: the
    PUB socket of per-tick records (none = no telemetry); telemetry_decimation: publish every
    n-th tick; max_requests_per_tick: requests applied at one tick boundary (the rest wait for
    the next tick, so a flood never stretches a tick); apply_budget_s [s]: no further request
    is applied in a tick once this much time went to requests (one always is); max_pending:
    queued requests beyond which new ones are refused ``busy``; gain_ramp_s [s]: kp and kd move
    linearly to new values over this time so τ does not jump; require_seq: refuse a change
    (anything but status, config, estop) without a ``session`` and ``seq``; max_sessions: the
    sessions whose sequence numbers are remembered (the least recently used is forgotten
    first); params_file: JSON file of the adaptive estimates Ψ̂
    (loaded at start-up if present, written by ``params save``); curve, heartbeat: see their
    models. A tcp:// endpoint on a non-loopback address is refused unless CURVE is enabled.
    ``{runtime}`` in an endpoint is the runtime directory (``runtime_dir()``), the same for the
    daemon and ``rovctl``.
    """

    command_endpoint: str | None = COMMAND_ENDPOINT
    telemetry_endpoint: str | None = TELEMETRY_ENDPOINT
    telemetry_decimation: Annotated[int, Field(ge=1)] = 1
    max_requests_per_tick: Annotated[int, Field(ge=1, le=1000)] = 16
    apply_budget_s: Annotated[float, Field(gt=0, le=0.1)] = 0.002
    max_pending: Annotated[int, Field(ge=1)] = 256
    gain_ramp_s: Annotated[float, Field(ge=0, le=60)] = 1.0
    require_seq: bool = False
    max_sessions: Annotated[int, Field(ge=1, le=100_000)] = 1024
    params_file: str | None = None
    curve: CurveConfig = CurveConfig()
    heartbeat: HeartbeatConfig = HeartbeatConfig()

    @field_validator("command_endpoint", "telemetry_endpoint")
    @classmethod
    def _check_endpoint(cls, v: str | None) -> str | None:
        return None if v is None else check_endpoint(v)

    @model_validator(mode="after")
    def _curve_off_loopback(self) -> OpsConfig:
        for name in ("command_endpoint", "telemetry_endpoint"):
            ep = getattr(self, name)
            if ep is not None and not is_loopback_endpoint(ep) and not self.curve.enabled:
                raise ValueError(
                    f"{name} {ep!r} is reachable off this computer: enable curve (with "
                    "client_public_keys) or bind to ipc:// or tcp://127.0.0.1"
                )
        return self
