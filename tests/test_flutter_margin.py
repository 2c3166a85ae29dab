"""The flutter margin of a mode pair (csrc/mgw_flutter.c) against independent oracles:

* the Routh test function computed from the product polynomial's coefficients (numpy's
  polymul of the two modes' factors), not from the factorised form the C code uses;
* the stability of the product polynomial's roots (numpy's roots);
* for the uncertainty, central differences of that Routh expression (not the C code's
  closed-form gradient) and a Monte Carlo spread of the margin over sampled estimates.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gateway.errors import UsageError

kernel = pytest.importorskip("gateway._mgw_kernel", reason="the C kernel is not built")
from gateway.flutter import ModeEstimate, margin  # noqa: E402


def factor(f, z):
    """s^2 + 2 beta s + beta^2 + omega^2 of one mode (Hz, damping ratio)."""
    wn = 2 * math.pi * f
    beta, omega = z * wn, wn * math.sqrt(1 - z * z)
    return np.array([1.0, 2 * beta, beta * beta + omega * omega])


def routh(f1, z1, f2, z2):
    """(F, the largest term's size) from the coefficients of the product polynomial."""
    _, a3, a2, a1, a0 = np.polymul(factor(f1, z1), factor(f2, z2))
    terms = (a1 * a2 / a3, (a1 / a3) ** 2, a0)
    return terms[0] - terms[1] - terms[2], max(abs(t) for t in terms)


def random_pairs(n, seed):
    rng = np.random.default_rng(seed)
    f = rng.uniform(0.5, 60.0, size=(n, 2))
    z = rng.uniform(-0.3, 0.6, size=(n, 2))
    return f, z


def test_the_closed_form_equals_the_routh_expression():
    f, z = random_pairs(4000, 1)
    checked = 0
    for (f1, f2), (z1, z2) in zip(f, z):
        m = margin(ModeEstimate(f1, z1), ModeEstimate(f2, z2))
        beta_sum = z1 * f1 + z2 * f2
        if beta_sum <= 0:
            assert m is None
            continue
        expected, scale = routh(f1, z1, f2, z2)
        assert abs(m.value - expected) <= 1e-12 * scale, (f1, z1, f2, z2)
        checked += 1
    assert checked > 2000


def test_the_margin_is_symmetric_and_zero_at_a_zero_decay_rate():
    a, b = ModeEstimate(5.09, 0.17), ModeEstimate(9.15, 0.0036)
    assert margin(a, b).value == margin(b, a).value > 0
    assert margin(ModeEstimate(5.09, 0.17), ModeEstimate(9.15, 0.0)).value == 0.0
    assert margin(ModeEstimate(7.0, 0.0), ModeEstimate(9.15, 0.02)).value == 0.0


def test_the_sign_of_the_margin_is_the_stability_of_the_pair():
    f, z = random_pairs(3000, 2)
    seen = {True: 0, False: 0}
    for (f1, f2), (z1, z2) in zip(f, z):
        roots = np.roots(np.polymul(factor(f1, z1), factor(f2, z2)))
        stable = bool(np.all(roots.real < 0))
        m = margin(ModeEstimate(f1, z1), ModeEstimate(f2, z2))
        if m is None:  # the summed decay is not positive: never stable
            assert not stable
            continue
        assert (m.value > 0) == stable, (f1, z1, f2, z2)
        seen[stable] += 1
    assert seen[True] > 500 and seen[False] > 500


def test_the_sigma_is_the_delta_method_over_both_modes_covariances():
    rng = np.random.default_rng(3)
    for _ in range(200):
        f1, f2 = rng.uniform(2.0, 30.0, 2)
        z1, z2 = rng.uniform(0.002, 0.3, 2)
        sf, sz = rng.uniform(1e-3, 0.05, 2) * np.array([f1, 0.05])
        rho = rng.uniform(-0.9, 0.9)
        a = ModeEstimate(f1, z1, sf, sz, rho * sf * sz)
        b = ModeEstimate(f2, z2, 0.5 * sf, 2 * sz, -rho * sf * sz)
        # gradient of the Routh expression by central differences
        x = np.array([f1, z1, f2, z2])
        grad = np.empty(4)
        for k in range(4):
            h = 1e-6 * max(abs(x[k]), 1e-2)
            up, down = x.copy(), x.copy()
            up[k] += h
            down[k] -= h
            grad[k] = (routh(*up)[0] - routh(*down)[0]) / (2 * h)
        cov = np.zeros((4, 4))
        cov[:2, :2] = [[a.freq_sigma_hz ** 2, a.cov_fz], [a.cov_fz, a.damping_sigma ** 2]]
        cov[2:, 2:] = [[b.freq_sigma_hz ** 2, b.cov_fz], [b.cov_fz, b.damping_sigma ** 2]]
        expected = math.sqrt(grad @ cov @ grad)
        assert margin(a, b).sigma == pytest.approx(expected, rel=1e-5)


def test_the_sigma_matches_the_spread_of_sampled_estimates():
    """Small uncertainties (where the delta method holds): the Monte Carlo spread of F."""
    a = ModeEstimate(5.09, 0.15, 0.01, 0.004, 0.3 * 0.01 * 0.004)
    b = ModeEstimate(9.15, 0.02, 0.005, 0.001)
    rng = np.random.default_rng(4)
    n = 20000
    fa_za = rng.multivariate_normal([a.freq_hz, a.damping], [[a.freq_sigma_hz ** 2, a.cov_fz],
                                                            [a.cov_fz, a.damping_sigma ** 2]], n)
    fb = rng.normal(b.freq_hz, b.freq_sigma_hz, n)
    zb = rng.normal(b.damping, b.damping_sigma, n)
    values = np.array([margin(ModeEstimate(*fa_za[k]), ModeEstimate(fb[k], zb[k])).value for k in range(n)])
    # the standard error of a standard deviation from 20 000 samples is 0.5 %
    assert margin(a, b).sigma == pytest.approx(values.std(), rel=0.03)


def test_the_float_build_keeps_its_precision_near_flutter():
    """The factorised form has no cancellation: at a decay rate 1e-5 of the other, the float
    build's F is within float rounding of the double one (the Routh expression in float loses
    every digit there)."""
    f32 = pytest.importorskip("gateway._mgw_kernel_f32", reason="the float kernel is not built")
    ffi, lib = f32.ffi, f32.lib
    for z1 in (1e-3, 1e-5, 1e-7):
        a, b = ffi.new("mgw_flutter_mode *"), ffi.new("mgw_flutter_mode *")
        a.freq_hz, a.damping = 5.09, 0.17
        b.freq_hz, b.damping = 9.15, z1
        out = ffi.new("float *")
        assert lib.mgw_flutter_margin(a, b, out, ffi.NULL) == lib.MGW_FLUTTER_OK
        exact = margin(ModeEstimate(5.09, 0.17), ModeEstimate(9.15, z1)).value
        assert out[0] == pytest.approx(exact, rel=2e-6)


@pytest.mark.parametrize("bad", [dict(freq_hz=0.0), dict(freq_hz=-1.0), dict(freq_hz=math.nan),
                                 dict(damping=1.0), dict(damping=-1.0), dict(damping=math.inf),
                                 dict(freq_sigma_hz=math.nan), dict(cov_fz=math.inf)])
def test_an_estimate_the_margin_has_no_meaning_for_is_refused(bad):
    good = dict(freq_hz=5.0, damping=0.02, freq_sigma_hz=0.01, damping_sigma=0.001)
    with pytest.raises(UsageError, match="no flutter margin"):
        margin(ModeEstimate(**{**good, **bad}), ModeEstimate(9.0, 0.01))


def test_a_negative_variance_is_refused_by_the_c_function():
    ffi, lib = kernel.ffi, kernel.lib
    a, b = ffi.new("mgw_flutter_mode *"), ffi.new("mgw_flutter_mode *")
    a.freq_hz, a.damping, b.freq_hz, b.damping = 5.0, 0.02, 9.0, 0.01
    a.var_f = -1e-6
    out, sig = ffi.new("double *"), ffi.new("double *")
    assert lib.mgw_flutter_margin(a, b, out, sig) == lib.MGW_FLUTTER_ERR_INPUT
    assert math.isnan(out[0]) and math.isnan(sig[0])
    assert lib.mgw_flutter_margin(ffi.NULL, b, out, sig) == lib.MGW_FLUTTER_ERR_NULL


# ----------------------------------------------------------------------------- extrapolation
from gateway.flutter import extrapolate, speed_from_pressure  # noqa: E402


def oracle_fit(x, y, sigma):
    """numpy's weighted polyfit (degree 2, in x), its unscaled covariance scaled by the
    reduced chi-square when that exceeds 1 (the rule mgw_flutter.h states)."""
    coef, cov = np.polyfit(x, y, 2, w=1 / sigma, cov="unscaled")
    chi2 = float(np.sum(((y - np.polyval(coef, x)) / sigma) ** 2))
    if len(x) > 3 and chi2 / (len(x) - 3) > 1:
        cov = cov * chi2 / (len(x) - 3)
    return coef, cov, chi2


def first_crossing(fn, x0, x1, n=400001):
    grid = np.linspace(x0, x1, n)
    v = fn(grid)
    below = np.flatnonzero(v <= 0)
    return grid[below[0]] if below.size else math.inf


def test_the_extrapolation_is_the_weighted_quadratic_fit_and_its_95_percent_band():
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(60):
        x = np.sort(rng.uniform(5e3, 2e4, rng.integers(3, 12)))
        x[0], x[-1] = 5e3, 2e4
        root_true = rng.uniform(2.2e4, 4e4)
        sigma = rng.uniform(0.5, 2.0, len(x)) * 2e3
        y = 1e5 * (1 - (x / root_true) ** 2) + rng.normal(0, 1, len(x)) * sigma
        p = extrapolate(x, y, sigma)
        coef, cov, chi2 = oracle_fit(x, y, sigma)
        roots = np.roots(coef)
        beyond = sorted(r.real for r in roots if abs(r.imag) < 1e-9 * abs(r) and r.real > x[-1])
        if p is None:
            # no zero within the search range (8 spans beyond the last point)
            assert not beyond or beyond[0] > x[-1] + 8 * (x[-1] - x[0]) or np.polyval(coef, x[-1]) <= 0
            continue
        assert p.chi2 == pytest.approx(chi2, rel=1e-6, abs=1e-9)
        if np.polyval(coef, x[-1]) > 0:
            assert p.root == pytest.approx(beyond[0], rel=1e-9)
        span = x[-1] - x[0]

        def band(side):
            def fn(q):
                g = np.stack([q ** 2, q, np.ones_like(q)])
                s = np.sqrt(np.einsum("ik,ij,jk->k", g, cov, g))
                return np.polyval(coef, q) + side * 1.959963984540054 * s
            return fn

        step = 8 * span / 400000
        assert p.lo == pytest.approx(first_crossing(band(-1), x[-1], x[-1] + 8 * span), abs=2 * step)
        hi = first_crossing(band(+1), x[-1], x[-1] + 8 * span)
        assert (p.hi == hi == math.inf) or p.hi == pytest.approx(hi, abs=2 * step)
        assert p.lo <= p.root <= p.hi
        checked += 1
    assert checked > 40


def test_an_exact_quadratic_gives_its_zero_and_a_fit_that_never_reaches_zero_gives_none():
    q = np.array([1e4, 1.2e4, 1.4e4, 1.6e4])
    p = extrapolate(q, 3e5 * (1 - (q / 2e4) ** 2), np.full(4, 1e3))
    assert p.root == pytest.approx(2e4, rel=1e-12)
    assert extrapolate(q, 1e5 + 0 * q, np.full(4, 1e3)) is None  # flat: no flutter ahead
    assert extrapolate(q, 1e5 + q, np.full(4, 1e3)) is None  # rising margin
    assert extrapolate([1.0, 1.0, 2.0], [3.0, 2.0, 1.0], [1, 1, 1]) is None  # two distinct x only


@pytest.mark.parametrize("x, y, s", [([1, 2, 3], [3, 2, np.nan], [1, 1, 1]), ([1, 2, 3], [3, 2, 1], [1, 0, 1]),
                                     ([1, 2, np.inf], [3, 2, 1], [1, 1, 1])])
def test_bad_test_points_are_refused(x, y, s):
    with pytest.raises(UsageError):
        extrapolate(x, y, s)
    with pytest.raises(UsageError, match="3 to"):
        extrapolate([1, 2], [1, 0], [1, 1])


def test_speed_from_dynamic_pressure():
    assert speed_from_pressure(0.5 * 1.225 * 180.0 ** 2, 1.225) == pytest.approx(180.0)
    assert speed_from_pressure(math.inf, 1.225) == math.inf


@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("cc", ["gcc", "clang", "arm-none-eabi-gcc"])
def test_the_flutter_c_compiles_warnings_clean(tmp_path, cc, real):
    from conftest import assert_compiles_warnings_clean

    assert_compiles_warnings_clean(tmp_path, cc, real, "mgw_flutter.c")
