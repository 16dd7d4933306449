"""The fault campaign's run-log reader follows rotated parts without lagging behind them."""

from rovd.hil.faults.session import CsvTail

from rovd.runtime.logfiles import part_path


def _tail(path):
    return CsvTail(path, lambda header: lambda cells: float(cells[0]))


def test_one_poll_reads_a_finished_part_and_the_parts_after_it(tmp_path):
    path = tmp_path / "run.csv"
    tail = _tail(path)
    path.write_text("t,x\n0,a\n1,b\n")
    tail.poll()
    assert tail.rows == [0.0, 1.0]
    # The writer finishes part 0 and rotates twice before the next poll (a minute later).
    with path.open("a") as f:
        f.write("2,c\n")
    part_path(path, 1).write_text("t,x\n3,d\n4,e\n")
    part_path(path, 2).write_text("t,x\n5,f\n")
    tail.poll()  # used to stop at the end of part 0 and leave the rest for later polls
    assert tail.rows == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    assert tail.part == 2


def test_a_part_still_being_written_is_not_left_early(tmp_path):
    path = tmp_path / "run.csv"
    tail = _tail(path)
    path.write_text("t,x\n0,a\n1,")  # the last row half written
    tail.poll()
    assert tail.rows == [0.0] and tail.part == 0
    with path.open("a") as f:
        f.write("b\n")
    tail.poll()
    assert tail.rows == [0.0, 1.0]


def test_rows_the_writer_adds_just_before_rotating_are_not_skipped(tmp_path, monkeypatch):
    """The writer appends a part's last rows and starts the next between the reader's empty
    read and its look for the next part: those rows must still be read."""
    from pathlib import PosixPath

    from rovd.hil.faults import session

    path = tmp_path / "run.csv"
    path.write_text("t,x\n1,a\n")

    class Racy(PosixPath):
        fired = False

        def exists(self):
            if not Racy.fired:
                Racy.fired = True
                with path.open("a") as f:
                    f.write("2,b\n")  # the last rows of part 0 ...
                part_path(path, 1).write_text("t,x\n3,c\n")  # ... then the rotation
            return super().exists()

    real = session.part_path
    monkeypatch.setattr(
        session, "part_path", lambda p, i: Racy(real(p, i)) if i == 1 else real(p, i)
    )
    tail = _tail(path)
    tail.poll()
    tail.poll()
    assert tail.rows == [1.0, 2.0, 3.0]
