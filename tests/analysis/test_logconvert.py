"""``rovd log convert`` to Parquet: the CSV's columns and the run's metadata, read back with
pyarrow (what ``pandas.read_parquet`` uses)."""

from __future__ import annotations

import builtins
import json

import numpy as np
import pyarrow.parquet as pq  # in the dev extra: a missing one fails here, not skips
import pytest

from rovd.analysis.logread import read_log, read_run
from rovd.analysis.report import norms
from rovd.cli import main
from tests.analysis.test_report import write_run


def test_parquet_holds_the_csv_columns_and_the_mcap_metadata(cfg, tmp_path, capsys):
    path = tmp_path / "run.csv"
    write_run(cfg, path, seconds=20.0, fmt="both")
    mcap = tmp_path / "run.mcap"
    out = tmp_path / "run.parquet"
    assert main(["log", "convert", str(mcap), str(out)]) == 0
    table = pq.read_table(out)
    csv, exact = read_log([path]), read_log([mcap])
    assert table.column_names == list(csv)  # same names, same order as the CSV
    assert table.num_rows == len(csv["t"]) == 1000
    assert table.column("mode").to_pylist() == csv["mode"].tolist()
    for c in csv:
        if c != "mode":  # the MCAP's doubles, not the CSV's rounded digits
            got = table.column(c).to_numpy()
            np.testing.assert_array_equal(got, exact[c], err_msg=c)
    cols, info = read_run([out])
    assert info.thrusters == [u.name for u in cfg.thrusters.unit]
    assert "version" in info.metadata and json.loads(info.metadata["converted_from"])
    a, b = norms(cols), norms(csv)
    assert set(a) == set(b) == {"x1", "x3"}
    assert a["x1"]["x_err"] == pytest.approx(b["x1"]["x_err"], rel=1e-5)
    # and back: Parquet -> CSV is the daemon's CSV again
    assert main(["log", "convert", str(out), str(tmp_path / "back.csv")]) == 0
    assert main(["report", str(out), "--no-plots", "--json"]) == 0
    assert (tmp_path / "back.csv").read_text().splitlines()[0] == path.read_text().splitlines()[0]


def test_without_pyarrow_parquet_is_refused_in_one_line(cfg, tmp_path, capsys, monkeypatch):
    path = tmp_path / "run.csv"
    write_run(cfg, path, seconds=1.0)
    real = builtins.__import__

    def no_pyarrow(name, *a, **kw):
        if name.split(".")[0] == "pyarrow":
            raise ImportError(name)
        return real(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_pyarrow)
    out = tmp_path / "run.parquet"
    assert main(["log", "convert", str(path), str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "rovd log convert: Parquet needs pyarrow: pip install 'rovd[parquet]'"
    assert not out.exists()
