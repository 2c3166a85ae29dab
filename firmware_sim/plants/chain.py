"""Five-mass spring chain with a close pair of modes.

Masses ``m_i`` in a line, the first tied to ground by ``k_0``, each next one to its
neighbour by ``k_i``, the last free::

    ground -k0- m0 -k1- m1 -k2- m2 -k3- m3 -k4- m4

    M q'' + D q' + K q = e_4 f(t),   M = diag(m),   K tridiagonal from the springs.

Values (chosen so that two modes lie 7 % apart, the others far from them and from each
other, and every mode carries about a fifth or more of its modal mass at the tip, where the
force is applied and the response measured)::

    m = 3.5, 0.6, 0.4, 0.2, 0.2 kg
    k = 18000, 800, 3000, 2500, 2500 N/m
    natural frequencies ~ 3.50, 11.29, 12.08, 20.20, 30.02 Hz

Damping is modal, ``D = M Phi diag(2 zeta_i omega_i) Phi^T M`` with the mass-normalised
undamped mode shapes ``Phi``, so each mode keeps exactly its frequency ``omega_i`` and the
damping ratio ``zeta_i`` = 2, 1, 1.5, 2, 3 %. A white-noise force (one-sided PSD
``force_psd`` N^2/Hz) drives the tip mass; the sensor measures the tip displacement (or
acceleration) plus white noise of ``noise`` times the noise-free rms.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from . import Simulation, _lti, check_common, finish

MASSES_KG = np.array([3.5, 0.6, 0.4, 0.2, 0.2])
STIFFNESS_N_M = np.array([18000.0, 800.0, 3000.0, 2500.0, 2500.0])
DAMPING_RATIOS = np.array([0.02, 0.01, 0.015, 0.02, 0.03])


def matrices():
    """Mass, damping and stiffness matrices ``(M, D, K)`` of the chain."""
    n = MASSES_KG.size
    K = np.zeros((n, n))
    K[0, 0] = STIFFNESS_N_M[0]
    for i in range(1, n):
        k = STIFFNESS_N_M[i]
        K[i - 1 : i + 1, i - 1 : i + 1] += k * np.array([[1.0, -1.0], [-1.0, 1.0]])
    M = np.diag(MASSES_KG)
    omega2, phi = scipy.linalg.eigh(K, M)
    D = M @ phi @ np.diag(2 * DAMPING_RATIOS * np.sqrt(omega2)) @ phi.T @ M
    return M, D, K


def chain(fs=1000.0, duration=120.0, seed=0, noise=0.05, output="displacement",
          force_psd=1.0) -> Simulation:
    """Stationary 5-mode chain, force and sensor at the tip mass."""
    n = check_common(fs=fs, duration=duration, seed=seed, noise=noise, output=output,
                     psd=force_psd)
    M, D, K = matrices()
    tip = np.zeros(MASSES_KG.size)
    tip[-1] = 1.0
    A, B = _lti.state_matrices(M, D[None], K[None], tip[None, :, None])
    which = np.zeros(n, dtype=np.intp)
    rng = np.random.default_rng(seed)
    signal = _lti.respond(A, B, which, tip, fs=fs, psd=force_psd, noise=noise,
                          output=output, rng=rng)
    freq, damping = _lti.modal_parameters(_lti.track_modes(A))
    meta = {"force_psd_n2_hz": force_psd, "noise": noise, "output": output, "seed": seed}
    return finish("chain", fs, signal, freq[which], damping[which], {}, meta)
