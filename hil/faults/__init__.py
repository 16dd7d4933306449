"""The fault campaign (``rov-hil faults``): the real daemon on the bench, one fault at a time.

``benchproc``: the bench with faults injected while it runs; ``canbus``: a rogue node's frames;
``session``: the two processes and what is read of them; ``cases``: the faults and what each
must end in; ``measure``: the row of the table per case; ``campaign``: the run and the CLI.

The names below load on first use (:mod:`rovd.lazy`): importing the package costs nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rovd.lazy import lazy_exports

if TYPE_CHECKING:
    from .campaign import run_campaign
    from .cases import Case, all_cases

__all__ = ["Case", "all_cases", "run_campaign"]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {"rovd.hil.faults.campaign": ("run_campaign",), "rovd.hil.faults.cases": ("Case", "all_cases")},
)
