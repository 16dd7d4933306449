"""The instability detector of `rov-hil experiment`: it stops a diverging run, and only that."""

import math

import numpy as np
import pytest
from rovd.hil.experiments.stability import StabilityWatch

PERIOD = 8.0


def feed(watch: StabilityWatch, error, seconds: float, dt: float = 0.01) -> str | None:
    """Feed ``error(t)`` (position) and its derivative until the watch objects or time is up."""
    for t in np.arange(0.0, seconds, dt):
        e = error(t)
        why = watch.update(float(t), e, (error(t + 1e-4) - e) / 1e-4)
        if why is not None:
            return why
    return None


def watch(**kw) -> StabilityWatch:
    return StabilityWatch(max_x=1.0, max_v=1.0, window_s=PERIOD, **kw)


def w(t: float) -> float:
    return 2 * math.pi / PERIOD * t


def test_steady_periodic_error_is_stable():
    assert feed(watch(), lambda t: 0.08 * math.sin(w(t)), 20 * PERIOD) is None


def test_decaying_transient_is_stable():
    assert feed(watch(), lambda t: 0.6 * math.exp(-t / 5) * math.cos(w(t)), 20 * PERIOD) is None


def test_growing_oscillation_is_caught_before_the_bound():
    # 1.8x per period from 1 cm: it is stopped on growth, before it reaches the 1 m bound.
    why = feed(watch(), lambda t: 0.01 * 1.8 ** (t / PERIOD) * math.sin(w(t)), 20 * PERIOD)
    assert why is not None and why.startswith("oscillation growing")


def test_growth_below_the_floor_is_noise_not_divergence():
    err = lambda t: 1e-4 * 1.8 ** (t / PERIOD) * math.sin(w(t))  # noqa: E731
    assert feed(watch(floor=0.05), err, 8 * PERIOD) is None  # peaks stay < 1 cm


def test_bounds_and_non_finite():
    assert "position" in watch().update(0.0, 1.5, 0.0)
    assert "velocity" in watch().update(0.0, 0.0, -1.5)
    assert "non-finite" in watch().update(0.0, math.nan, 0.0)


def test_bad_arguments():
    with pytest.raises(ValueError):
        StabilityWatch(max_x=1, max_v=1, window_s=0)
    with pytest.raises(ValueError):
        StabilityWatch(max_x=1, max_v=1, window_s=1, growth=1.0)
