"""The navigation parsers' fuzz campaign (``bench/fuzz_parsers.py``) in short: every kind of
input, no crash, every measurement within its contract, every stream recovers."""

from __future__ import annotations

import math
import random

import pytest
from rovd.drivers.measurement import Measurement

from bench.fuzz_parsers import KINDS, TARGETS, fuzz


@pytest.mark.parametrize("target", TARGETS, ids=[t.name for t in TARGETS])
def test_fuzz_short(target) -> None:
    res = fuzz(target, 2100, seed=7)
    assert res.crashes == 0, res.crash_examples
    assert all(res.inputs[k] == 300 for k in KINDS)
    assert res.recoveries == 21
    assert res.accepted >= 4 * res.recoveries  # every recovery check decoded its four frames
    for reason in ("checksum", "field", "framing", "overflow"):
        assert res.rejected.get(reason, 0) > 0, reason  # each kind of refusal was exercised


@pytest.mark.parametrize("target", TARGETS, ids=[t.name for t in TARGETS])
def test_the_contract_check_catches_what_it_should(target) -> None:
    # the campaign is only as good as its check: a measurement breaking the contract fails it
    good = target.make().feed(target.frame(random.Random(3), 1), 0.0)
    assert good and target.check(good[0]) is None
    values = dict(good[0].values)
    key = next(k for k in values if k not in ("valid", "status", "quality"))
    for bad in (math.inf, -math.inf):
        assert target.check(Measurement(0.0, target.name, {**values, key: bad})) is not None
    assert target.check(Measurement(0.0, target.name, {**values, "extra": 1.0})) is not None
