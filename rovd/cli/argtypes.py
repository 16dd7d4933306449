"""Option value checks for ``argparse`` ``type=``: a bad value is refused while the command line
is parsed, as one line naming the option (``rovd probe: argument --duration: must be a positive
number of seconds (got '-1')``), exit status 2, before anything is loaded or started.

Light on imports: ``rovctl`` parses its command line with these before every e-stop.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from rovd import DOFS


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite (got {text!r})")
    return value


def positive(unit: str = "") -> Callable[[str], float]:
    """A ``type=`` for a finite number > 0, e.g. ``positive("seconds")`` for a duration."""
    what = f"a positive number of {unit}" if unit else "a positive number"

    def check(text: str) -> float:
        value = _number(text)
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be {what} (got {text!r})")
        return value

    check.__name__ = "positive"  # argparse names the type in its fallback message
    return check


def non_negative(unit: str = "") -> Callable[[str], float]:
    """A ``type=`` for a finite number >= 0 (``0`` meaning none, e.g. no soak)."""
    what = f"a number of {unit} >= 0" if unit else "a number >= 0"

    def check(text: str) -> float:
        value = _number(text)
        if value < 0:
            raise argparse.ArgumentTypeError(f"must be {what} (got {text!r})")
        return value

    check.__name__ = "non_negative"
    return check


def int_range(low: int, high: int | None = None) -> Callable[[str], int]:
    """A ``type=`` for an integer in ``[low, high]`` (no upper bound when ``high`` is None)."""
    bounds = f">= {low}" if high is None else f"from {low} to {high}"

    def check(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"must be an integer {bounds} (got {text!r})")
        return value

    check.__name__ = "int_range"
    return check


def dof_list(text: str) -> list[str]:
    """A ``type=`` for a comma list of DOFs (``x1,x3``) or ``all``; unknown names are refused."""
    items = [d.strip() for d in text.split(",") if d.strip()]
    if [d.lower() for d in items] == ["all"]:
        return list(DOFS)
    bad = [d for d in items if d not in DOFS]
    if bad or not items:
        shown = ", ".join(bad) or repr(text)
        raise argparse.ArgumentTypeError(
            f"unknown DOF {shown}; use a comma list of {','.join(DOFS)} or all"
        )
    return items


def controller(text: str) -> str:
    """A ``type=`` for one control law (PD, EL, NL, AEL, ANL, EANL; εANL and case alike); the
    canonical name, as the configuration spells it."""
    from rovd.config.control import CONTROLLERS, _controller_name

    name = _controller_name(text)
    if name not in CONTROLLERS:
        raise argparse.ArgumentTypeError(
            f"unknown controller {text!r}; use one of {', '.join(CONTROLLERS)}"
        )
    return str(name)


def controller_list(text: str) -> list[str]:
    """A ``type=`` for a comma list of control laws, or ``all``."""
    from rovd.config.control import CONTROLLERS

    if text.strip().lower() == "all":
        return list(CONTROLLERS)
    items = [c for c in text.split(",") if c.strip()]
    if not items:
        raise argparse.ArgumentTypeError(f"no controller in {text!r}")
    return [controller(c) for c in items]
