"""The control laws term by term (eqs. 8, 11, 13, 18, 25) and their update laws (23, 29, 32)."""

import numpy as np
import pytest

from rovd.control.controllers import Law, TrackingController

PSI = np.array([266.3, 1173.4, 2.0, -1.96])
GAMMA = np.array([5000.0, 1e5, 10.0, 0.1])
KP, KD, EPS = 500.0, 200.0, 0.7
XD, VD, AD, XP, VP = 0.3, 0.2, -0.05, 0.1, -0.1


def make(law, psi0=None):
    return TrackingController(int(law), KP, KD, GAMMA, EPS, PSI, psi0)


@pytest.mark.parametrize(
    ("law", "expected"),
    [
        (Law.PD, KP * (XD - XP) + KD * (VD - VP)),  # (8)
        (
            Law.EL,
            PSI[0] * AD
            + PSI[1] * VP * abs(VP)
            + PSI[2] * VD
            + PSI[3]
            + KP * (XD - XP)
            + KD * (VD - VP),
        ),  # (11)
        (
            Law.NL,
            PSI[0] * AD
            + PSI[1] * VD * abs(VD)
            + PSI[2] * VD
            + PSI[3]
            + KP * (XD - XP)
            + KD * (VD - VP),
        ),  # (13)
    ],
    ids=lambda v: v.name if isinstance(v, Law) else "",
)
def test_fixed_laws_match_the_paper(law, expected):
    out = make(law).step(XD - XP, VD, AD, VP, 0.01)
    assert float(out.tau) == pytest.approx(expected, rel=1e-12)
    assert float(out.tau_ff + out.tau_p + out.tau_d) == pytest.approx(expected, rel=1e-12)
    assert float(out.tau_p) == pytest.approx(KP * (XD - XP))
    assert float(out.tau_d) == pytest.approx(KD * (VD - VP))


@pytest.mark.parametrize(
    ("law", "s", "eps"),
    [(Law.AEL, VP, 0.0), (Law.ANL, VD, 0.0), (Law.EANL, VD, EPS)],
    ids=["AEL", "ANL", "EANL"],
)
def test_adaptive_update_laws(law, s, eps):
    psi0 = np.array([100.0, 500.0, 1.0, 0.5])
    ctl = make(law, psi0)
    dt = 0.02
    out = ctl.step(XD - XP, VD, AD, VP, dt)
    X = np.array([AD, s * abs(s), VD, 1.0])  # (23) / (29) / (33)
    psi1 = psi0 + dt * GAMMA * X * ((VD - VP) + eps * (XD - XP))  # (23) / (29) / (32)
    np.testing.assert_allclose(ctl.psi, psi1, rtol=1e-12)
    assert float(out.tau_ff) == pytest.approx(psi1 @ X, rel=1e-12)  # (18) / (25)


def test_fixed_laws_ignore_initial_estimates_and_do_not_adapt():
    ctl = make(Law.NL, psi0=[1.0, 1.0, 1.0, 1.0])
    ctl.step(XD - XP, VD, AD, VP, 0.01)
    np.testing.assert_array_equal(ctl.psi, PSI)
    pd = make(Law.PD)
    pd.step(XD - XP, VD, AD, VP, 0.01)
    np.testing.assert_array_equal(pd.psi, 0.0)


def test_vectorized_per_dof_laws_equal_separate_scalar_controllers():
    laws = [Law.PD, Law.EL, Law.NL, Law.AEL, Law.ANL, Law.EANL]
    bank = TrackingController(np.array(laws, dtype=int), KP, KD, GAMMA, EPS, PSI, PSI * 0.5)
    singles = [make(lw, PSI * 0.5) for lw in laws]
    rng = np.random.default_rng(1)
    for _ in range(20):
        xd, vd, ad, xp, vp = rng.normal(size=(5, len(laws)))
        out = bank.step(xd - xp, vd, ad, vp, 0.01)
        for i, c in enumerate(singles):
            o = c.step(xd[i] - xp[i], vd[i], ad[i], vp[i], 0.01)
            assert float(o.tau) == pytest.approx(out.tau[i], rel=1e-12, abs=1e-12)
            np.testing.assert_allclose(c.psi, bank.psi[i], rtol=1e-12)


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
def test_non_finite_input_gives_zero_force_and_keeps_estimates():
    ctl = TrackingController(np.full(4, int(Law.ANL)), KP, KD, GAMMA, EPS, PSI, PSI)
    before = ctl.psi.copy()
    xp = np.array([0.1, np.nan, 0.1, 0.1])
    vd = np.array([0.2, 0.2, np.inf, 0.2])
    out = ctl.step(XD - xp, vd, np.full(4, AD), np.full(4, VP), 0.01)
    assert np.all(np.isfinite(out.tau))
    assert list(out.valid) == [True, False, False, True]
    assert out.tau[1] == 0.0 and out.tau[2] == 0.0
    np.testing.assert_array_equal(ctl.psi[1:3], before[1:3])
    assert not np.array_equal(ctl.psi[0], before[0])


def test_freeze_holds_estimates_of_flagged_dofs_only():
    ctl = TrackingController(np.full(2, int(Law.EANL)), KP, KD, GAMMA, EPS, PSI, PSI)
    before = ctl.psi.copy()
    ctl.step(
        np.full(2, XD - XP),
        np.full(2, VD),
        np.full(2, AD),
        np.full(2, VP),
        0.01,
        freeze=np.array([True, False]),
    )
    np.testing.assert_array_equal(ctl.psi[0], before[0])
    assert not np.array_equal(ctl.psi[1], before[1])


def test_zero_dt_does_not_adapt():
    ctl = make(Law.ANL, PSI)
    ctl.step(XD - XP, VD, AD, VP, 0.0)
    np.testing.assert_array_equal(ctl.psi, PSI)


@pytest.mark.parametrize("bad", [{"kp": 0.0}, {"kd": -1.0}, {"gamma": [-1, 0, 0, 0]}])
def test_bad_gains_are_refused(bad):
    args = {"law": 2, "kp": KP, "kd": KD, "gamma": GAMMA, "eps": 0.0, "model_psi": PSI} | bad
    with pytest.raises(ValueError):
        TrackingController(**args)


def test_law_names_parse():
    assert Law.parse("εANL") is Law.EANL
    assert Law.parse("eanl") is Law.EANL
    assert Law.parse("nl") is Law.NL
    with pytest.raises(ValueError, match="unknown controller"):
        Law.parse("PID")


def _pair(law, rng, bounded):
    """The same four-DOF controller twice: shape (4,) (the plain-float path of one vehicle)
    and shape (1, 4) (the vectorized path of a batch)."""
    kp = rng.uniform(10, 500, 4)
    kd = rng.uniform(10, 500, 4)
    gamma = rng.uniform(0, 50, (4, 4))
    eps = rng.uniform(0, 2, 4)
    model = rng.uniform(-5, 300, (4, 4))
    psi0 = rng.uniform(-5, 300, (4, 4))
    lo, hi = (model - 50, model + 50) if bounded else (None, None)

    def make(shape):
        def b(a):
            return None if a is None else np.reshape(a, shape + np.shape(a)[1:])

        return TrackingController(
            np.reshape(law, shape), b(kp), b(kd), b(gamma), b(eps), b(model), b(psi0), b(lo), b(hi)
        )

    return make((4,)), make((1, 4))


@pytest.mark.parametrize("bounded", [False, True])
def test_one_vehicle_float_path_agrees_with_the_vectorized_path(bounded):
    """One written law (``law_step``) on floats and on arrays: the same numbers, bit for bit."""
    rng = np.random.default_rng(7)
    for _ in range(30):
        law = rng.integers(0, len(Law), 4)
        small, batch = _pair(law, rng, bounded)
        for k in range(40):
            dx, v_d, a_d, v = (rng.normal(0, 1.5, 4) for _ in range(4))
            if k % 13 == 5:
                dx[rng.integers(4)] = np.nan
            freeze = rng.random(4) < 0.3 if k % 3 else None
            dt = 0.0 if k == 0 else 0.01
            a = small.step(dx, v_d, a_d, v, dt, freeze)
            b = batch.step(
                dx[None],
                v_d[None],
                a_d[None],
                v[None],
                dt,
                None if freeze is None else freeze[None],
            )
            for name in ("tau", "tau_ff", "tau_p", "tau_d", "dx", "dv"):
                np.testing.assert_array_equal(getattr(a, name), getattr(b, name)[0], err_msg=name)
            np.testing.assert_array_equal(a.valid, b.valid[0])
            np.testing.assert_array_equal(small.psi, batch.psi[0])
            if k % 7 == 6:  # a saturated tick's update taken back, both ways
                mask = rng.random(4) < 0.5
                ua, ub = small.undo_adaptation(mask), batch.undo_adaptation(mask[None])
                np.testing.assert_array_equal(ua.tau, ub.tau[0])
                np.testing.assert_array_equal(small.psi, batch.psi[0])
