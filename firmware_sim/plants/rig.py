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


def jump_schedule(duration: float, schedule_seed: int = 0, f_start: float = 26.0, f_min: float = 20.0,
                  f_max: float = 50.0, jump_min: float = 0.3, jump_max: float = 0.6,
                  dwell_min: float = 1.0, dwell_max: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """(jump times, frequency of each dwell): dwells of ``dwell_min`` .. ``dwell_max`` s, each
    frequency ``jump_min`` .. ``jump_max`` (relative) above or below the one before, staying
    in [f_min, f_max]; drawn from ``schedule_seed`` (not the noise's seed: as in every
    scenario, the truth does not depend on ``seed``)."""
    rng = np.random.default_rng([schedule_seed, 0x4A554D50])  # "JUMP"
    times, freqs = [0.0], [float(f_start)]
    while True:
        t = times[-1] + rng.uniform(dwell_min, dwell_max)
        if t >= duration:
            break
        f, r = freqs[-1], rng.uniform(jump_min, jump_max)
        up, down = f * (1 + r), f / (1 + r)
        if up > f_max:
            nxt = down
        elif down < f_min:
            nxt = up
        else:
            nxt = up if rng.random() < 0.5 else down
        times.append(t)
        freqs.append(round(nxt, FREQ_DECIMALS))
    return np.array(times), np.array(freqs)


def rig_jumps(fs=5000.0, duration=40.0, seed=0, noise=0.05, output="displacement",
              f_start=26.0, schedule_seed=0, zeta=DAMPING_RATIO, force_psd=1.0) -> Simulation:
    """Repeated stiffness jumps (a beam whose support clamps and releases, a rig switched
    between configurations): every 1-2 s the frequency jumps by 30-60 % up or down within
    20..50 Hz, from ``f_start`` (default 26 Hz), in the order ``schedule_seed`` draws.
    ``meta`` holds the jump times and the dwells' frequencies."""
    times, freqs = jump_schedule(float(duration), int(schedule_seed), float(f_start))
    sim = _simulate("rig-jumps", lambda t: freqs[np.searchsorted(times, t, side="right") - 1], fs=fs,
                    duration=duration, seed=seed, noise=noise, output=output, zeta=zeta,
                    force_psd=force_psd)
    sim.meta.update({"jump_times_s": tuple(float(v) for v in times[1:]),
                     "dwell_freqs_hz": tuple(float(v) for v in freqs)})
    return sim
