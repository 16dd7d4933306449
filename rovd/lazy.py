"""Lazy package exports (PEP 562): a package names its public API without importing it.

A package's ``__init__`` lists where each public name lives; the module is imported the first
time the name is read. So ``import rovd.control`` (or any light submodule under it, which imports
the package first) costs nothing, while ``from rovd.control import ControlCore`` works as if
the name had been imported eagerly. ``rovctl estop`` depends on this: it imports
``rovd.config.endpoints`` and may not wait for numpy or pydantic.

Usage, in a package's ``__init__.py``::

    __all__ = ["ControlCore", "Mode"]
    __getattr__, __dir__ = lazy_exports(__name__, {"rovd.control.core": ("ControlCore", "Mode")})
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any


def lazy_exports(
    package: str, where: Mapping[str, Sequence[str]]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of ``package`` for the names ``where`` lists.

    Args:
        package: the package's ``__name__``.
        where: module path → the public names it defines.

    Raises:
        ValueError: a name listed under two modules (the package would have two owners for it).
    """
    owner: dict[str, str] = {}
    for module, names in where.items():
        for name in names:
            if name in owner:
                raise ValueError(f"{package}: {name!r} listed in {owner[name]} and {module}")
            owner[name] = module

    def __getattr__(name: str) -> Any:
        module = owner.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        # Once: later look-ups are plain attribute reads of the package.
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(sys.modules[package]), *owner})

    return __getattr__, __dir__
