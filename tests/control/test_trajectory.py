"""References: exact derivatives, and the bumpless bounded point-to-point move."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rovd.control.trajectory import Hold, Move, PerDof, Sinusoid


def numeric_derivative(f, t, h=1e-5):
    return (f(t + h) - f(t - h)) / (2 * h)


def test_sinusoid_derivatives_are_exact():
    ref = Sinusoid(0.5, 0.3925)
    assert float(ref.sample(0.0).x) == 0.5  # x_d = A cos(ωt): starts at the amplitude
    for t in np.linspace(0.0, 30.0, 13):
        r = ref.sample(t)
        assert float(r.v) == pytest.approx(
            numeric_derivative(lambda s: ref.sample(s).x, t), abs=1e-8
        )
        assert float(r.a) == pytest.approx(
            numeric_derivative(lambda s: ref.sample(s).v, t), abs=1e-8
        )


def test_sinusoid_vectorizes_over_dofs():
    ref = Sinusoid(np.array([0.5, 0.25]), np.array([0.3925, 0.785]))
    r = ref.sample(2.0)
    assert r.x.shape == (2,)
    assert r.x[1] == pytest.approx(0.25 * np.cos(0.785 * 2.0))


def test_hold():
    r = Hold(1.5).sample(10.0)
    assert (float(r.x), float(r.v), float(r.a)) == (1.5, 0.0, 0.0)


@settings(max_examples=60, deadline=None)
@given(
    x0=st.floats(-5, 5),
    target=st.floats(-5, 5),
    v0=st.floats(-0.3, 0.3),
    a0=st.floats(-0.1, 0.1),
    v_max=st.floats(0.05, 1.0),
    a_max=st.floats(0.02, 0.5),
)
def test_move_is_bumpless_continuous_and_bounded(x0, target, v0, a0, v_max, a_max):
    mv = Move(x0, target, v_max, a_max, t0=3.0, v0=v0, a0=a0)
    start = mv.sample(3.0)
    assert (float(start.x), float(start.v), float(start.a)) == pytest.approx((x0, v0, a0), abs=1e-9)
    ts = np.linspace(3.0, 3.0 + mv.duration * 1.2 + 1.0, 2000)
    r = [mv.sample(t) for t in ts]
    v = np.array([float(s.v) for s in r])
    a = np.array([float(s.a) for s in r])
    x = np.array([float(s.x) for s in r])
    if a0 == 0.0 and v0 == 0.0:
        assert mv.feasible  # from rest the limits can always be met
    if mv.feasible:
        assert np.abs(v).max() <= max(v_max, abs(v0)) * (1 + 1e-3)
        assert np.abs(a).max() <= max(a_max, abs(a0)) * (1 + 1e-3) + 1e-9
    assert x[-1] == pytest.approx(target) and v[-1] == 0.0 and a[-1] == 0.0
    # Continuity: no step between samples larger than the peak speed allows.
    dt = ts[1] - ts[0]
    assert np.abs(np.diff(x)).max() <= np.abs(v).max() * dt * 1.01 + 1e-8
    end = mv.sample(3.0 + mv.duration - 1e-9)
    assert float(end.x) == pytest.approx(target, abs=1e-6)


def test_move_refuses_bad_limits():
    with pytest.raises(ValueError):
        Move(0.0, 1.0, 0.0, 1.0)
    with pytest.raises(ValueError):
        Move(float("nan"), 1.0, 1.0, 1.0)


def test_per_dof_combines_scalar_references():
    ref = PerDof([Sinusoid(0.5, 0.3925), Hold(2.0), Move(0.0, 1.0, 0.1, 0.1)])
    r = ref.sample(0.0)
    np.testing.assert_allclose(r.x, [0.5, 2.0, 0.0])


@settings(max_examples=40, deadline=None)
@given(
    x0=st.floats(-2, 2),
    target=st.floats(-2, 2),
    v1=st.floats(-0.1, 0.1),
    a1=st.floats(-0.05, 0.05),
)
def test_move_can_end_in_the_state_the_next_trajectory_starts_in(x0, target, v1, a1):
    mv = Move(x0, target, 0.2, 0.1, t0=1.0, v1=v1, a1=a1)
    end = mv.sample(1.0 + mv.duration * (1 - 1e-12))
    assert (float(end.x), float(end.v), float(end.a)) == pytest.approx((target, v1, a1), abs=1e-6)


def test_the_chunked_duration_scan_chooses_what_one_scan_over_all_would():
    """A move's duration is the first of 241 candidates within the limits: found a chunk at a
    time, it must be the very one (to the bit) that scanning every candidate at once gives."""
    from rovd.control.trajectory import _first_within, _peaks_many

    rng = np.random.default_rng(3)
    for k in range(300):
        x0, x1 = rng.normal(0, 3, 2)
        v_lim, a_lim = rng.uniform(0.05, 1.5, 2)
        v0, a0 = rng.normal(0, 0.4, 2) if k % 2 else (0.0, 0.0)
        Ts = rng.uniform(0.2, 2.0) * np.geomspace(0.05, 50.0, 241)
        vp, ap = _peaks_many(x0, v0, a0, x1, Ts)
        excess = np.maximum(vp / v_lim, ap / a_lim)
        ok = np.flatnonzero(excess <= 1 + 1e-9)
        want = int(ok[0]) if ok.size else int(np.argmin(excess))
        assert _first_within(x0, v0, a0, x1, Ts, 0.0, 0.0, v_lim, a_lim) == (want, excess[want])
