"""Telemetry encoding: one pass for finite records, NaN and infinities as null otherwise."""

import math

from rovd.ops.telemetry import decode, encode


def test_finite_record_round_trips():
    rec = {"seq": 3, "x": [0.1, -2.5e-7, 3.0], "valid": [True, False], "reason": "ok"}
    assert decode(encode(rec)) == rec


def test_non_finite_numbers_become_null_anywhere_in_the_record():
    rec = {"x": [1.0, math.nan], "psi": [[math.inf, 2.0]], "lateness_us": -math.inf, "n": 1}
    out = decode(encode(rec))
    assert out == {"x": [1.0, None], "psi": [[None, 2.0]], "lateness_us": None, "n": 1}


def test_a_text_that_spells_nan_is_kept_as_it_is():
    rec = {"reason": "non-finite state (NaN, Infinity) in x1", "x": [1.0]}
    assert decode(encode(rec)) == rec
