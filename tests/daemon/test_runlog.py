"""The run log: header per part, bounded flushing, rotation and a bounded number of parts."""

import csv

from rovd.runlog import RunLog, columns, part_path


def test_rows_rotate_into_parts_each_with_its_header(tmp_path):
    path = tmp_path / "run.csv"
    n_cols = len(columns(5))
    log = RunLog(path, 5, flush_interval_s=0.0, rotate_bytes=4000, keep_parts=3)
    for k in range(200):
        log.write(float(k), [k] * n_cols)
    log.close()
    names = {p.name for p in tmp_path.glob("run*.csv")}
    # The first part (start-up) and the newest ones: keep_parts = 3 files on disk.
    assert names == {"run.csv", f"run.{log.part - 1:03d}.csv", f"run.{log.part:03d}.csv"}
    rows = []
    for p in (path, part_path(path, log.part - 1), part_path(path, log.part)):
        with open(p) as f:
            r = list(csv.reader(f))
        assert r[0] == columns(5)
        assert all(len(x) == n_cols for x in r[1:])
        assert p.stat().st_size <= 4000
        rows += [int(x[0]) for x in r[1:]]
    assert rows[-1] == 199 and rows == sorted(rows)


def test_flush_interval_bounds_what_a_crash_loses(tmp_path):
    path = tmp_path / "run.csv"
    log = RunLog(path, 5, flush_interval_s=1.0)
    n = len(columns(5))
    log.write(0.0, [0] * n)  # first write flushes
    log.write(0.5, [1] * n)  # within the interval: may stay buffered
    log.write(1.2, [2] * n)  # past it: flushed, all three on disk without close()
    with open(path) as f:
        assert len(f.readlines()) == 4
    log.close()
