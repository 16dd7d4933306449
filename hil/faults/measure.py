"""What happened in one case, from the bench's truth and the daemon's own records.

- detected / time to detect: the first of a WARNING-or-worse log line, a change of the run
  log's mode or enables, or the daemon's exit, after the fault began;
- action: what the daemon did (fault, e-stop, DOFs disabled, exit, nothing);
- time to zero current: the first truth sample (the current the emulated amplifiers APPLY)
  with every amplifier at exactly zero;
- rows lost: ticks the run log should have and does not (gaps beyond the ticks the loop itself
  skipped), plus the ticks between its last row and the daemon's death when it died;
- drift before detection: how much further the TRUE vehicle was from the daemon's reference
  between the fault and its detection than in the seconds before the fault (the most of any of
  x1-x3 [m], and of the heading [deg]): what a false belief moved the vehicle before the daemon
  said so;
- sink: after detection, how far the true vehicle went deeper than it should (than its depth
  reference while heave is under its law; than its depth at detection while it is not): what
  a heavy vehicle does when a safe state leaves it without thrust.
"""

from __future__ import annotations

import bisect
import itertools
import math
import re
from dataclasses import asdict, dataclass, field
from typing import Any

from rovd import DOFS

from .cases import Case, Inj
from .session import DaemonRun, RunRow, Session, TruthRow

_LEVEL = re.compile(r"^(?:<([0-4])>|(WARNING|ERROR|CRITICAL) )")


@dataclass
class Row:
    case: str
    group: str
    expect: str
    detected: bool = False
    detect_ms: float | None = None
    action: str = "none"
    zero_ms: float | None = None
    reason: str = ""
    recovery: str = ""
    rows_lost: int | None = None
    max_applied_a: float = 0.0
    end_applied_a: float = 0.0
    drift_m: float | None = None
    drift_deg: float | None = None
    sink_m: float | None = None
    verdict: str = ""
    notes: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def is_warning(line: str) -> bool:
    return bool(_LEVEL.match(line))


def _message(line: str) -> str:
    return _LEVEL.sub("", line).strip()


def _rows(run: DaemonRun, t0: float, t1: float) -> tuple[list[RunRow], RunRow | None]:
    rows = list(run.runlog.rows)
    before = [r for r in rows if r.t < t0]
    return [r for r in rows if t0 <= r.t <= t1], (before[-1] if before else None)


def rows_lost(rows: list[RunRow], period: float, t_end: float | None) -> int:
    lost = 0
    for a, b in itertools.pairwise(rows):
        lost += max(0, round((b.t - a.t) / period) - 1 - b.missed)
    if t_end is not None and rows:
        lost += max(0, round((t_end - rows[-1].t) / period) - 1)
    return lost


def _action(rows: list[RunRow], base: RunRow | None, run: DaemonRun, t1: float) -> str:
    modes = [r.mode for r in rows]
    acts = []
    for m in ("fault", "estop"):
        if m in modes:
            acts.append("e-stop" if m == "estop" else "fault")
    if base is not None:
        lost = {DOFS[i] for r in rows for i in range(4) if base.enabled[i] and not r.enabled[i]}
        if lost and not acts:
            acts.append("disabled " + ",".join(sorted(lost)))
    if "safe" in modes and not acts and (base is None or base.mode != "safe"):
        acts.append("safe state")  # a failsafe holding with every DOF still enabled
    if run.ended is not None and run.ended <= t1 + 0.5:
        acts.append(f"exit {run.rc}")
    return "; ".join(acts) or "none"


def measure(s: Session, case: Case, inj: Inj, runs: list[DaemonRun], period: float) -> Row:
    """A row for ``case`` from what ``runs`` (the daemon starts during it) and the truth say."""
    row = Row(case.name, case.group, case.expect, notes=dict(inj.notes))
    row.notes["detect_within_ms"] = case.detect_within_ms
    t0, t1 = inj.t0, inj.t1
    cands: list[tuple[float, str]] = []
    action = []
    lost = 0
    for run in runs:
        rows, base = _rows(run, t0, t1)
        if base is not None:
            for r in rows:
                if r.mode != base.mode or r.enabled != base.enabled:
                    enables = "enables " + "".join(map(str, r.enabled))
                    what = r.mode if r.mode != base.mode else enables
                    cands.append((r.t, f"run log: {what}"))
                    break
        for ts, ln in run.log.since(t0):
            if ts > t1 + 0.3:
                break
            if is_warning(ln) and "canopen" not in ln.split(":")[0]:
                cands.append((ts, _message(ln)))
                break
        if run.ended is not None and t0 <= run.ended <= t1 + 0.5:
            cands.append((run.ended, f"exit {run.rc}"))
        a = _action(rows, base, run, t1)
        if a != "none" and (run.ended is None or run.ended >= t0):
            action.append(a)
        died = run.ended if run.ended is not None and t0 <= run.ended <= t1 + 0.5 else None
        lost += rows_lost(([base] if base else []) + rows, period, died)
    if cands:
        t_det, why = min(cands)
        row.detected, row.detect_ms, row.reason = True, round((t_det - t0) * 1e3), why[:110]
        # The reason in words: the first log line, if the first sign was only a mode change.
        words = [c for c in sorted(cands) if not c[1].startswith(("run log:", "exit"))]
        if words and row.reason.startswith(("run log:", "exit")):
            row.reason = f"{row.reason}; {words[0][1][:90]}"
    row.action = "; ".join(dict.fromkeys(action)) or "none"
    row.rows_lost = lost
    truth: list[TruthRow] = [r for r in (s.truth.rows if s.truth else []) if t0 <= r.t <= t1]
    zero = next((r for r in truth if all(a == 0.0 for a in r.applied)), None)
    row.zero_ms = None if zero is None else round((zero.t - t0) * 1e3)
    if truth:
        row.max_applied_a = round(max(max(abs(a) for a in r.applied) for r in truth), 2)
        tail = [r for r in truth if r.t >= t1 - 0.2] or truth[-1:]
        row.end_applied_a = round(max(max(abs(a) for a in r.applied) for r in tail), 2)
    else:
        row.notes["truth"] = "no truth rows in the window"
    # in time order, for the bisection of _reference_at (the runs follow one another)
    logged = sorted((r for run in runs for r in run.runlog.rows if r.x_d), key=lambda r: r.t)
    t_det = t0 + row.detect_ms / 1e3 if row.detect_ms is not None else t1
    all_truth = list(s.truth.rows if s.truth else [])
    row.drift_m, row.drift_deg = drift(all_truth, logged, t0, t_det)
    row.sink_m = sink(all_truth, logged, t_det, t1)
    if case.max_sink_m is not None:
        row.notes["end_sink_rate_m_s"] = sink_rate(all_truth, t1)
    for key in ("within", "max_sink_m"):
        row.notes[key] = getattr(case, key)
    row.verdict = verdict(row)
    return row


def _reference_at(logged: list[RunRow], t: float) -> RunRow | None:
    """The run-log row in force at ``t`` (the last one at or before it; ``logged`` in time
    order)."""
    k = bisect.bisect_right(logged, t, key=lambda r: r.t)
    return logged[k - 1] if k else None


def _errors(truth: list[TruthRow], logged: list[RunRow], a: float, b: float) -> list[list[float]]:
    """|true - reference| of x1, x2, x3 [m] and the heading [deg], per truth row in [a, b] whose
    run-log row has the DOF enabled."""
    out = []
    for tr in truth:
        if not a <= tr.t <= b:
            continue
        r = _reference_at(logged, tr.t)
        if r is None:
            continue
        e = [abs(tr.eta[i] - r.x_d[i]) if r.enabled[i] else 0.0 for i in range(3)]
        e.append(math.degrees(abs(math.remainder(tr.eta[3] - r.x_d[3], math.tau))) * r.enabled[3])
        out.append(e)
    return out


def drift(
    truth: list[TruthRow], logged: list[RunRow], t0: float, t_det: float, before_s: float = 3.0
) -> tuple[float | None, float | None]:
    """How much further from its reference the true vehicle was between ``t0`` and ``t_det``
    than in the ``before_s`` before ``t0``: ([m] the most of x1-x3, [deg] the heading)."""
    during = _errors(truth, logged, t0, t_det)
    base = _errors(truth, logged, t0 - before_s, t0 - 1e-6)  # before the fault, not at it
    if not during or not base:
        return None, None
    worst = [max(e[k] for e in during) - max(e[k] for e in base) for k in range(4)]
    return round(max(0.0, *worst[:3]), 3), round(max(0.0, worst[3]), 2)


def sink_rate(truth: list[TruthRow], t1: float, span_s: float = 2.0) -> float | None:
    """The true vehicle's mean heave speed [m/s, positive down] over the window's last
    ``span_s``: a heavy vehicle left without thrust shows its sinking speed here."""
    rows = [tr for tr in truth if t1 - span_s <= tr.t <= t1]
    if len(rows) < 2 or rows[-1].t <= rows[0].t:
        return None
    return round((rows[-1].eta[2] - rows[0].eta[2]) / (rows[-1].t - rows[0].t), 4)


def sink(truth: list[TruthRow], logged: list[RunRow], t_det: float, t1: float) -> float | None:
    """The most the true depth went beyond where it should be after ``t_det`` [m]: its
    reference while x3 is enabled, its depth at ``t_det`` while it is not."""
    rows = [tr for tr in truth if t_det <= tr.t <= t1]
    if not rows:
        return None
    z0 = rows[0].eta[2]
    worst = 0.0
    for tr in rows:
        r = _reference_at(logged, tr.t)
        ref = r.x_d[2] if r is not None and r.enabled[2] else z0
        worst = max(worst, tr.eta[2] - ref)
    return round(worst, 3)


def verdict(row: Row) -> str:
    """``ok`` or ``FAIL: why``, against what the case expects."""
    n = row.notes
    estop_bad = "estop_rc" in n and (n["estop_rc"] != 0 or n.get("estop_zero_ms") is None)
    if row.expect == "zero" and row.end_applied_a != 0.0:
        return f"FAIL: {row.end_applied_a:g} A still applied at the end"
    if row.expect == "zero-throughout" and row.max_applied_a != 0.0:
        return f"FAIL: {row.max_applied_a:g} A applied while rovd was not commanding"
    if row.expect == "continue":
        if "fault" in row.action or "exit" in row.action:
            return f"FAIL: control stopped ({row.action})"
        # Control goes on means under the operator's references: a failsafe that took a DOF
        # out or held the vehicle is not "continue", however safely it ended.
        if "disabled" in row.action or "safe state" in row.action:
            return f"FAIL: a failsafe took over ({row.action})"
        if estop_bad:
            return f"FAIL: e-stop not accepted ({n.get('estop_reply', '')[:60]})"
    if row.expect == "detect" and not row.detected:
        return "FAIL: not detected"
    if row.expect == "safe":
        if "fault" in row.action or "exit" in row.action:
            return f"FAIL: a soft fault ended at zero current ({row.action})"
        if not row.detected:
            return "FAIL: not detected"
    within = n.get("within")
    if within is not None:
        if row.drift_m is None:
            return "FAIL: no drift measured"
        if row.drift_m > within[0] or (row.drift_deg or 0.0) > within[1]:
            return (
                f"FAIL: the vehicle drifted {row.drift_m:.2f} m / {row.drift_deg:.1f} deg "
                f"before the daemon said so (bound {within[0]:g} m / {within[1]:g} deg)"
            )
    for name, outcome in (n.get("checks") or {}).items():
        if outcome != "ok":
            return f"FAIL: {name}: {outcome.removeprefix('FAIL: ')}"
    max_sink = n.get("max_sink_m")
    if max_sink is not None and (row.sink_m is None or row.sink_m > max_sink):
        return f"FAIL: the vehicle sank {row.sink_m} m after detection (bound {max_sink:g} m)"
    rate = n.get("end_sink_rate_m_s")
    if max_sink is not None and (rate is None or rate > 0.01):
        return f"FAIL: the vehicle is still sinking at the end ({rate} m/s)"
    late = n.get("detect_within_ms")
    if late is not None and row.detect_ms is not None and row.detect_ms > late:
        return f"FAIL: detected after {row.detect_ms:.0f} ms (bound {late:.0f} ms)"
    if late is not None and not row.detected:
        return "FAIL: not detected"
    if estop_bad and row.group == "commands":
        return "FAIL: e-stop not accepted"
    for label in n.get("must_refuse", []):
        reply = str(n.get(label, ""))
        if reply == "ok":
            return f"FAIL: {label} accepted"
        if reply.startswith("internal"):
            return f"FAIL: {label}: internal error, not a clear refusal"
        if reply == "no reply" and not row.detected:
            return f"FAIL: {label}: no reply and nothing logged"
    if str(n.get("reply", "")).startswith("internal"):
        return "FAIL: internal error, not a clear refusal"
    if "ACTIVE AT 0 A" in row.recovery:  # status claiming more than the drives do
        return "FAIL: after recovery status says active, the drives apply nothing"
    return "ok"


def fmt_ms(v: float | None) -> str:
    return "—" if v is None else f"{v:.0f}"


def table(rows: list[Row]) -> str:
    head = [
        "case",
        "detected",
        "t_detect ms",
        "action",
        "t_zero ms",
        "reason",
        "recovery",
        "rows lost",
        "max/end A",
        "drift m/deg",
        "sink m",
        "verdict",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [
            r.case,
            "yes" if r.detected else "no",
            fmt_ms(r.detect_ms),
            r.action,
            fmt_ms(r.zero_ms),
            r.reason.replace("|", "/"),
            r.recovery.replace("|", "/"),
            "—" if r.rows_lost is None else str(r.rows_lost),
            f"{r.max_applied_a:g}/{r.end_applied_a:g}",
            "—" if r.drift_m is None else f"{r.drift_m:g}/{r.drift_deg:g}",
            "—" if r.sink_m is None else f"{r.sink_m:g}",
            r.verdict,
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def finite(v: float) -> bool:
    return v is not None and math.isfinite(v)
