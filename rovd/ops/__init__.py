"""Operations: the JSON command interface (messages, handler, ZeroMQ server, per-session
sequence numbers ``sessions``, the ``params`` command and its file), telemetry, the live view
(``foxglove``) and systemd notification, hooked into the daemon's tick by
``operations.Operations``.

The names below load on first use (:mod:`rovd.lazy`): importing the package costs nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rovd.lazy import lazy_exports

if TYPE_CHECKING:
    from rovd.ops.handler import CommandHandler
    from rovd.ops.messages import CommandError, ErrorCode, Reply, command_schema, parse_request
    from rovd.ops.operations import Operations
    from rovd.ops.telemetry import TelemetryPublisher

__all__ = [
    "CommandError",
    "CommandHandler",
    "ErrorCode",
    "Operations",
    "Reply",
    "TelemetryPublisher",
    "command_schema",
    "parse_request",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "rovd.ops.handler": ("CommandHandler",),
        "rovd.ops.messages": (
            "CommandError",
            "ErrorCode",
            "Reply",
            "command_schema",
            "parse_request",
        ),
        "rovd.ops.operations": ("Operations",),
        "rovd.ops.telemetry": ("TelemetryPublisher",),
    },
)
