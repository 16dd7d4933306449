"""Turn SIGTERM/SIGINT into task cancellation so ``finally: await backend.stop()`` runs.

A signal's default action would kill the process with the last setpoint still applied until the
amplifiers' own timeout; cancelling the main task instead unwinds through the code that zeroes
the thrusters (DESIGN.md "Safe by default").
"""

from __future__ import annotations

import asyncio
import signal
from collections.abc import Iterable

DEFAULT_SIGNALS = (signal.SIGTERM, signal.SIGINT)


def cancel_on_signals(
    task: asyncio.Task[object], signals: Iterable[signal.Signals] = DEFAULT_SIGNALS
) -> None:
    """On any of ``signals``, cancel ``task`` (call from inside the running loop)."""
    loop = asyncio.get_running_loop()
    for sig in signals:
        loop.add_signal_handler(sig, task.cancel)
