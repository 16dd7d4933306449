"""Where the daemon's operator sockets are, read without the configuration models.

The rules of an endpoint (its scheme and port, loopback or not, ``{runtime}``) live here, so the
pydantic model (:class:`rovd.config.ops.OpsConfig`) and a client that must not wait for pydantic
and numpy to import (``rovctl estop``, ``reset``, ``status``) apply the same ones.

:func:`read_endpoints` takes from a configuration file only ``[ops]`` ``command_endpoint`` and
``telemetry_endpoint`` (standard library ``tomllib``): whatever else the file holds is the
daemon's to validate, so a bad value elsewhere, or a TOML syntax error outside ``[ops]``, never
keeps an e-stop from being sent.
"""

from __future__ import annotations

import ipaddress
import os
import re
from pathlib import Path
from typing import Any, NamedTuple
from urllib.parse import urlsplit

COMMAND_ENDPOINT = "ipc://{runtime}/command.sock"
TELEMETRY_ENDPOINT = "ipc://{runtime}/telemetry.sock"


def check_endpoint(value: str) -> str:
    """``value`` if it is an endpoint rovd can bind or connect to.

    Raises:
        ValueError: not ``ipc://``, ``tcp://`` or ``inproc://``, or a tcp:// one without port.
    """
    if not value.startswith(("ipc://", "tcp://", "inproc://")):
        raise ValueError("must be an ipc://, tcp:// or inproc:// endpoint")
    if value.startswith("tcp://"):
        rest = urlsplit(value).netloc or value[len("tcp://") :]
        if ":" not in rest:
            raise ValueError("a tcp:// endpoint needs a port, e.g. tcp://127.0.0.1:5570")
    return value


def is_loopback_endpoint(endpoint: str) -> bool:
    """True for ``ipc://``/``inproc://`` and ``tcp://`` on a loopback address (127.0.0.0/8, ::1,
    ``localhost``); False for a wildcard (``*``, ``0.0.0.0``) or any other host."""
    if endpoint.startswith(("ipc://", "inproc://")):
        return True
    if not endpoint.startswith("tcp://"):
        return False
    host = endpoint[len("tcp://") :].rsplit(":", 1)[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # "*", an interface name or a DNS name: not provably loopback
        return False


def runtime_dir(env: dict[str, str] | None = None) -> Path:
    """Where the ipc sockets live: systemd's ``$RUNTIME_DIRECTORY`` (``RuntimeDirectory=rovd``),
    else ``/run/rovd`` if it exists (a client of the service), else ``$XDG_RUNTIME_DIR/rovd``,
    else ``/tmp/rovd-<uid>``."""
    env = dict(os.environ) if env is None else env
    if env.get("RUNTIME_DIRECTORY"):
        return Path(env["RUNTIME_DIRECTORY"].split(":")[0])
    if Path("/run/rovd").is_dir():
        return Path("/run/rovd")
    if env.get("XDG_RUNTIME_DIR"):
        return Path(env["XDG_RUNTIME_DIR"]) / "rovd"
    return Path(f"/tmp/rovd-{os.getuid()}")


def resolve_endpoint(endpoint: str, env: dict[str, str] | None = None) -> str:
    """``endpoint`` with ``{runtime}`` replaced by ``runtime_dir()``."""
    if "{runtime}" not in endpoint:
        return endpoint
    return endpoint.replace("{runtime}", str(runtime_dir(env)))


class EndpointsError(ValueError):
    """The endpoints could not be read from a file; the message names it (and the field)."""


class Endpoints(NamedTuple):
    """``[ops]`` endpoints of a configuration file, ``{runtime}`` not yet resolved; ``note``:
    what was set aside to read them (a TOML error outside ``[ops]``), else empty."""

    command: str
    telemetry: str
    source: Path
    note: str = ""


_HEADER = re.compile(r"\s*\[\s*([^\]\s]+)\s*\]\s*(?:#.*)?$")


def _ops_section(text: str) -> str:
    """The lines of the ``[ops]`` table alone (its header up to the next table's)."""
    out: list[str] = []
    inside = False
    for line in text.splitlines():
        if line.lstrip().startswith("["):  # a table's header, or an array of tables'
            m = _HEADER.match(line)
            inside = m is not None and m[1] == "ops"
        if inside:
            out.append(line)
    return "\n".join(out)


def read_endpoints(path: str | os.PathLike[str]) -> Endpoints:
    """The ``[ops]`` endpoints of the configuration at ``path`` (the defaults where it sets
    none), checked as the daemon checks them.

    Raises:
        EndpointsError: the file cannot be read, its ``[ops]`` table is not valid TOML, or an
            endpoint there is refused.
    """
    import tomllib  # here: with --endpoint, rovctl never reads a file

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise EndpointsError(f"{p}: cannot read: {e}") from None
    note = ""
    try:
        data: dict[str, Any] = tomllib.loads(text)
    except tomllib.TOMLDecodeError as whole:
        # The rest of the file is the daemon's business: read [ops] on its own.
        try:
            data = tomllib.loads(_ops_section(text))
        except tomllib.TOMLDecodeError as e:
            raise EndpointsError(f"{p}: [ops]: not valid TOML: {e}") from None
        note = f"{p}: not valid TOML outside [ops] ({whole}); [ops] read on its own"
    ops = data.get("ops", {})
    if not isinstance(ops, dict):
        raise EndpointsError(f"{p}: ops: must be a table")
    found = {}
    for key, default in (
        ("command_endpoint", COMMAND_ENDPOINT),
        ("telemetry_endpoint", TELEMETRY_ENDPOINT),
    ):
        value = ops.get(key, default)
        if not isinstance(value, str):
            raise EndpointsError(f"{p}: ops.{key}: must be a string (got {value!r})")
        try:
            found[key] = check_endpoint(value)
        except ValueError as e:
            raise EndpointsError(f"{p}: ops.{key}: {e} (got {value!r})") from None
    return Endpoints(found["command_endpoint"], found["telemetry_endpoint"], p, note)
