"""The daemon's stage times with no I/O and no sleep: ``python -m rovd.hil.lockstep`` (the real
``Daemon.step`` against the in-process bench, tick after tick), its histograms printed.

What the tick's Python work costs warm, beside ``bench/tick_breakdown.py``'s figures from a
daemon that sleeps between ticks. Run with any tree's interpreter (it measures the ``rovd`` that
interpreter imports): ``.venv/bin/python bench/lockstep_stages.py`` (lock-step arguments after).
"""

from __future__ import annotations

import sys

from rovd.hil import lockstep

from rovd.runtime.stages import format_summary


def main(argv: list[str]) -> int:
    run = lockstep.LockstepRun.run

    def run_and_print(self, duration):
        rec = run(self, duration)
        print(format_summary(self.daemon.stages.summary("run")), file=sys.stderr)
        return rec

    lockstep.LockstepRun.run = run_and_print  # type: ignore[method-assign]
    return lockstep.main(argv or ["--traj", "x1,x2,x3,x4", "--duration", "30"])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
