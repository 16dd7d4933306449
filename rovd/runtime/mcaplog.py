"""The run log as MCAP: the CSV's records as JSON messages on topics Foxglove opens, plus events.

The same queue, writer thread, counters and rotation as the CSV (:class:`rovd.runtime.runlog.
RunLog`): the loop only queues the tick's record. Each batch the writer thread takes (at most
``flush_interval_s`` of records) becomes one zstd-compressed MCAP chunk written whole, so a
process killed at any instant (SIGKILL, a power cut after the OS wrote it) leaves a file that
:func:`read_mcap` reads up to its last complete chunk; a closed part also gets MCAP's summary and
footer, so any MCAP tool indexes it. Every part opens with the schemas, channels and the
``rovd`` metadata (version, the whole configuration, thruster names, the UTC offset), so each
part stands on its own.

The topics and their messages are :mod:`rovd.records.topics` (the live view publishes the same);
``/rovd/events`` carries every log line of the daemon at INFO and above (mode changes,
failsafes, commands applied with their client, refusals, warnings).
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, BinaryIO

from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from rovd.records.tick import TickRecord
from rovd.records.topics import encode_message, event_message, tick_messages, topic_schemas
from rovd.runtime.runlog import RunLog
from rovd.runtime.wallclock import WallClock

log = logging.getLogger("rovd.runlog")


class _Pending:
    """The stream the MCAP writer writes to: bytes wait here until written whole to the file;
    ``tell`` is the offset in the part, which the writer's indexes refer to."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.pos = 0

    def write(self, data: bytes) -> int:
        self.buf += data
        self.pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        pass

    def take(self) -> bytes:
        out = bytes(self.buf)
        self.buf.clear()
        return out


class McapEncoder:
    """One MCAP part, encoded in memory: ``start`` (header, schemas, channels, metadata),
    ``add_tick`` / ``add_event``, ``chunk`` (the bytes of one finished chunk), ``finish``
    (summary and footer). Every method returns or leaves the bytes to write next."""

    def __init__(self, thruster_names: Sequence[str], metadata: dict[str, str]):
        self.names = list(thruster_names)
        self.metadata = metadata
        self._out = _Pending()
        self._writer = Writer(  # type: ignore[arg-type]
            self._out, chunk_size=4 << 20, compression=CompressionType.ZSTD
        )
        self._channels: dict[str, int] = {}
        self._seq = 0

    def start(self) -> bytes:
        self._writer.start(profile="", library=f"rovd {self.metadata.get('version', '?')}")
        for topic, (name, schema) in topic_schemas(self.names).items():
            sid = self._writer.register_schema(name, "jsonschema", json.dumps(schema).encode())
            self._channels[topic] = self._writer.register_channel(topic, "json", sid)
        self._writer.add_metadata("rovd", self.metadata)
        return self._out.take()

    def _add(self, topic: str, t_utc: float, body: dict[str, Any]) -> None:
        ns = round(t_utc * 1e9)
        self._seq += 1
        self._writer.add_message(self._channels[topic], ns, encode_message(body), ns, self._seq)

    def add_tick(self, rec: TickRecord) -> None:
        assert rec.t_utc is not None
        for topic, body in tick_messages(rec, self.names):
            self._add(topic, rec.t_utc, body)

    def add_event(self, t: float, t_utc: float, record: logging.LogRecord) -> None:
        self._add("/rovd/events", t_utc, event_message(t, t_utc, record))

    def chunk(self) -> bytes:
        self._writer.flush()  # ends the chunk in progress: these bytes are a whole chunk + indexes
        return self._out.take()

    def finish(self) -> bytes:
        self._writer.finish()
        return self._out.take()


class _Event:
    __slots__ = ("record", "t", "t_utc")

    def __init__(self, t: float, t_utc: float, record: logging.LogRecord):
        self.t, self.t_utc, self.record = t, t_utc, record


class McapLog(RunLog):
    """The run log as MCAP (see the module's docstring); same counters and guarantees as the
    CSV's :class:`RunLog`. ``metadata``: written into every part (values are strings).
    ``events_from``: a logger whose records (INFO and above) go to ``/rovd/events`` until
    ``close``."""

    def __init__(
        self,
        path: str | Path,
        thruster_names: Sequence[str],
        metadata: dict[str, str] | None = None,
        flush_interval_s: float = 0.5,
        rotate_bytes: int | None = None,
        keep_parts: int = 100,
        queue_rows: int = 8192,
        report_interval_s: float = 10.0,
        wall: WallClock | None = None,
        events_from: logging.Logger | None = None,
    ):
        self.names = list(thruster_names)
        self.metadata = dict(metadata or {})
        self._enc: McapEncoder | None = None
        self._abandoned = False  # the current part lost a chunk: the next batch starts a new one
        self._last_t: float | None = None
        super().__init__(
            path,
            len(self.names),
            flush_interval_s,
            rotate_bytes,
            keep_parts,
            queue_rows,
            report_interval_s,
            wall,
        )
        self._handler: _EventHandler | None = None
        if events_from is not None:
            self._handler = _EventHandler(self)
            self._events_from = events_from
            events_from.addHandler(self._handler)

    # ---- the loop's side (and any thread that logs) --------------------------------------

    def write(self, now: float, values: TickRecord | Sequence[object]) -> None:
        if not isinstance(values, TickRecord):
            raise TypeError("an MCAP run log takes TickRecord rows")
        self._last_t = now
        super().write(now, values)

    def event(self, record: logging.LogRecord) -> None:
        """Queue a log record for ``/rovd/events`` (never blocks, never raises)."""
        self.rows += 1  # rows: every record handed over, ticks and events
        if self._closed:
            return
        # A lock-step run's time is the simulated clock's: an event gets the last tick's.
        t = self._last_t if self.wall.simulated and self._last_t is not None else time.monotonic()
        self._put(_Event(t, self.wall.utc(t), record))

    def close(self, timeout_s: float = 2.0) -> None:
        if self._handler is not None:
            self._events_from.removeHandler(self._handler)
            self._handler = None
        super().close(timeout_s)

    # ---- the writer thread ---------------------------------------------------------------

    def _part_start(self) -> bytes:
        meta = {**self.metadata, "part": str(self.part), "utc_offset_s": repr(self.wall.offset)}
        self._enc = McapEncoder(self.names, meta)
        return self._enc.start()

    def _part_end(self) -> bytes:
        return b"" if self._enc is None else self._enc.finish()

    def _write_batch(self, batch: list[object]) -> None:
        opened = False
        try:
            if self._fd is None:
                if self._abandoned:  # never append to a part whose writer lost bytes
                    self._abandoned = False
                    self._rotate()
                else:
                    self._open(self.part)
            elif self.rotate_bytes is not None and self._bytes >= self.rotate_bytes:
                self._rotate()
            opened = True
            enc = self._enc
            assert enc is not None
            for item in batch:
                if isinstance(item, TickRecord):
                    enc.add_tick(item)
                elif isinstance(item, _Event):
                    enc.add_event(item.t, item.t_utc, item.record)
            self._write_all(enc.chunk())
            with self._lock:
                self.written += len(batch)
        except Exception as e:  # a record the encoder refuses must not kill the writer either
            err = e if isinstance(e, OSError) else OSError(0, f"{type(e).__name__}: {e}")
            self._failed(err, len(batch))
            if opened:
                # The part ends at its last whole chunk (cut back by _write_all) but its writer
                # counted this one: start a new part rather than index bytes that are not there.
                self._close_fd()
                self._abandoned = True
            return
        if self.error is not None:
            log.warning("run log: writing again (%s); %d rows lost so far", self.path, self.lost)
            with self._lock:
                self.error = None


class _EventHandler(logging.Handler):
    def __init__(self, target: McapLog):
        super().__init__(logging.INFO)
        self.target = target

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.target.event(record)
        except Exception:  # logging must never fail the caller
            self.handleError(record)


# ---- reading ------------------------------------------------------------------------------


def read_mcap(
    path: str | Path,
) -> tuple[dict[str, dict[str, str]], Iterator[tuple[str, int, dict[str, Any]]]]:
    """The metadata and the messages ``(topic, log_time_ns, body)`` of an MCAP run log, in file
    order, up to its last whole chunk: a file cut short (the writer killed, the disk full) is
    read as far as it is intact, without its summary.

    Raises:
        ValueError: not an MCAP file.
    """
    f: BinaryIO = open(path, "rb")  # noqa: SIM115 -- closed by the generator
    if f.read(8) != b"\x89MCAP0\r\n":
        f.close()
        raise ValueError(f"{path}: not an MCAP file")
    f.seek(0)
    meta: dict[str, dict[str, str]] = {}
    records = StreamReader(f, skip_magic=False).records
    # Schemas, channels and metadata come before the messages that use them: read up to the
    # first message so the metadata is known before the caller iterates.
    channels: dict[int, str] = {}
    head: list[Message] = []
    try:
        for r in records:
            if isinstance(r, Metadata):
                meta[r.name] = dict(r.metadata)
            elif isinstance(r, Channel):
                channels[r.id] = r.topic
            elif isinstance(r, Message):
                head.append(r)
                break
    except Exception:  # cut short before the first message (McapError, zstd, struct, ...)
        pass

    def messages() -> Iterator[tuple[str, int, dict[str, Any]]]:
        try:
            for m in head:
                yield channels[m.channel_id], m.log_time, json.loads(m.data)
            for r in records:
                if isinstance(r, Channel):
                    channels[r.id] = r.topic
                elif isinstance(r, Metadata):
                    meta.setdefault(r.name, dict(r.metadata))
                elif isinstance(r, Message) and r.channel_id in channels:
                    yield channels[r.channel_id], r.log_time, json.loads(r.data)
                elif isinstance(r, Schema):
                    continue
        except Exception:  # McapError, zstd, struct, JSON: the cut-short tail, all before it whole
            return
        finally:
            f.close()

    return meta, messages()
