"""Sequence numbers per command session: a replayed or stale change is refused.

A change's ``seq`` must be above the last one applied in its session and above any still queued
from it; only an applied change advances it (a refused one does not, so its seq may be used
again). The table keeps the most recently used sessions (``ops.max_sessions``).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field

from rovd.ops.messages import CommandError, ErrorCode


@dataclass
class _Session:
    applied: int = 0  # the highest seq applied
    pending: set[int] = field(default_factory=set)  # admitted, not yet applied or refused


class Sessions:
    """The sequence numbers of the most recently used ``size`` sessions (LRU)."""

    def __init__(self, size: int):
        self.size = size
        self._t: OrderedDict[str, _Session] = OrderedDict()

    def __len__(self) -> int:
        return len(self._t)

    def _get(self, session: str) -> _Session:
        s = self._t.get(session)
        if s is None:
            s = self._t[session] = _Session()
            while len(self._t) > self.size:
                self._t.popitem(last=False)  # the least recently used
        self._t.move_to_end(session)
        return s

    def check(self, session: str, seq: int) -> None:
        """Reserve ``seq`` for a change about to be queued.

        Raises:
            CommandError: stale_seq when it is not above the last applied or queued one.
        """
        s = self._get(session)
        last = max(s.applied, max(s.pending, default=0))
        if seq <= last:
            raise CommandError(
                ErrorCode.STALE_SEQ,
                f"seq {seq} is not after {last}, the last of session {session!r}: "
                "replayed or stale request refused",
                "seq",
            )
        s.pending.add(seq)

    def done(self, session: str, seq: int, applied: bool) -> None:
        """The change reserved by ``check`` was applied (advances the session) or refused."""
        s = self._t.get(session)
        if s is None:  # evicted meanwhile
            return
        s.pending.discard(seq)
        if applied:
            s.applied = max(s.applied, seq)

    def last(self, session: str) -> int | None:
        s = self._t.get(session)
        return None if s is None else s.applied
