"""Flutter margin of a mode pair (Zimmerman & Weissenburger), computed by the C kernel
(csrc/mgw_flutter.c; the formula and its conditions are in csrc/mgw_flutter.h).

:func:`margin` takes two modes' estimates (frequency in Hz, damping ratio, and the covariance
of the two) and returns the margin F in (rad/s)^4 with its one-sigma uncertainty, or None when
F is not defined (the pair's summed decay rate is not positive: the pair is unstable).
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import UsageError

try:
    from ._mgw_kernel import ffi, lib
except ImportError:  # pragma: no cover - only without the compiled kernel
    ffi = lib = None


@dataclass(frozen=True)
class ModeEstimate:
    """One mode of the pair: f (Hz), zeta, and the covariance of (f, zeta)."""

    freq_hz: float
    damping: float
    freq_sigma_hz: float = 0.0
    damping_sigma: float = 0.0
    cov_fz: float = 0.0  # Hz; 0 when the estimator does not give it


@dataclass(frozen=True)
class Margin:
    value: float  # F, (rad/s)^4
    sigma: float  # one standard deviation


def _fill(c, m: ModeEstimate) -> None:
    c.freq_hz, c.damping, c.cov_fz = m.freq_hz, m.damping, m.cov_fz
    c.var_f, c.var_z = m.freq_sigma_hz ** 2, m.damping_sigma ** 2


def margin(a: ModeEstimate, b: ModeEstimate) -> Margin | None:
    """F of the pair and its sigma; None where F is not defined (beta1 + beta2 <= 0).

    Raises UsageError for an input the margin has no meaning for (f not positive and finite,
    |zeta| >= 1, a negative or non-finite variance)."""
    if lib is None:  # pragma: no cover
        raise RuntimeError("the C kernel is not built")
    ca, cb = ffi.new("mgw_flutter_mode *"), ffi.new("mgw_flutter_mode *")
    _fill(ca, a)
    _fill(cb, b)
    value, sigma = ffi.new("mgw_real *"), ffi.new("mgw_real *")
    rc = lib.mgw_flutter_margin(ca, cb, value, sigma)
    if rc == lib.MGW_FLUTTER_UNDEFINED:
        return None
    if rc != lib.MGW_FLUTTER_OK:
        raise UsageError(f"no flutter margin for modes {a} and {b}: f must be positive and finite, "
                         f"|damping| < 1, sigmas finite")
    return Margin(float(value[0]), float(sigma[0]))
