"""Tracker settings shared by the C binding and the numpy reference, checked before use."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .errors import UsageError

try:  # the constants come from the C headers, through the cffi build (never copied)
    from ._mgw_kernel import lib as _c
except ImportError as exc:  # pragma: no cover - only without the compiled kernel
    raise ImportError("the C kernel extension is not built; install the package with `pip install .`") from exc

ESTIMATORS = {"riv": _c.MGW_EST_RIV, "ls": _c.MGW_EST_LS}

#: Decimated samples per period allowed (the kernel's MGW_SPP_MIN / MGW_SPP_MAX).
SPP_MIN, SPP_MAX = _c.mgw_config_spp_min(), _c.mgw_config_spp_max()
#: Default minimum time between two retunes, in memories (MGW_RETUNE_INTERVAL_MEMORIES).
RETUNE_INTERVAL_MEMORIES = _c.mgw_config_retune_interval_memories()


def _plain(value) -> str:
    try:
        return format(float(value), "g")
    except (TypeError, ValueError):
        return repr(value)


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of one tracked mode (defaults are the kernel's ``mgw_mode_config_default``)."""

    fs: float
    f0: float
    cycles: float = 3.0
    memory: float = 20.0
    tolerance: float = 0.02
    min_retune: float | None = None  # None: RETUNE_INTERVAL_MEMORIES of the memory
    samples_per_period: float = 8.0
    estimator: str = "riv"
    adapt: bool = True
    rescan: bool = True  # a re-acquisition scans the raw input (where a tracker holds it)

    def __post_init__(self) -> None:  # noqa: C901 - one check per field
        def finite_positive(name: str, value: float) -> None:
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise UsageError(f"{name} must be a positive finite number, got {_plain(value)}")

        finite_positive("fs", self.fs)
        finite_positive("mode frequency", self.f0)
        if not self.f0 < self.fs / 2:
            raise UsageError(
                f"mode frequency {self.f0:g} Hz is not below the Nyquist frequency {self.fs / 2:g} Hz"
            )
        finite_positive("cycles", self.cycles)
        finite_positive("memory", self.memory)
        if not 0 < self.tolerance < 1:
            raise UsageError(f"tolerance must be in (0, 1), got {_plain(self.tolerance)}")
        if self.min_retune is not None and not (
                isinstance(self.min_retune, (int, float)) and math.isfinite(self.min_retune) and self.min_retune >= 0):
            raise UsageError(f"minimum retune interval must be >= 0 s, got {_plain(self.min_retune)}")
        if not SPP_MIN <= self.samples_per_period <= SPP_MAX:
            raise UsageError(
                f"samples per period must be in [{SPP_MIN:g}, {SPP_MAX:g}], got {_plain(self.samples_per_period)}"
            )
        if self.estimator not in ESTIMATORS:
            raise UsageError(f"unknown estimator {self.estimator!r}; choose one of {sorted(ESTIMATORS)}")
        if not self.fs / (self.samples_per_period * self.f0) < 2.0**32:  # as mgw_mode_init
            raise UsageError(
                f"mode frequency {self.f0:g} Hz is too low for fs {self.fs:g} Hz: the wavelet filter "
                "would not fit the kernel's MGW_MAX_TAPS"
            )
        if self.memory < self.decimation / self.fs:
            raise UsageError(
                f"mode frequency {self.f0:g} Hz is too low for memory {self.memory:g} s: one estimator step "
                f"(1/{self.samples_per_period:g} of its period) is {self.decimation / self.fs:g} s"
            )

    @property
    def decimation(self) -> int:
        """Decimation factor D (fixed for the life of the tracker)."""
        return max(1, int(math.floor(self.fs / (self.samples_per_period * self.f0) + 0.5)))

    @property
    def retune_interval(self) -> float:
        """Minimum time between two retunes, s: ``min_retune``, or by default
        RETUNE_INTERVAL_MEMORIES of the memory."""
        return RETUNE_INTERVAL_MEMORIES * self.memory if self.min_retune is None else float(self.min_retune)

    @property
    def forgetting(self) -> float:
        """Forgetting factor per estimator step, exp(-Td / memory)."""
        return math.exp(-(self.decimation / self.fs) / self.memory)

    def with_f0(self, f0: float) -> "TrackerConfig":
        return replace(self, f0=f0)


#: Names of the status bits (csrc/mgw_config.h MGW_ST_*, csrc/mgw_channel.h), lowest bit first.
STATUS_BITS = {
    "warmup": _c.MGW_ST_WARMUP,
    "no_excitation": _c.MGW_ST_NO_EXCITATION,
    "real_poles": _c.MGW_ST_REAL_POLES,
    "unstable": _c.MGW_ST_UNSTABLE,
    "retuning": _c.MGW_ST_RETUNING,
    "retuned": _c.MGW_ST_RETUNED,
    "clamped": _c.MGW_ST_CLAMPED,
    "bad_input": _c.MGW_ST_BAD_INPUT,
    "held": _c.MGW_ST_HELD,
    "cov_fallback": _c.MGW_ST_COV_FALLBACK,
    # Set by the gateway channel (csrc/mgw_channel.c), never by the kernel:
    "stale": _c.MGW_ST_STALE,  # no fresh filtered sample for stale_after (wall time)
    "bridged": _c.MGW_ST_BRIDGED,  # the filtered sample of this instant was lost: predicted, not measured
    "resync": _c.MGW_ST_RESYNC,  # the sample stream jumped (accelerator restarted, long loss): estimator reset
    "nonfinite": _c.MGW_ST_NONFINITE,  # a non-finite estimate field was replaced by 0
}
#: Any of these bits: the estimate is not a fresh, usable one (MGW_ST_INVALID_MASK).
INVALID_MASK = _c.MGW_ST_INVALID_MASK

#: INVALID_MASK plus the channel's own "no fresh data" bits (MGW_ST_NODE_INVALID_MASK).
NODE_INVALID_MASK = _c.MGW_ST_NODE_INVALID_MASK


def describe_status(status: int) -> str:
    """'warmup|held' style text of a status word ('ok' when no bit is set)."""
    names = [name for name, bit in STATUS_BITS.items() if status & bit]
    return "|".join(names) if names else "ok"


def why_no_valid_estimate(statuses) -> str:
    """Why a mode whose estimates have these status words has none valid, in words."""
    statuses = [int(v) for v in statuses]
    if not statuses:
        return "no estimate at all: the signal is shorter than one decimated instant"
    seen = 0
    for v in statuses:
        seen |= v
    last = statuses[-1]
    reasons = []
    if last & STATUS_BITS["warmup"]:
        reasons.append("warm-up not finished: the signal is shorter than the estimator needs at this memory")
    if seen & STATUS_BITS["no_excitation"]:
        reasons.append("no excitation: the filtered signal has no energy")
    if seen & STATUS_BITS["real_poles"]:
        reasons.append("no oscillating mode in the filter's band (real poles)")
    if seen & STATUS_BITS["bad_input"]:
        reasons.append("bad input samples")
    return "; ".join(reasons) or f"every estimate flagged {describe_status(last)}"
