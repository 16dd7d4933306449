"""Every per-tick record of a lock-step run, saved or compared bit for bit with a saved one.

For a change that must not change results (a leaner tick, say): save with the tree before,
compare with the tree after, for each law::

    python bench/lockstep_records.py save ref.npz --controller NL --traj x1,x2,x3,x4
    python bench/lockstep_records.py compare ref.npz --controller NL --traj x1,x2,x3,x4

``compare`` prints IDENTICAL (exit 0) or the arrays that differ (exit 1).
"""

from __future__ import annotations

import contextlib
import io
import sys

import numpy as np
from rovd.hil import lockstep


def records(argv: list[str]) -> dict[str, np.ndarray]:
    """The run's per-tick arrays and the controller's final estimates."""
    out: dict[str, np.ndarray] = {}
    run = lockstep.LockstepRun.run

    def keep(self, duration):
        rec = run(self, duration)
        out.update(rec)
        out["psi"] = self.daemon.core.controller.psi.copy()
        return rec

    lockstep.LockstepRun.run = keep  # type: ignore[method-assign]
    with contextlib.redirect_stdout(io.StringIO()):
        lockstep.main(argv)
    return out


def main(argv: list[str]) -> int:
    if len(argv) < 2 or argv[0] not in ("save", "compare"):
        print(__doc__, file=sys.stderr)
        return 2
    mode, path, rest = argv[0], argv[1], argv[2:]
    rec = records(rest)
    if mode == "save":
        np.savez(path, **rec)
        return 0
    ref = np.load(path)
    bad = [k for k in ref.files if k not in rec or not np.array_equal(ref[k], rec[k])]
    print("IDENTICAL" if not bad else "DIFFERS: " + ", ".join(bad))
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
