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
