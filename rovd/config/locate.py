"""Where a configuration file comes from when the command line names none.

In this order: the path given (``--config``), the environment variable, the system file under
``/etc/rovd``, then the example shipped in the package (the JHUROV of the paper's tables, or the
bench). A vehicle computer puts its own file in ``/etc/rovd``; a checkout or a fresh install runs
the examples with no path at all.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

ETC = Path("/etc/rovd")


class Kind(NamedTuple):
    """One kind of configuration file: its environment variable, system file and example.
    (A NamedTuple, not a dataclass: ``rovctl estop`` finds its config without importing
    dataclasses.)"""

    env: str
    etc_name: str
    example: str

    @property
    def help(self) -> str:
        """The lookup order, for a command line's ``--config`` help."""
        return f"default: ${self.env}, {ETC / self.etc_name}, else the packaged {self.example}"


VEHICLE = Kind("ROVD_CONFIG", "rovd.toml", "jhurov.toml")
BENCH = Kind("ROV_HIL_CONFIG", "hil.toml", "hil.toml")


def example(name: str) -> Path:
    """The path of an example file shipped in the package (``jhurov.toml``, ``hil.toml``, ...)."""
    from importlib import resources  # only when it is needed: rovctl estop may not wait for it

    return Path(str(resources.files("rovd.examples") / name))


def find_config(given: str | os.PathLike[str] | None, kind: Kind = VEHICLE) -> Path:
    """The configuration to load: ``given``, else ``$ENV``, else ``/etc/rovd/NAME``, else the
    packaged example. A path that is given (on the command line or in the environment) is used
    as it is, even if it does not exist, so that the loader's error names it."""
    if given is not None and str(given) != "":
        return Path(given)
    env = os.environ.get(kind.env)
    if env:
        return Path(env)
    system = ETC / kind.etc_name
    if system.is_file():
        return system
    return example(kind.example)
