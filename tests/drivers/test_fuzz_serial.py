"""The serial fuzz campaign (``bench/fuzz_serial.py``) in short: every parser, every kind of
input, no crash, every stream recovers."""

from __future__ import annotations

import pytest

from bench.fuzz_serial import KINDS, TARGETS, fuzz


@pytest.mark.parametrize("target", TARGETS, ids=[t.name for t in TARGETS])
def test_fuzz_short(target) -> None:
    res = fuzz(target, 2000, seed=7)
    assert res.crashes == 0, res.crash_examples
    assert all(res.inputs[k] == 500 for k in KINDS)
    assert res.recoveries == 20
    assert res.accepted >= res.recoveries  # every recovery check decoded a frame
    assert res.rejected  # the malformed inputs were refused and counted
