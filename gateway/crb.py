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


# ----------------------------------------------------------------------------- a mode pair
def pair_spectral_matrix(p: np.ndarray, n_sensors: int, fs: float, w: np.ndarray) -> np.ndarray:
    """S(w), shape (len(w), sensors, sensors), of two modes seen by ``n_sensors`` sensors with a
    single white excitation of unit variance: S = h h^H + diag(var_v), h_k = B_k(z^-1) / A(z^-1)
    with A the two modes' poles and B_k a strictly proper numerator of four coefficients (the
    modes' residues at sensor k; a ZOH-sampled 4-state structure is exactly that).
    p = (f1 [Hz], zeta1, f2, zeta2, b_1[4], ..., b_S[4], ln var_v1, ..., ln var_vS)."""
    zinv = np.exp(-1j * np.asarray(w, dtype=float))
    den = np.ones_like(zinv)
    for f, z in (p[0:2], p[2:4]):
        om = 2 * np.pi * f
        pole = np.exp((-z * om + 1j * om * np.sqrt(1 - z * z)) / fs)
        den = den * (1 - pole * zinv) * (1 - np.conj(pole) * zinv)
    h = np.array([sum(p[4 + 4 * k + j] * zinv ** (j + 1) for j in range(4)) / den for k in range(n_sensors)]).T
    s = h[:, :, None] * np.conj(h[:, None, :])
    for k in range(n_sensors):
        s[:, k, k] += np.exp(p[4 + 4 * n_sensors + k])
    return s


def pair_information(p: np.ndarray, n_sensors: int, fs: float, n: float, grid: int = 1 << 13,
                     rel_step: float = 1e-6) -> np.ndarray:
    """Whittle information of ``p`` (see :func:`pair_spectral_matrix`) for N = ``n`` samples of
    every sensor: F_ij = N / (4 pi) int tr(S^-1 d_i S S^-1 d_j S) dw, on (0, pi) as the
    integrand is even; with one sensor it is :func:`whittle_information` of ln S."""
    p = np.asarray(p, dtype=float)
    w = (np.arange(grid) + 0.5) * np.pi / grid
    s_inv = np.linalg.inv(pair_spectral_matrix(p, n_sensors, fs, w))
    ds = []
    for i in range(len(p)):
        h = rel_step * max(abs(p[i]), 1e-3 if i >= 4 + 4 * n_sensors or i < 4 else 0.0) or rel_step
        up, dn = p.copy(), p.copy()
        up[i] += h
        dn[i] -= h
        ds.append(s_inv @ ((pair_spectral_matrix(up, n_sensors, fs, w) - pair_spectral_matrix(dn, n_sensors, fs, w))
                           / (2 * h)))
    m = np.empty((len(p), len(p)))
    for i in range(len(p)):
        for j in range(i, len(p)):
            m[i, j] = m[j, i] = np.real(np.einsum("gab,gba->g", ds[i], ds[j])).sum()
    return n / (2 * np.pi) * m * (np.pi / grid)


def pair_crb(p: np.ndarray, n_sensors: int, fs: float, n: float) -> np.ndarray:
    """The Cramer-Rao bound on the covariance of (f1, zeta1, f2, zeta2) (4 x 4), the rest of
    ``p`` nuisance; the information is inverted after scaling it to a unit diagonal."""
    info = pair_information(p, n_sensors, fs, n)
    d = np.sqrt(np.diag(info))
    cov = np.linalg.inv(info / np.outer(d, d)) / np.outer(d, d)
    return cov[:4, :4]
