"""Exact simulation of linear (possibly slowly varying) structural models.

Every plant is written as a second-order system in generalised coordinates ``q``::

    M q'' + D q' + K q = F w(t)

with the first-order state ``x = [q, q']``::

    x' = A x + B w,   A = [[0, I], [-M^-1 K, -M^-1 D]],   B = [[0], [M^-1 F]].

The excitation ``w`` is white noise held constant over each sample interval (zero-order
hold), so the discretisation is exact: the matrix exponential of the augmented matrix
``[[A, B], [0, 0]] dt`` is ``[[Ad, Bd], [0, I]]`` and ``x[k+1] = Ad x[k] + Bd w[k]``
holds without truncation error.

Time-varying plants (stiffness ramp, airspeed ramp) are frozen over each sample: the
parameter is evaluated at the sample time, rounded to a fine grid so that only a few
thousand distinct systems have to be discretised, and the reported truth is computed
from exactly the rounded parameter the simulation used.

Truth: the natural frequency ``|lambda| / 2 pi`` and damping ratio ``-Re(lambda) / |lambda|``
of the continuous-time eigenvalues of ``A``, one per complex-conjugate pair, followed along
the parameter path by continuity.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy.optimize import linear_sum_assignment


def state_matrices(M, D, K, F):
    """First-order ``(A, B)`` of ``M q'' + D q' + K q = F w``.

    ``M`` is ``(n, n)``; ``D``, ``K`` (``(..., n, n)``) and ``F`` (``(..., n, m)``) may carry
    leading batch axes (one system per parameter value); they broadcast against each other.
    """
    M = np.asarray(M, dtype=float)
    D, K, F = (np.asarray(a, dtype=float) for a in (D, K, F))
    n, m = M.shape[-1], F.shape[-1]
    batch = np.broadcast_shapes(D.shape[:-2], K.shape[:-2], F.shape[:-2])
    m_inv = np.linalg.inv(M)
    A = np.zeros(batch + (2 * n, 2 * n))
    A[..., :n, n:] = np.eye(n)
    A[..., n:, :n] = -m_inv @ K
    A[..., n:, n:] = -m_inv @ D
    B = np.zeros(batch + (2 * n, m))
    B[..., n:, :] = m_inv @ F
    return A, B


def zoh(A, B, dt):
    """Exact zero-order-hold discretisation ``(Ad, Bd)``, batched over leading axes."""
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    n, m = A.shape[-1], B.shape[-1]
    aug = np.zeros(A.shape[:-2] + (n + m, n + m))
    aug[..., :n, :n] = A * dt
    aug[..., :n, n:] = B * dt
    phi = scipy.linalg.expm(aug)
    return phi[..., :n, :n], phi[..., :n, n:]


def quantise(values, decimals):
    """Round a per-sample parameter and index its distinct values in order of appearance.

    Returns ``(levels, which)`` with ``levels[which] == np.round(values, decimals)``;
    ``levels`` is ordered by first occurrence, so it follows the parameter path in time.
    """
    rounded = np.round(np.asarray(values, dtype=float), decimals)
    levels, first, inverse = np.unique(rounded, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return levels[order], rank[inverse.ravel()]


def white_noise(rng, n, psd, fs):
    """``n`` zero-order-hold samples of white noise with one-sided PSD ``psd`` (units^2/Hz).

    A held sequence of variance ``s^2`` has a low-frequency one-sided PSD ``2 s^2 / fs``, so
    ``s = sqrt(psd * fs / 2)`` keeps the excitation spectrum, and hence the response level,
    independent of the sampling rate.
    """
    return rng.standard_normal(n) * np.sqrt(psd * fs / 2.0)


def stationary_covariance(Ad, Bd, variance):
    """State covariance ``P = Ad P Ad^T + variance Bd Bd^T`` of a stable discrete system."""
    return scipy.linalg.solve_discrete_lyapunov(Ad, variance * (Bd @ Bd.T))


def stationary_state(rng, Ad, Bd, variance):
    """Initial state drawn from the stationary distribution (zero if the system is unstable).

    Starting in the stationary state removes the start-up transient from the record.
    """
    z = rng.standard_normal(Ad.shape[0])
    if np.max(np.abs(np.linalg.eigvals(Ad))) >= 1.0:
        return np.zeros(Ad.shape[0])
    eigval, eigvec = np.linalg.eigh(stationary_covariance(Ad, Bd, variance))
    return eigvec @ (np.sqrt(np.clip(eigval, 0.0, None)) * z)


def propagate(Ad, Bd, which, w, x0):
    """States ``x[k]``, shape ``(n_samples, n_states)``, of the single-input recursion

    ``x[k+1] = Ad[which[k]] x[k] + Bd[which[k]] w[k]`` from ``x[0] = x0``.
    """
    drive = Bd[which, :, 0] * w[:, None]
    states = np.empty((w.size, x0.size))
    x = x0
    for k, level in enumerate(which.tolist()):
        states[k] = x
        x = Ad[level] @ x + drive[k]
    return states


def respond(A, B, which, sensor, *, fs, psd, noise, output, rng):
    """Measured response of the single-input plant ``x' = A[which[k]] x + B[which[k]] w``.

    ``sensor`` maps the generalised coordinates to the measured displacement; with
    ``output="acceleration"`` the same combination of ``q''`` (including the direct
    feed-through of the held excitation) is returned instead. Sensor noise is white with a
    standard deviation of ``noise`` times that of the noise-free response. A 2-D ``sensor``
    (one row per sensor) gives one column per sensor, each with its own noise.

    Random draws, in order: initial state, excitation, sensor noise (sensor by sensor).
    """
    Ad, Bd = zoh(A, B, 1.0 / fs)
    variance = psd * fs / 2.0
    x0 = stationary_state(rng, Ad[which[0]], Bd[which[0]], variance)
    w = white_noise(rng, which.size, psd, fs)
    states = propagate(Ad, Bd, which, w, x0)
    out = []
    for row in np.atleast_2d(sensor):
        n = row.size
        if output == "displacement":
            clean = states[:, :n] @ row
        else:
            c_acc = row @ A[:, n:, :]
            d_acc = B[:, n:, 0] @ row
            clean = np.einsum("ki,ki->k", c_acc[which], states) + d_acc[which] * w
        out.append(clean + noise * np.std(clean) * rng.standard_normal(clean.size))
    return out[0] if np.ndim(sensor) == 1 else np.column_stack(out)


def track_modes(A):
    """Continuous-time modal eigenvalues along a path of systems ``A`` (``(P, n, n)``).

    Returns ``(P, n // 2)`` eigenvalues with positive imaginary part, ordered by frequency
    at the first system; each next system's eigenvalues are assigned, by least total
    distance, to a linear extrapolation of the two previous ones, so each column follows
    one mode even where frequencies cross.
    """
    lam = np.linalg.eigvals(A)
    upper = lam.imag > 0
    n_modes = A.shape[-1] // 2
    if not np.all(upper.sum(axis=1) == n_modes):
        raise ValueError("a mode is overdamped (real eigenvalue pair); no natural frequency")
    lam = lam[upper].reshape(len(A), n_modes)
    tracked = np.empty_like(lam)
    tracked[0] = lam[0, np.argsort(np.abs(lam[0]))]
    for p in range(1, len(lam)):
        predicted = 2 * tracked[p - 1] - tracked[p - 2] if p > 1 else tracked[0]
        cost = np.abs(predicted[:, None] - lam[p][None, :])
        match = cost.argmin(axis=1)
        if np.unique(match).size < n_modes:
            match = linear_sum_assignment(cost)[1]
        tracked[p] = lam[p, match]
    return tracked


def modal_parameters(lam):
    """``(frequency_hz, damping_ratio)`` of continuous-time eigenvalues."""
    magnitude = np.abs(lam)
    return magnitude / (2.0 * np.pi), -lam.real / magnitude
