"""The command lines: ``rovd`` (sim, run, probe, report, identify, log convert, foxglove,
commission), ``rovctl``; the bench's ``rov-hil`` builds on their parts (``common``, ``argtypes``).

``main`` imports its subcommands only when called, so ``rovctl`` does not load the simulator.
"""

from typing import TYPE_CHECKING

from rovd.lazy import lazy_exports

if TYPE_CHECKING:
    from rovd.cli.common import version

__all__ = ["main", "version"]

__getattr__, __dir__ = lazy_exports(__name__, {"rovd.cli.common": ("version",)})


def main(argv: list[str] | None = None) -> int:
    """``rovd``: see :mod:`rovd.cli.app`."""
    from rovd.cli.app import main as _main

    return _main(argv)
