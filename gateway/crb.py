"""Cramer-Rao bounds of a mode's frequency and damping, from the Whittle information.

For a zero-mean stationary Gaussian process with spectrum S(w; p) observed for N samples,
the Fisher information is asymptotically  F_ij = N / (4 pi) * int_{-pi}^{pi} d_i ln S d_j ln S dw
(Whittle). The mode is the 1-DOF structure discretised exactly (ZOH on a white force), seen
through white sensor noise; nuisance parameters are both noise levels. With exponential
forgetting of memory tau, the estimator averages about N = (1 + lam) / (1 - lam) ~ 2 tau fs
samples, which is the N to compare with.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg


def whittle_information(log_spectrum, params: np.ndarray, n: float, grid: int = 1 << 15,
                        rel_step: float = 1e-5) -> np.ndarray:
    """Fisher information of ``params`` for N = ``n`` samples; ``log_spectrum(p, w)`` gives ln S."""
    w = (np.arange(grid) + 0.5) * np.pi / grid  # (0, pi): the integrand is even in w
    params = np.asarray(params, dtype=float)
    grads = []
    for i in range(len(params)):
        h = rel_step * max(abs(params[i]), 1e-3)
        up, dn = params.copy(), params.copy()
        up[i] += h
        dn[i] -= h
        grads.append((log_spectrum(up, w) - log_spectrum(dn, w)) / (2 * h))
    g = np.array(grads)
    return n / (2 * np.pi) * (g @ g.T) * (np.pi / grid)


def _mode_log_spectrum(fs: float):
    def log_s(p, w):
        f, zeta, log_force, log_noise = p
        om = 2 * np.pi * f
        a = np.array([[0.0, 1.0], [-om * om, -2 * zeta * om]])
        m = scipy.linalg.expm(np.block([[a, np.array([[0.0], [1.0]])], [np.zeros((1, 3))]]) / fs)
        ad, bd = m[:2, :2], m[:2, 2]
        z = np.exp(1j * w)
        # H(z) = C (zI - Ad)^-1 Bd with C = [1, 0], for the 2 x 2 case in closed form
        det = (z - ad[0, 0]) * (z - ad[1, 1]) - ad[0, 1] * ad[1, 0]
        h = ((z - ad[1, 1]) * bd[0] + ad[0, 1] * bd[1]) / det
        return np.log(np.exp(log_force) * np.abs(h) ** 2 + np.exp(log_noise))

    return log_s


def mode_crb(f: float, zeta: float, fs: float, n: float, noise: float = 0.05) -> tuple[float, float]:
    """(sigma_f [Hz], sigma_zeta) lower bounds for N samples; ``noise`` is the sensor noise std
    as a fraction of the response std (as in the simulated rig)."""
    log_s = _mode_log_spectrum(fs)
    w = (np.arange(1 << 15) + 0.5) * np.pi / (1 << 15)
    var_x = np.mean(np.exp(log_s(np.array([f, zeta, 0.0, -np.inf]), w)))  # force PSD 1, no noise
    p = np.array([f, zeta, 0.0, np.log(noise**2 * var_x)])
    cov = np.linalg.inv(whittle_information(log_s, p, n))
    return float(np.sqrt(cov[0, 0])), float(np.sqrt(cov[1, 1]))
