"""The campaign's hand on the CAN bus: a node that is not rovd, sending what a rogue node would.

``Rogue`` is :class:`rovd.hil.rogue.RogueNode` (the one owner of rogue frames) opened on the
bench's bus, so the cases do not depend on where the frames come from. CAN has no sender
address: nothing in a frame tells rovd that it did not send it, which is the point of these
cases.
"""

from __future__ import annotations

from rovd.drivers.can import cia402_od as od

from ..rogue import RogueNode as Rogue

NMT_START, NMT_STOP, NMT_PREOP = od.NMT_START, od.NMT_STOP, od.NMT_ENTER_PREOP
NMT_RESET, NMT_RESET_COMM = od.NMT_RESET_NODE, od.NMT_RESET_COMM

__all__ = ["NMT_PREOP", "NMT_RESET", "NMT_RESET_COMM", "NMT_START", "NMT_STOP", "Rogue"]
