"""The shared progress line: at most one a second (an injected clock, no waiting), on stderr,
none with --quiet; the long commands use it and their stdout stays the same."""

from __future__ import annotations

import io
import json
import types

import pytest

from rovd.cli import progress as progress_mod
from rovd.cli.progress import Progress


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_at_most_one_line_a_second_whatever_the_update_rate():
    clock, out = Clock(), io.StringIO()
    p = Progress("job", 10.0, "s", stream=out, clock=clock)
    written = []
    for k in range(1000):  # updates every 10 ms of the injected clock, for 10 s
        clock.t = 100.0 + 0.01 * k
        written.append(p.update(0.01 * k))
    lines = out.getvalue().splitlines()
    assert len(lines) == sum(written) == 9  # at 1, 2, ... 9 s; nothing in the first second
    assert lines[0] == "job: 1/10 s (10%), 1 s elapsed, ~9 s left"
    assert lines[-1].startswith("job: 9") and "/10 s (90%), 9 s elapsed" in lines[-1]


def test_quiet_writes_nothing_and_follow_starts_no_thread(monkeypatch):
    clock, out = Clock(), io.StringIO()
    p = Progress("job", 3, "cases", quiet=True, stream=out, clock=clock)
    started = []
    monkeypatch.setattr(progress_mod.threading, "Thread", lambda *a, **k: started.append(1))
    with p.follow(lambda: 1):
        for k in range(10):
            clock.t += 5
            assert not p.update(k)
    p.close()
    assert out.getvalue() == "" and started == []


def test_follow_reports_from_a_thread_while_the_work_runs():
    out = io.StringIO()
    done = [0]
    p = Progress("job", 4, "cases", stream=out, min_interval_s=0.01)
    with p.follow(lambda: done[0], lambda: "case b"):
        for _ in range(500):  # bounded wait for the thread's first line, not a timing claim
            if out.getvalue():
                break
            progress_mod.time.sleep(0.01)
        done[0] = 2
    assert "job: 0/4 cases (0%)" in out.getvalue() and "; case b" in out.getvalue()


def test_an_unknown_total_shows_the_count_and_a_broken_stderr_stops_nothing():
    clock = Clock()

    class Broken(io.StringIO):
        def write(self, s):
            raise OSError("EPIPE")

    p = Progress("job", None, "rows", stream=Broken(), clock=clock)
    clock.t += 2
    assert p.update(5) is False or p.quiet  # the error silences it, the caller goes on
    assert p.line(5, 61.0) == "job: 5 rows, 1 min 01 s elapsed"


@pytest.fixture
def fast_clock(monkeypatch, request):
    """Every read of the progress module's clock is ``step`` (0.4 s unless the test is marked
    otherwise) after the last: a long command without the wait."""
    step = getattr(request, "param", 0.4)
    state = {"t": 0.0}

    def monotonic() -> float:
        state["t"] += step
        return state["t"]

    fake = types.SimpleNamespace(monotonic=monotonic, sleep=lambda s: None)
    monkeypatch.setattr(progress_mod, "time", fake)


def test_rovd_sim_shows_progress_on_stderr_and_not_with_quiet(fast_clock, capsys):
    from rovd.cli import main

    argv = ["sim", "--dof", "x1", "--controller", "PD", "--duration", "40", "--json"]
    assert main(argv) == 0
    loud = capsys.readouterr()
    lines = loud.err.splitlines()
    assert len(lines) >= 3 and all(ln.startswith("rovd sim: ") for ln in lines), loud.err
    assert "s simulated" in lines[0] and "/40 s simulated" in lines[-1]
    assert main([*argv, "--quiet"]) == 0
    quiet = capsys.readouterr()
    assert quiet.err == ""
    assert quiet.out == loud.out and json.loads(quiet.out)[0]["dof"] == "x1"


def test_rovd_report_counts_its_figures(fast_clock, cfg, tmp_path, capsys, monkeypatch):
    from rovd.analysis import plots
    from rovd.cli import main
    from tests.analysis.test_report import write_run

    def save(fig, path):  # the figures are drawn, not rendered at 300 dpi: the count is tested
        plots.plt.close(fig)
        return [path]

    monkeypatch.setattr(plots, "save", save)
    path = tmp_path / "run.csv"
    write_run(cfg, path, seconds=4.0)
    assert main(["report", str(path), "--out", str(tmp_path / "fig")]) == 0
    err = capsys.readouterr().err.splitlines()
    shown = [ln for ln in err if ln.startswith("rovd report: ")]
    assert shown and "/7 figures" in shown[-1], err
    assert main(["report", str(path), "--out", str(tmp_path / "fig"), "--quiet"]) == 0
    assert not [ln for ln in capsys.readouterr().err.splitlines() if "rovd report:" in ln]


@pytest.mark.parametrize("fast_clock", [1.5], indirect=True)  # one fit: one update is due
def test_rovd_identify_reports_its_fits_and_quiet_silences_it(fast_clock, tmp_path, capsys):
    from rovd.cli import main
    from tests.analysis.test_identify import X1, simulate, write_log

    t, _, v, tau = simulate(X1, 30.0, 60.0)
    log = write_log(tmp_path / "trial.csv", t, v, tau)
    assert main(["identify", str(log), "--dof", "x1", "--json"]) == 0
    loud = capsys.readouterr()
    assert any(ln.startswith("rovd identify: ") and "fitting x1" in ln
               for ln in loud.err.splitlines()), loud.err  # fmt: skip
    assert main(["identify", str(log), "--dof", "x1", "--json", "--quiet"]) == 0
    quiet = capsys.readouterr()
    assert quiet.err == "" and quiet.out == loud.out
