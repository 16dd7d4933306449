"""The writers of ``rovd log convert IN... OUT``: a run log from CSV, MCAP or Parquet to another
of them (by OUT's suffix).

The ticks carry over whole (the CSV keeps 6 significant digits, so CSV -> MCAP -> CSV gives the
same file); what only MCAP has (events, metadata, the mode's reason) does not fit a CSV and is
left out, said on stderr. A CSV without ``t_utc`` (from before it was logged) gives MCAP log times
of monotonic seconds, said in the metadata.

Parquet (for pandas: ``pandas.read_parquet(path)``) holds the CSV's columns, named as in the CSV
(``rovd.records.csvrow.columns``), as doubles (``mode`` as a string), and in its schema
metadata the MCAP's ``rovd`` metadata plus ``thrusters`` (JSON: the names of ``i0``, ``i1``,
...). It needs ``pyarrow`` (``pip install 'rovd[parquet]'``), loaded only when a Parquet file
is read or written.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rovd import DOFS, SENSORS
from rovd.analysis.logread import PARQUET_HINT
from rovd.records.csvrow import columns, csv_fields
from rovd.records.tick import TickRecord

SUFFIXES = (".csv", ".mcap", ".parquet")


def records(cols: dict[str, np.ndarray]) -> Iterator[TickRecord]:
    """The ticks of a run log's columns (:func:`rovd.analysis.logread.read_log`) as records."""
    n_thr = sum(1 for c in cols if c[:1] == "i" and c[1:].isdigit())
    has_utc = "t_utc" in cols
    beliefs = "heading_offset" in cols  # logs written before these columns have none

    def per(name: str, k: int) -> list[float]:
        return [float(cols[f"{d}_{name}"][k]) for d in DOFS]

    def flag(name: str, k: int) -> list[bool]:
        return [bool(cols[f"{d}_{name}"][k] > 0) for d in DOFS]

    for k in range(len(cols["t"])):
        t = float(cols["t"][k])
        utc = float(cols["t_utc"][k]) if has_utc else math.nan
        yield TickRecord(
            t=t,
            mode=str(cols["mode"][k]),
            reason="",
            lateness_us=float(cols["lateness_us"][k]),
            compute_us=float(cols["compute_us"][k]),
            send_us=float(cols["send_us"][k]),
            sample_age_ms=float(cols["sample_age_ms"][k]),
            missed=int(cols["missed"][k]),
            enabled=flag("en", k),
            tracking=flag("trk", k) if "x1_trk" in cols else flag("en", k),
            x_d=per("x_d", k),
            v_d=per("v_d", k),
            x=per("x", k),
            v=per("v", k),
            dx=per("dx", k),
            dv=per("dv", k),
            tau=per("tau", k),
            tau_ff=per("tau_ff", k),
            tau_p=per("tau_p", k),
            tau_d=per("tau_d", k),
            saturated=flag("sat", k),
            psi=[
                [float(cols[f"{d}_{p}"][k]) for p in ("m_hat", "d_q_hat", "d_l_hat", "b_hat")]
                for d in DOFS
            ],
            currents=[float(cols[f"i{j}"][k]) for j in range(n_thr)],
            t_utc=utc if math.isfinite(utc) else t,
            **(_beliefs(cols, k) if beliefs else {}),
        )


def _beliefs(cols: dict[str, np.ndarray], k: int) -> dict[str, Any]:
    """The estimator's beliefs of row ``k`` (``TickRecord``'s fields)."""
    return {
        "heading_offset": float(cols["heading_offset"][k]),
        "heading_correction": float(cols["heading_correction"][k]),
        "refused": [int(cols[f"{d}_refused"][k]) for d in DOFS],
        "restarts": [int(cols[f"{d}_restarts"][k]) for d in DOFS],
        "suspect": [bool(cols[f"suspect_{n}"][k] > 0) for n in SENSORS],
    }


def write_csv(path: Path, recs: Iterator[TickRecord], n_thrusters: int) -> int:
    n = 0
    with open(path, "w") as f:
        f.write(",".join(columns(n_thrusters)) + "\n")
        for r in recs:
            f.write(",".join(csv_fields(r)) + "\n")
            n += 1
    return n


def write_mcap(
    path: Path, recs: Iterator[TickRecord], names: Sequence[str], metadata: dict[str, str]
) -> int:
    from rovd.runtime.mcaplog import McapEncoder

    enc = McapEncoder(names, metadata)
    n = 0
    with open(path, "wb") as f:
        f.write(enc.start())
        for r in recs:
            enc.add_tick(r)
            n += 1
            if n % 1000 == 0:  # chunks of 1000 ticks: bounded memory, like the daemon's
                f.write(enc.chunk())
        f.write(enc.finish())
    return n


def write_parquet(
    path: Path, cols: dict[str, np.ndarray], names: Sequence[str], metadata: dict[str, str]
) -> int:
    """The columns as one Parquet table; ``metadata`` and the thruster names in its schema."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ValueError(PARQUET_HINT) from None
    order = list(cols)  # the CSV's column order
    table = pa.table({k: cols[k] for k in order})
    meta = {**metadata, "thrusters": json.dumps(list(names))}
    table = table.replace_schema_metadata({k.encode(): v.encode() for k, v in meta.items()})
    pq.write_table(table, path, compression="zstd")
    return len(cols["t"])
