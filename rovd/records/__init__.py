"""The per-tick record and its formats, shared by the run log (``rovd.runtime``) and the live view
(``rovd.ops``): the record (``tick``), its CSV row (``csvrow``) and its topics (``topics``).

The names below load on first use (:mod:`rovd.lazy`): importing the package costs nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rovd.lazy import lazy_exports

if TYPE_CHECKING:
    from rovd.records.csvrow import columns, csv_fields
    from rovd.records.tick import TickRecord
    from rovd.records.topics import encode_message, tick_messages, topic_schemas

__all__ = [
    "TickRecord",
    "columns",
    "csv_fields",
    "encode_message",
    "tick_messages",
    "topic_schemas",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "rovd.records.csvrow": ("columns", "csv_fields"),
        "rovd.records.tick": ("TickRecord",),
        "rovd.records.topics": ("encode_message", "tick_messages", "topic_schemas"),
    },
)
