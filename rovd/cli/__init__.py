"""The command lines: ``rovd`` (sim, run, probe, report), ``rovctl``.

``main`` imports its subcommands only when called, so ``rovctl`` does not load the simulator.
"""


def main(argv: list[str] | None = None) -> int:
    """``rovd``: see :mod:`rovd.cli.app`."""
    from rovd.cli.app import main as _main

    return _main(argv)
