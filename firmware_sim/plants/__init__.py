"""Simulated test structures ("plants") with exact modal truth.

Each scenario simulates a linear structure excited by white noise, discretised exactly
(zero-order hold on the excitation, see :mod:`._lti`), and returns the measured response
together with the natural frequency and damping ratio of every mode at every sample.

Scenarios:

``rig``       1-DOF rig, 10 Hz, 2 % damping, stationary (:mod:`.rig`)
``rig-ramp``  the rig with stiffness ramped so the frequency goes 10 -> 15 Hz
``rig-step``  the rig with a stiffness step, 10 -> 12 Hz at t = 40 s
``rig-jumps`` the rig at 5 kHz with a jump of 30-60 % in frequency every 1-2 s (20..50 Hz)
``flutter``   Wright & Cooper binary flap-pitch wing, airspeed ramped through flutter (:mod:`.wing`)
``flutter-steps`` the same wing flown as a flight test: constant-airspeed test points, then into flutter
``chain``     5-mass spring chain with a close mode pair (:mod:`.chain`)
``chain-harmonic`` the chain plus a rotating machine's harmonic lines at 24 and 48 Hz (:mod:`.harmonic`)
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from gateway.errors import UsageError

OUTPUTS = ("displacement", "acceleration")


@dataclass
class Simulation:
    """A simulated measurement and its exact modal truth.

    ``truth_freq`` / ``truth_damping`` have shape ``(n, n_modes)``: natural frequency (Hz)
    and damping ratio (negative when unstable) of the instantaneous continuous-time
    eigenvalues, columns in the order of the initial (wind-off) frequencies and each column
    following one mode by continuity. ``extra`` holds further per-sample series (e.g.
    ``airspeed_m_s``); ``meta`` holds scalar facts about the run (e.g. ``flutter_speed_m_s``).
    ``sensors`` holds further measured responses of the same run (name -> samples: another
    sensor seeing the same excitation, with its own sensor noise); ``signal`` is the first.
    """

    name: str
    fs: float
    signal: np.ndarray
    truth_freq: np.ndarray
    truth_damping: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, object] = field(default_factory=dict)
    sensors: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n_modes(self) -> int:
        return self.truth_freq.shape[1]

    def time(self) -> np.ndarray:
        """Sample times in seconds: sample ``k`` at ``k / fs``."""
        return np.arange(self.signal.size) / self.fs


def _real(value, what) -> float:
    """``value`` as a finite float, or :class:`UsageError` naming ``what``."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise UsageError(f"{what} must be a number, got {value!r}") from None
    if not np.isfinite(number):
        raise UsageError(f"{what} must be finite, got {value!r}")
    return number


def check_common(*, fs, duration, seed, noise, output, psd) -> int:
    """Validate the arguments every scenario takes; return the number of samples.

    ``psd`` is the one-sided PSD of the white-noise excitation.
    """
    if _real(fs, "sampling rate") <= 0:
        raise UsageError(f"sampling rate must be positive, got {fs!r} Hz")
    if _real(duration, "duration") <= 0:
        raise UsageError(f"duration must be positive, got {duration!r} s")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise UsageError(f"seed must be a non-negative integer, got {seed!r}")
    if _real(noise, "noise") < 0:
        raise UsageError(f"noise must be a non-negative fraction, got {noise!r}")
    if output not in OUTPUTS:
        raise UsageError(f"output must be one of {', '.join(OUTPUTS)}, got {output!r}")
    if _real(psd, "excitation PSD") <= 0:
        raise UsageError(f"excitation PSD must be positive, got {psd!r}")
    n = int(round(float(duration) * float(fs)))
    if n < 2:
        raise UsageError(f"duration {duration} s at {fs} Hz gives fewer than 2 samples")
    return n


def finish(name, fs, signal, truth_freq, truth_damping, extra, meta, sensors=None) -> Simulation:
    """Check a finished run (Nyquist, finite response) and package it."""
    f_max = float(np.max(truth_freq))
    if f_max >= fs / 2:
        raise UsageError(
            f"{name}: sampling rate {fs:g} Hz is below twice the highest natural frequency "
            f"({f_max:.3g} Hz)"
        )
    if not all(np.all(np.isfinite(x)) for x in (signal, *(sensors or {}).values())):
        raise UsageError(f"{name}: the simulated response diverged (non-finite samples)")
    return Simulation(name, float(fs), signal, truth_freq, truth_damping, extra, meta, dict(sensors or {}))


from . import chain, rig, wing  # noqa: E402  (the scenario modules use Simulation above)
from . import harmonic  # noqa: E402

#: Scenario name -> factory ``(fs=..., duration=..., seed=..., noise=..., **kw) -> Simulation``.
SCENARIOS: dict[str, Callable[..., Simulation]] = {
    "rig": rig.rig,
    "rig-ramp": rig.rig_ramp,
    "rig-step": rig.rig_step,
    "flutter": wing.flutter,
    "flutter-steps": wing.flutter_steps,
    "chain": chain.chain,
    "chain-harmonic": harmonic.chain_harmonic,
    "rig-jumps": rig.rig_jumps,
}


def simulate(name: str, *, fs=None, duration=None, seed=0, **kw) -> Simulation:
    """Run scenario ``name``; ``fs`` / ``duration`` of ``None`` take the scenario's defaults.

    Raises :class:`UsageError` for an unknown name or parameters the scenario does not take.
    """
    try:
        factory = SCENARIOS[name]
    except KeyError:
        raise UsageError(
            f"unknown scenario {name!r}; valid names: {', '.join(SCENARIOS)}"
        ) from None
    if fs is not None:
        kw["fs"] = fs
    if duration is not None:
        kw["duration"] = duration
    kw["seed"] = seed
    params = inspect.signature(factory).parameters
    unknown = sorted(set(kw) - set(params))
    if unknown:
        raise UsageError(
            f"scenario {name!r} takes no parameter {', '.join(unknown)}; "
            f"it takes: {', '.join(params)}"
        )
    return factory(**kw)


__all__ = ["OUTPUTS", "SCENARIOS", "Simulation", "simulate"]
