"""Several modes tracked at once over one signal: one independent tracker per mode."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np

from .config import ESTIMATORS, TrackerConfig
from .errors import UsageError
from .estimates import ESTIMATE_DTYPE
from .reference import ReferenceTracker, history_needed, ma_order, wavelet_half_length

ENGINES = ("c", "numpy")


def make_tracker(config: TrackerConfig, engine: str = "c"):
    """A tracker for one mode: the C kernel (``c``) or the numpy reference (``numpy``)."""
    if engine == "c":
        from .kernel import Tracker

        return Tracker(config)
    if engine == "numpy":
        return ReferenceTracker(config)
    raise UsageError(f"unknown engine {engine!r}; choose one of {', '.join(ENGINES)}")


def min_samples(config: TrackerConfig) -> int:
    """Fewest input samples that yield one estimate from a full filter window and history."""
    d = config.decimation
    n = 2 * wavelet_half_length(config.fs, config.f0, config.cycles) + 1
    q = ma_order(config.fs, config.f0, config.cycles, d)
    return n + d * (history_needed(ESTIMATORS[config.estimator], q) + 1)


@dataclass
class ModeResult:
    """Estimates of one mode (ESTIMATE_DTYPE rows) and what the tracker did."""

    config: TrackerConfig
    estimates: np.ndarray
    retunes: int


def track(
    signal: np.ndarray,
    configs: Iterable[TrackerConfig],
    engine: str = "c",
    chunk: int = 1 << 16,
    progress: Callable[[int, int], None] | None = None,
) -> list[ModeResult]:
    """Run one tracker per configuration over ``signal`` in chunks; estimates per mode."""
    configs = list(configs)
    trackers = [make_tracker(c, engine) for c in configs]
    parts: list[list[np.ndarray]] = [[] for _ in trackers]
    n = len(signal)
    for start in range(0, n, chunk):
        block = signal[start : start + chunk]
        for t, out in zip(trackers, parts):
            out.append(t.process(block))
        if progress is not None:
            progress(min(start + chunk, n), n)
    return [
        ModeResult(c, np.concatenate(p) if p else np.zeros(0, dtype=ESTIMATE_DTYPE), t.retunes)
        for c, t, p in zip(configs, trackers, parts)
    ]


@dataclass
class TrackedInput:
    """``track``'s work on one input: rows of every channel (time order, then channel, then
    mode), per channel its modes' results, and the samples per channel. ``channels`` and
    ``channel`` (each row's index into them) only when more than one channel is tracked."""

    rows: np.ndarray
    results: list  # per channel: list[ModeResult]
    samples: int
    channels: list[str] | None = None
    channel: np.ndarray | None = None


def track_input(path: str, configs: list[TrackerConfig], engine: str = "c",
                progress: Callable[[int, int], None] | None = None,
                channels: list[str] | None = None) -> TrackedInput:
    """``modal-gateway track``'s work on one input (CSV, .npy, - for stdin): one signal, or
    each of ``channels`` of a multi-column one tracked independently with the same modes.
    UsageError for an input too short."""
    from .results import merge, rows_from_estimates
    from .signal_io import read_signal, read_signals

    fs = configs[0].fs
    signals = [(None, read_signal(path))] if not channels else read_signals(path, channels)
    need = max(min_samples(c) for c in configs)
    per_channel, parts, index = [], [], []
    for k, (name, signal) in enumerate(signals):
        if signal.size < need:
            what = "" if name is None else f" in channel {name}"
            raise UsageError(f"signal too short{what}: {signal.size} samples, need at least {need} for these "
                             f"modes at fs={fs:g} Hz")
        results = track(signal, configs, engine=engine, progress=progress)
        rows = merge([rows_from_estimates(r.estimates, m, fs) for m, r in enumerate(results)])
        per_channel.append(results)
        parts.append(rows)
        index.append(np.full(len(rows), k, dtype=np.int64))
    samples = int(signals[0][1].size)
    if len(signals) == 1:  # one channel: today's rows, no channel column
        return TrackedInput(parts[0], per_channel, samples)
    rows, chan = np.concatenate(parts), np.concatenate(index)
    order = np.lexsort((rows["mode"], chan, rows["time_s"]))
    return TrackedInput(rows[order], per_channel, samples, [n for n, _ in signals], chan[order])
