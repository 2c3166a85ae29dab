"""The Whittle information reproduces the textbook AR(2) bound sigma^2 R^-1 / N."""

import numpy as np

from gateway.crb import mode_crb, whittle_information


def test_whittle_matches_ar2_closed_form():
    th = np.array([1.6, -0.9])  # y = 1.6 y[-1] - 0.9 y[-2] + e

    def log_s(p, w):
        z = np.exp(-1j * w)
        return np.log(np.exp(p[2]) / np.abs(1 - p[0] * z - p[1] * z * z) ** 2)

    n = 5000
    fim = whittle_information(log_s, np.array([th[0], th[1], 0.0]), n)
    cov = np.linalg.inv(fim)[:2, :2]
    # Autocovariances of the AR(2) with unit innovation variance (Yule-Walker).
    r0 = (1 - th[1]) / ((1 + th[1]) * ((1 - th[1]) ** 2 - th[0] ** 2))
    r1 = th[0] * r0 / (1 - th[1])
    expected = np.linalg.inv(np.array([[r0, r1], [r1, r0]])) / n
    np.testing.assert_allclose(cov, expected, rtol=1e-4)


def test_mode_crb_scales_and_orders():
    sf1, sz1 = mode_crb(10.0, 0.02, 1000.0, 1e4)
    sf4, sz4 = mode_crb(10.0, 0.02, 1000.0, 4e4)
    assert np.isclose(sf1 / sf4, 2.0, rtol=1e-6) and np.isclose(sz1 / sz4, 2.0, rtol=1e-6)
    # Lightly damped mode: sigma_f / f ~ sqrt(zeta / (omega T)) and sigma_zeta / zeta ~ sqrt(1 / (zeta omega T))
    t = 4e4 / 1000.0
    w = 2 * np.pi * 10.0
    assert 0.5 < sf4 / 10.0 / np.sqrt(0.02 / (w * t)) < 2.0
    assert 0.5 < sz4 / 0.02 / np.sqrt(1 / (0.02 * w * t)) < 2.0


def _ar_coefficients(modes, fs):
    """theta of y[t] = sum theta_k y[t-k] + e[t] whose poles are the modes (f, zeta)."""
    poles = []
    for f, z in modes:
        om = 2 * np.pi * f
        p = np.exp((-z * om + 1j * om * np.sqrt(1 - z * z)) / fs)
        poles += [p, np.conj(p)]
    return -np.real(np.poly(poles))[1:]


def test_pair_information_is_the_ar4_information_through_the_poles():
    """With one sensor, a numerator b1 z^-1 alone and no noise to speak of, the pair is an AR(4)
    with innovation variance b1^2, whose information for theta is N R (R the autocovariances of
    the unit-innovation AR(4), from its impulse response): the modal block of pair_information
    must be J^T N R J, J = d theta / d (f1, zeta1, f2, zeta2) by numpy's polynomial from roots."""
    from gateway.crb import pair_information
    fs, n, modes = 50.0, 4000.0, [(5.0, 0.12), (9.0, 0.02)]
    p = np.array([5.0, 0.12, 9.0, 0.02, 0.7, 0.0, 0.0, 0.0, np.log(1e-14)])
    info = pair_information(p, 1, fs, n, grid=1 << 14)[:4, :4]
    theta = _ar_coefficients(modes, fs)
    h = np.zeros(20000)
    h[0] = 1.0
    for t in range(1, h.size):
        h[t] = sum(theta[k] * h[t - 1 - k] for k in range(4) if t - 1 - k >= 0)
    r = np.array([h[: h.size - k] @ h[k:] for k in range(4)])
    R = np.array([[r[abs(i - j)] for j in range(4)] for i in range(4)])
    J = np.zeros((4, 4))
    flat = [v for m in modes for v in m]
    for i in range(4):
        up, dn = list(flat), list(flat)
        step = 1e-6 * abs(flat[i])
        up[i] += step
        dn[i] -= step
        J[:, i] = (_ar_coefficients([up[:2], up[2:]], fs) - _ar_coefficients([dn[:2], dn[2:]], fs)) / (2 * step)
    np.testing.assert_allclose(info, J.T @ (n * R) @ J, rtol=2e-3)


def test_a_second_sensor_never_loosens_the_pair_bound():
    """Information adds: the modal bound with both sensors is below that of either alone (the
    difference of covariances positive semi-definite)."""
    from gateway.crb import pair_crb
    fs, n = 200.0, 8000.0
    b1, b2 = [1e-3, -2e-3, 1.5e-3, -4e-4], [-5e-4, 1e-3, -3e-4, 1e-4]
    base = [5.0, 0.15, 9.0, 0.015]
    both = pair_crb(np.array(base + b1 + b2 + [np.log(1e-9), np.log(2e-9)]), 2, fs, n)
    for b, v in ((b1, 1e-9), (b2, 2e-9)):
        one = pair_crb(np.array(base + b + [np.log(v)]), 1, fs, n)
        assert np.linalg.eigvalsh(one - both).min() > -1e-9 * np.abs(one).max()
        assert np.all(np.diag(both) < np.diag(one))
