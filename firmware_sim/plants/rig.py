"""Single-degree-of-freedom test rig: a mass on a spring of adjustable stiffness.

Equation of motion, with a white-noise shaker force ``f(t)``::

    m x'' + c(t) x' + k(t) x = f(t)
    k(t) = m (2 pi f_n(t))^2,    c(t) = 2 zeta sqrt(k(t) m)

so changing the stiffness moves the natural frequency ``f_n`` while the damping ratio
``zeta`` stays fixed (the damper is scaled with the stiffness). ``m = 1 kg``,
``zeta = 0.02``; the force has a one-sided PSD of ``force_psd`` N^2/Hz (default 1, which
gives a 5 mm rms displacement at 10 Hz). The measured signal is the displacement (or
acceleration) of the mass plus white sensor noise of ``noise`` times the noise-free rms.

A time-varying frequency is evaluated at every sample time and rounded to 1 mHz; the
system is re-discretised at every distinct value, and the truth is the rounded value.
"""

from __future__ import annotations

import numpy as np

from gateway.errors import UsageError

from . import Simulation, _lti, check_common, finish

MASS_KG = 1.0
DAMPING_RATIO = 0.02
#: Time-varying natural frequencies are rounded to this many decimals of a Hz.
FREQ_DECIMALS = 3


def _simulate(name, freq_of_time, *, fs, duration, seed, noise, output, zeta, force_psd):
    """Simulate the rig with natural frequency ``freq_of_time(t)`` (Hz) at sample times ``t``."""
    n = check_common(fs=fs, duration=duration, seed=seed, noise=noise, output=output,
                     psd=force_psd)
    if not 0 < zeta < 1:
        raise UsageError(f"{name}: damping ratio must be in (0, 1), got {zeta!r}")
    t = np.arange(n) / fs
    levels, which = _lti.quantise(freq_of_time(t), FREQ_DECIMALS)
    if not np.all(levels > 0):
        raise UsageError(f"{name}: natural frequencies must be positive")
    k = MASS_KG * (2 * np.pi * levels) ** 2
    c = 2 * zeta * np.sqrt(k * MASS_KG)
    A, B = _lti.state_matrices(
        np.array([[MASS_KG]]), c[:, None, None], k[:, None, None], np.ones((1, 1))
    )
    rng = np.random.default_rng(seed)
    signal = _lti.respond(
        A, B, which, np.ones(1), fs=fs, psd=force_psd, noise=noise, output=output, rng=rng
    )
    freq, damping = _lti.modal_parameters(_lti.track_modes(A))
    meta = {"mass_kg": MASS_KG, "damping_ratio": zeta, "force_psd_n2_hz": force_psd,
            "noise": noise, "output": output, "seed": seed}
    return finish(name, fs, signal, freq[which], damping[which],
                  {"stiffness_n_m": k[which]}, meta)


def rig(fs=1000.0, duration=120.0, seed=0, noise=0.05, output="displacement",
        f0=10.0, zeta=DAMPING_RATIO, force_psd=1.0) -> Simulation:
    """Stationary rig: ``f0`` Hz (default 10), damping ratio ``zeta`` (default 0.02)."""
    return _simulate("rig", lambda t: np.full(t.shape, float(f0)), fs=fs, duration=duration,
                     seed=seed, noise=noise, output=output, zeta=zeta, force_psd=force_psd)


def rig_ramp(fs=1000.0, duration=120.0, seed=0, noise=0.05, output="displacement",
             f_start=10.0, f_end=15.0, t_start=20.0, t_end=80.0, zeta=DAMPING_RATIO,
             force_psd=1.0) -> Simulation:
    """Stiffness ramp: frequency ``f_start`` until ``t_start``, linear in frequency to
    ``f_end`` at ``t_end``, then constant (defaults 10 -> 15 Hz over 20-80 s)."""
    if not t_end > t_start:
        raise UsageError(f"rig-ramp: t_end must exceed t_start, got {t_start!r}..{t_end!r}")

    def freq(t):
        frac = np.clip((t - t_start) / (t_end - t_start), 0.0, 1.0)
        return f_start + (f_end - f_start) * frac

    return _simulate("rig-ramp", freq, fs=fs, duration=duration, seed=seed, noise=noise,
                     output=output, zeta=zeta, force_psd=force_psd)


def rig_step(fs=1000.0, duration=80.0, seed=0, noise=0.05, output="displacement",
             f_before=10.0, f_after=12.0, t_step=40.0, zeta=DAMPING_RATIO,
             force_psd=1.0) -> Simulation:
    """Stiffness step: frequency ``f_before`` for ``t < t_step``, ``f_after`` from then on
    (defaults 10 -> 12 Hz at 40 s)."""
    return _simulate("rig-step", lambda t: np.where(t < t_step, f_before, f_after), fs=fs,
                     duration=duration, seed=seed, noise=noise, output=output, zeta=zeta,
                     force_psd=force_psd)
