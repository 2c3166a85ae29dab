"""The kernel's modal bounds against an independent oracle: the delta method with the
Jacobian of (f, zeta) with respect to the AR(2) parameters taken numerically by mpmath at 40
significant digits from the pole map itself (s = ln(p) / Td, f = |s| / 2 pi, zeta = -Re s / |s|),
not from the kernel's closed-form derivatives."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest

from gateway import _mgw_kernel, _mgw_kernel_f32

mpmath.mp.dps = 40


def _modal_mp(th1, th2, td):
    """(f, zeta) of the poles of z^2 - th1 z - th2 from the complex pole, in mpmath."""
    th1, th2 = mpmath.mpf(th1), mpmath.mpf(th2)
    p = (th1 + mpmath.sqrt(mpmath.mpc(th1 * th1 + 4 * th2))) / 2  # upper half plane
    s = mpmath.log(p) / td
    return abs(s) / (2 * mpmath.pi), -s.real / abs(s)


def _oracle(theta, cov, td):
    jac = mpmath.matrix(2, 2)
    for j in range(2):
        for i in range(2):
            def g(t, i=i, j=j):
                th = [mpmath.mpf(theta[0]), mpmath.mpf(theta[1])]
                th[j] = t
                return _modal_mp(th[0], th[1], td)[i]
            jac[i, j] = mpmath.diff(g, mpmath.mpf(theta[j]))
    p = mpmath.matrix([[cov[0], cov[1]], [cov[1], cov[2]]])
    v = jac * p * jac.T
    f, z = _modal_mp(theta[0], theta[1], td)
    return float(f), float(z), float(mpmath.sqrt(v[0, 0])), float(mpmath.sqrt(v[1, 1]))


def _cases(n, seed=3):
    """Random modes over the kernel's range (2..32 samples per period at the decimated rate,
    damping -5 % .. 30 %) with random symmetric positive-definite parameter covariances."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        td = 10.0 ** rng.uniform(-4, -1)
        spp = rng.uniform(2.5, 32.0)
        f = 1.0 / (spp * td)
        zeta = rng.uniform(-0.05, 0.3)
        w = 2 * math.pi * f
        rad = math.exp(-zeta * w * td)
        theta = (2 * rad * math.cos(w * math.sqrt(1 - zeta * zeta) * td), -rad * rad)
        a = rng.normal(size=(2, 2)) * 10.0 ** rng.uniform(-5, -2)
        c = a @ a.T
        yield theta, (c[0, 0], c[0, 1], c[1, 1]), td


def _kernel(mod, theta, cov, td):
    ffi, lib = mod.ffi, mod.lib
    out = ffi.new("mgw_modal *")
    status = lib.mgw_modal_estimate(ffi.new("mgw_real[2]", list(theta)), ffi.new("mgw_real[3]", list(cov)), td, out)
    return status, (out.freq_hz, out.damping, out.freq_sigma_hz, out.damping_sigma)


@pytest.mark.parametrize("mod, rtol", [(_mgw_kernel, 1e-9), (_mgw_kernel_f32, 2e-3)], ids=["double", "float"])
def test_bounds_equal_the_delta_method_with_the_exact_jacobian(mod, rtol):
    lib = mod.lib
    for theta, cov, td in _cases(60):
        status, got = _kernel(mod, theta, cov, td)
        want = _oracle(theta, cov, td)
        assert not status & lib.MGW_ST_REAL_POLES
        assert bool(status & lib.MGW_ST_UNSTABLE) == (want[1] < 0)
        if mod is _mgw_kernel_f32:
            # the float build's inputs are rounded: compare with the oracle at those inputs
            th32 = [float(np.float32(t)) for t in theta]
            want = _oracle(th32, [float(np.float32(c)) for c in cov], float(np.float32(td)))
        assert got[0] == pytest.approx(want[0], rel=rtol)
        assert got[1] == pytest.approx(want[1], abs=rtol * max(abs(want[1]), 1e-2))
        assert got[2] == pytest.approx(want[2], rel=rtol)
        assert got[3] == pytest.approx(want[3], rel=rtol)


def test_real_poles_are_refused_and_nothing_is_written():
    ffi, lib = _mgw_kernel.ffi, _mgw_kernel.lib
    for theta in [(1.9, -0.8), (0.5, 0.1), (1.0, 0.0), (float("nan"), -0.5)]:
        out = ffi.new("mgw_modal *", {"freq_hz": 7.0})
        status = lib.mgw_modal_estimate(ffi.new("mgw_real[2]", list(theta)), ffi.new("mgw_real[3]", [1e-6, 0, 1e-6]), 0.01, out)
        assert status & lib.MGW_ST_REAL_POLES
        assert out.freq_hz == 7.0


def test_poles_next_to_the_real_axis_report_a_finite_huge_variance():
    """d omega_d / d theta grows as 1 / r towards the real axis: large, finite sigmas."""
    ffi, lib = _mgw_kernel.ffi, _mgw_kernel.lib
    th1 = 1.9
    th2 = -th1 * th1 / 4 - 1e-14  # r = sqrt(-(th1^2 + 4 th2)) about 2e-7
    out = ffi.new("mgw_modal *")
    status = lib.mgw_modal_estimate(ffi.new("mgw_real[2]", [th1, th2]), ffi.new("mgw_real[3]", [1e308, 0.0, 1e308]), 0.01, out)
    assert not status & lib.MGW_ST_REAL_POLES
    assert out.freq_sigma_hz == math.sqrt(1e60) and out.damping_sigma == math.sqrt(1e60)  # MGW_HUGE
