"""The report tests run a fake daemon's ticks: the operations tests' fixtures."""

from tests.ops.conftest import cfg, daemon, state

__all__ = ["cfg", "daemon", "state"]
