"""The five-mass chain with a rotating machine on it: its response plus narrow harmonic lines.

A machine running at about ``harmonic_hz`` (default 24 Hz, 1440 rpm) with an unbalance adds a
nearly pure sinusoid at its rotation frequency to the measured response, and a weaker one at
twice that (misalignment, default 48 Hz). The structure is :mod:`.chain` unchanged (the same
modes, truth and random draws, so ``chain-harmonic`` with a seed is ``chain`` with that seed
plus the lines); its white-noise excitation is what makes the modes random-excited, while the
lines are deterministic: constant amplitude, and a speed that wanders slowly by
``wander`` (default 0.2 %) as a real drive's does::

    f_rot(t) = harmonic_hz * (1 + wander * sin(2 pi t / 23 s + phi_0))
    line_k(t) = a_k cos(k * theta(t) + phi_k),  theta' = 2 pi f_rot,  k = 1 .. orders

with ``a_1 = harmonic_level`` times the rms of the chain's measured response (default 0.05:
the 24 Hz line stands far above the 20 and 30 Hz modes in the spectrum) and ``a_k = a_1 / k``.
The phases ``phi_*`` come from a generator of their own (seeded ``[seed, 1]``), so the chain's
draws are untouched. The lines are not modes: the truth holds the chain's five modes only; the
rotation frequency is in ``extra["harmonic_hz"]`` (a truth-file column), the lines'
frequencies at t = 0 and amplitudes in ``meta["harmonic_hz"]`` and
``meta["harmonic_amplitude"]``.
"""

from __future__ import annotations

import numpy as np

from gateway.errors import UsageError

from . import Simulation, _real, chain as _chain, finish

#: Period of the slow speed wander, s.
WANDER_PERIOD_S = 23.0


def chain_harmonic(fs=1000.0, duration=120.0, seed=0, noise=0.05, output="displacement",
                   force_psd=1.0, harmonic_hz=24.0, harmonic_level=0.05, orders=2,
                   wander=0.002) -> Simulation:
    """The chain (:func:`.chain.chain`) plus lines at ``k * harmonic_hz``, k = 1 .. orders."""
    if _real(harmonic_hz, "harmonic frequency") <= 0:
        raise UsageError(f"chain-harmonic: harmonic frequency must be positive, "
                         f"got {harmonic_hz!r}")
    if _real(harmonic_level, "harmonic level") < 0:
        raise UsageError(f"chain-harmonic: harmonic level must be non-negative, "
                         f"got {harmonic_level!r}")
    if not 0 <= _real(wander, "speed wander") < 0.5:
        raise UsageError(f"chain-harmonic: speed wander must be in [0, 0.5), got {wander!r}")
    if isinstance(orders, bool) or not isinstance(orders, (int, np.integer)) or orders < 1:
        raise UsageError(f"chain-harmonic: orders must be a positive integer, got {orders!r}")
    top = orders * harmonic_hz * (1 + wander)
    if top >= _real(fs, "sampling rate") / 2:
        raise UsageError(f"chain-harmonic: the harmonic line at {top:.4g} Hz is above the "
                         f"Nyquist frequency {fs / 2:g} Hz")
    noisy = _chain.chain(fs=fs, duration=duration, seed=seed, noise=noise, output=output,
                         force_psd=force_psd)
    rng = np.random.default_rng([seed, 1])
    t = np.arange(noisy.signal.size) / fs
    phase0 = rng.uniform(0.0, 2 * np.pi, size=orders + 1)
    f_rot = harmonic_hz * (1 + wander * np.sin(2 * np.pi * t / WANDER_PERIOD_S + phase0[0]))
    theta = 2 * np.pi * np.concatenate(([0.0], np.cumsum(f_rot[:-1]) / fs))
    amplitude = harmonic_level * np.std(noisy.signal)
    lines = sum(amplitude / k * np.cos(k * theta + phase0[k]) for k in range(1, orders + 1))
    signal = noisy.signal + lines
    meta = dict(noisy.meta)
    meta.update({"harmonic_hz": tuple(k * float(f_rot[0]) for k in range(1, orders + 1)),
                 "harmonic_amplitude": tuple(amplitude / k for k in range(1, orders + 1)),
                 "wander": wander})
    return finish("chain-harmonic", fs, signal, noisy.truth_freq, noisy.truth_damping,
                  {"harmonic_hz": f_rot}, meta)
