"""A short run of the command fuzzer (bench/fuzz_commands.py runs 10^5): no input crashes the
decoder, the handler or the loop, and every request is answered exactly once."""

from __future__ import annotations

import pytest

from bench.fuzz_commands import run


@pytest.mark.parametrize("seed", [1, 2])
def test_command_fuzz_has_no_crash(seed):
    out = run(400, seed, quiet=True)
    assert out["inputs"] == 400
    assert out["crashes"] == 0, out["examples"]
    # The generator reaches every kind of answer, so the run exercises more than the parser.
    assert {"ok", "bad_json", "bad_request", "too_large", "unknown_command"} <= set(out["codes"])
