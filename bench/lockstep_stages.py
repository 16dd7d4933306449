"""The daemon's stage times with no I/O and no sleep: ``python -m rovd.hil.lockstep`` (the real
``Daemon.step`` against the in-process bench, tick after tick), its histograms printed.

What the tick's Python work costs warm, beside ``bench/tick_breakdown.py``'s figures from a
daemon that sleeps between ticks. ``--sleep-s S`` sleeps ``S`` before each tick, as the daemon
does between ticks: the same work, no I/O, what the sleep alone costs it (caches and predictors
another process used meanwhile). Run with any tree's interpreter (it measures the ``rovd`` that
interpreter imports): ``.venv/bin/python bench/lockstep_stages.py [--sleep-s 0.009]``
(lock-step arguments after).
"""

from __future__ import annotations

import sys
import time

from rovd.hil import lockstep

from rovd.runtime.stages import format_summary


def main(argv: list[str]) -> int:
    run = lockstep.LockstepRun.run
    sleep_s = 0.0
    if argv[:1] == ["--sleep-s"]:
        sleep_s, argv = float(argv[1]), argv[2:]

    def run_and_print(self, duration):
        if sleep_s > 0:
            step = self.daemon.step

            def sleeping_step(tick):
                time.sleep(sleep_s)
                return step(tick)

            self.daemon.step = sleeping_step
        rec = run(self, duration)
        print(format_summary(self.daemon.stages.summary("run")), file=sys.stderr)
        return rec

    lockstep.LockstepRun.run = run_and_print  # type: ignore[method-assign]
    default = ["--traj", "x1,x2,x3,x4", "--duration", "10" if sleep_s else "30"]
    return lockstep.main(argv or default)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
