"""The command lines: ``rovd`` (sim, run, probe, report), ``rovctl``.

``main`` imports its subcommands only when called, so ``rovctl`` does not load the simulator.
"""

__all__ = ["main", "version"]


def version() -> str:
    """The installed distribution's version, for ``--version``."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as _version

    try:
        return _version("rovd")
    except PackageNotFoundError:  # run from a checkout that was never installed
        return "unknown (not installed)"


def main(argv: list[str] | None = None) -> int:
    """``rovd``: see :mod:`rovd.cli.app`."""
    from rovd.cli.app import main as _main

    return _main(argv)
