"""Several modes tracked at once over one signal: one independent tracker per mode."""

from __future__ import annotations

import math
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


def pair_min_samples(config) -> int:
    """Fewest input samples that yield one fitted estimate of a pair (gateway.pair.PairConfig):
    its instruments reach lag + instruments decimated samples back."""
    return config.decimation * (config.lag + config.instruments + 2)


def track(
    signal: np.ndarray,
    configs: Iterable[TrackerConfig],
    engine: str = "c",
    chunk: int = 1 << 16,
    progress: Callable[[int, int], None] | None = None,
    pairs: Iterable = (),
) -> list[ModeResult]:
    """Run one tracker per configuration over ``signal`` in chunks; estimates per mode.

    ``pairs`` (gateway.pair.PairConfig) are tracked first, two modes each (lower frequency
    first), so that their modes come before the ``configs``' ones."""
    configs, pairs = list(configs), list(pairs)
    if pairs and engine != "c":
        raise UsageError("--pair runs on the C kernel only (the numpy reference has no pair estimator)")
    from .pair import PairTracker

    units = [(c, PairTracker(c)) for c in pairs] + [(c, make_tracker(c, engine)) for c in configs]
    widths = [2 if k < len(pairs) else 1 for k in range(len(units))]
    parts: list[list[np.ndarray]] = [[] for _ in range(sum(widths))]
    n = len(signal)
    for start in range(0, n, chunk):
        block = signal[start : start + chunk]
        slot = 0
        for (_, t), w in zip(units, widths):
            got = t.process(block)
            for e in (got if w == 2 else [got]):
                parts[slot].append(e)
                slot += 1
        if progress is not None:
            progress(min(start + chunk, n), n)
    out, slot = [], 0
    for (c, t), w in zip(units, widths):
        for _ in range(w):
            p = parts[slot]
            out.append(ModeResult(c, np.concatenate(p) if p else np.zeros(0, dtype=ESTIMATE_DTYPE),
                                  getattr(t, "retunes", 0)))
            slot += 1
    return out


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
    configs: list | None = None  # the modes' configurations (found ones with --mode auto)
    pairs: list | None = None  # the pair estimators' configurations (found ones with --pair auto)


def pair_lines(pair, modes, first: int, found=None) -> list[str]:
    """An acquisition report's lines on the pair estimator's pair (a gateway.pair.PairConfig):
    ``found``, the indices of the two ``modes`` (an acquisition's or a scan's) it was chosen
    from (the two strongest), or None for a pair given; numbered ``first`` and ``first + 1``
    among the tracked modes; and a warning per other mode below the pair's subsampled Nyquist
    frequency, which the pair's AR(4) fit folds in."""
    lo, hi = pair.f_lo, pair.f_hi
    where = f"as modes {first} and {first + 1}"
    if found is not None:
        lines = [f"  pair: modes {found[0]} and {found[1]} ({lo:.4f} Hz, {hi:.4f} Hz), the two strongest, tracked "
                 f"together (the pair estimator), {where}"]
    else:
        lines = [f"  pair: {lo:.4f} Hz and {hi:.4f} Hz (given), tracked together (the pair estimator), {where}"]
    nyquist = pair.fs / (2.0 * pair.decimation)
    for k, m in enumerate(modes):
        own = k in found if found is not None else min(abs(m.freq_hz / lo - 1), abs(m.freq_hz / hi - 1)) < 0.05
        if not own and m.freq_hz < nyquist:
            lines.append(f"  warning: mode {k} ({m.freq_hz:.4f} Hz) lies below the pair's subsampled Nyquist "
                         f"frequency ({nyquist:.4g} Hz), so the pair's AR(4) fit folds it in: narrow --band "
                         f"to the pair's two modes, or choose them with --pair F_LO,F_HI")
    return lines


@dataclass(frozen=True)
class ModeFinder:
    """``--mode auto`` as a value (it pickles, so batch's worker processes can take it): the
    modes found in the first ``seconds`` of a signal (gateway.acquire), each tracked with the
    settings of ``template`` at its own frequency and, with ``separate``, with the cycles that
    keep the other lines found out of its filter (gateway.separation; the template's cycles
    are then the least). With ``pair_memory`` (``--pair auto``) the two strongest modes found
    are the pair estimator's (gateway.pair.PairConfig, that memory), and the wavelet trackers
    take the others, or none without ``track_others`` (``--pair auto`` without ``--mode auto``)."""

    template: TrackerConfig
    seconds: float = 120.0
    n_modes: int | None = None
    band: tuple | None = None
    separate: bool = True
    pair_memory: float | None = None
    track_others: bool = True

    @property
    def samples(self) -> int:
        """How many samples the acquisition wants (fewer at the end of a short record)."""
        return int(math.ceil(self.seconds * self.template.fs))

    def find(self, signal: np.ndarray) -> tuple[list[TrackerConfig], list, list[str]]:
        """(a configuration per mode the wavelet trackers take, the pair's configuration in a
        list (empty without ``pair_memory``), the report's lines); UsageError when no mode is
        found, or fewer than the pair's two."""
        from .acquire import acquire

        fs = self.template.fs
        found = acquire(signal, fs, n_modes=self.n_modes, band=self.band, seconds=min(self.seconds, signal.size / fs))
        lines = found.lines()
        what = "--mode auto" if self.pair_memory is None else "--pair auto"
        if not found.modes:
            raise UsageError(f"{what} found no mode: " + "; ".join(x.strip() for x in lines))
        if self.pair_memory is None:
            configs, more = self.configs(found)
            return configs, [], lines + more
        from .pair import PairConfig

        if len(found.modes) < 2:
            raise UsageError("--pair auto needs two modes, the acquisition found one: "
                             + "; ".join(x.strip() for x in lines))
        strongest = sorted(range(len(found.modes)), key=lambda k: -found.modes[k].power)[:2]
        lo, hi = sorted(found.modes[k].freq_hz for k in strongest)
        pair = PairConfig(fs=fs, f_lo=lo, f_hi=hi, memory_s=self.pair_memory)
        more = pair_lines(pair, found.modes, 0, sorted(strongest))
        configs = []
        if self.track_others and len(found.modes) > 2:
            every, sep = self.configs(found)  # the pair's lines still count as neighbours
            configs = [c for k, c in enumerate(every) if k not in strongest]
            more += sep
        return configs, [pair], lines + more

    def configs(self, found) -> tuple[list[TrackerConfig], list[str]]:
        """The modes of ``found`` (a gateway.acquire.AcquisitionReport, from the raw samples or
        from an accelerator's scan) as configurations, and the report's line on their cycles."""
        if not self.separate:
            return [self.template.with_f0(f) for f in found.frequencies], []
        from .separation import LEAK, LINE_LEAK, separating_configs

        configs = separating_configs(self.template, found)
        return configs, ["  tracked with " + ", ".join(f"{c.cycles:.1f}" for c in configs)
                         + f" cycles (each mode's filter keeps the other modes below {100 * LEAK:g} % of its power, "
                         f"harmonic lines below {100 * LINE_LEAK:g} %)"]

    def __call__(self, signal: np.ndarray):
        """The wavelet trackers' configurations; with ``pair_memory``, (them, [the pair's])."""
        configs, pairs, _ = self.find(signal)
        return (configs, pairs) if self.pair_memory is not None else configs


def track_input(path: str, configs, engine: str = "c",
                progress: Callable[[int, int], None] | None = None,
                channels: list[str] | None = None, pairs: list | None = None) -> TrackedInput:
    """``modal-gateway track``'s work on one input (CSV, .npy, - for stdin): one signal, or
    each of ``channels`` of a multi-column one tracked independently with the same modes.
    ``configs``: the modes' configurations, or a function of the (first) signal that returns
    them (``--mode auto``). UsageError for an input too short."""
    from .results import merge, rows_from_estimates
    from .signal_io import read_signal, read_signals

    pairs = list(pairs or ())
    signals = [(None, read_signal(path))] if not channels else read_signals(path, channels)
    if callable(configs):  # modes found in the (first) signal itself: --mode auto, --pair auto
        configs = configs(signals[0][1])
        if isinstance(configs, tuple):  # --pair auto: the pair found too
            configs, found_pairs = configs
            pairs += found_pairs
    fs = (configs or pairs)[0].fs
    need = max([min_samples(c) for c in configs] + [pair_min_samples(c) for c in pairs])
    per_channel, parts, index = [], [], []
    for k, (name, signal) in enumerate(signals):
        if signal.size < need:
            what = "" if name is None else f" in channel {name}"
            raise UsageError(f"signal too short{what}: {signal.size} samples, need at least {need} for these "
                             f"modes at fs={fs:g} Hz")
        results = track(signal, configs, engine=engine, progress=progress, pairs=pairs)
        rows = merge([rows_from_estimates(r.estimates, m, fs) for m, r in enumerate(results)])
        per_channel.append(results)
        parts.append(rows)
        index.append(np.full(len(rows), k, dtype=np.int64))
    samples = int(signals[0][1].size)
    if len(signals) == 1:  # one channel: today's rows, no channel column
        return TrackedInput(parts[0], per_channel, samples, configs=configs, pairs=pairs)
    rows, chan = np.concatenate(parts), np.concatenate(index)
    order = np.lexsort((rows["mode"], chan, rows["time_s"]))
    return TrackedInput(rows[order], per_channel, samples, [n for n, _ in signals], chan[order], configs, pairs)
