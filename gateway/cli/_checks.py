"""Range checks of numeric options, one line each, naming the option as the user typed it."""

from __future__ import annotations

import math
import os

from ..errors import UsageError


def plain(value) -> str:
    """A number as the user would write it (no ``np.float64(...)``)."""
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return str(value)
    try:
        return format(float(value), "g")
    except (TypeError, ValueError):
        return str(value)


def positive(value, option: str) -> None:
    """``value`` (if given) is a finite number > 0."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise UsageError(f"{option} must be a positive finite number, got {plain(value)}")


def nonnegative(value, option: str) -> None:
    """``value`` (if given) is a finite number >= 0."""
    if value is not None and not (math.isfinite(value) and value >= 0):
        raise UsageError(f"{option} must be a finite number >= 0, got {plain(value)}")


def at_least(value, option: str, low: int) -> None:
    """An integer option (if given) is at least ``low``."""
    if value is not None and value < low:
        raise UsageError(f"{option} must be at least {low}, got {plain(value)}")


def memory_bytes() -> int:
    """Physical memory of this machine (bytes)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        return 8 * 2**30


def fits_in_memory(samples: float, bytes_per_sample: float, what: str) -> None:
    """Refuse a size whose arrays would not fit in half of this machine's memory."""
    need = samples * bytes_per_sample
    have = memory_bytes() // 2
    if not need <= have:
        raise UsageError(f"{what}: {plain(float(samples))} samples need about {need / 2**30:.3g} GiB, "
                         f"more than half of this machine's {2 * have / 2**30:.3g} GiB")


def mode_pair(text: str, option: str) -> tuple[int, int]:
    """Two different non-negative mode indices written ``I,J``."""
    try:
        a, b = (int(w) for w in text.split(","))
    except ValueError:
        raise UsageError(f"{option} {text}: give two mode indices, e.g. 0,1") from None
    if a == b or a < 0 or b < 0:
        raise UsageError(f"{option} {text}: two different non-negative mode indices")
    return a, b
