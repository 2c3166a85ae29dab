"""Emulation of the FPGA wavelet accelerator: one complex-Morlet band-pass filter per mode.

This is an implementation of the filter bank independent of ``gateway.kernel`` and
``gateway.reference`` (the HIL tests cross-check the two), written from the definitions:

* *Taps.* The real part of PyWavelets' complex Morlet ``cmorB-1.0``,
  psi(u) = exp(-u^2 / B) exp(2 pi i u) / sqrt(pi B), with B = 2 (cycles / 2 pi)^2, sampled
  at u = k / s, s = fs / fw, k = -K..K, K = ceil(3 cycles fs / (2 pi fw)) (three envelope
  standard deviations), and scaled to unit gain at fw.
* *Decimation.* The filter of a mode is evaluated only at its decimated instants, the
  D-th, 2D-th, ... input sample (input index D-1, 2D-1, ...), on the newest 2K+1 inputs
  (zeros before the first one). D = max(1, floor(fs / (samples_per_period f0) + 0.5)) is
  fixed per mode by its start-up frequency f0: the one given at construction, or the one of
  the gateway's start-up TuneRequest (the gateway derives its D by the same rule from its
  f0, so both sides need the same ``samples_per_period``).
* *Start-up configuration.* Built with ``modes=None`` the accelerator has no filter yet: the
  gateway configures it (docs/protocol.md, "Start-up configuration"). Every TuneRequest with
  RequestId 0 sets a mode's start-up filter (TuneId 0) at the request's FreqHz and Cycles,
  read as the exact decimal values of the wire (raw / 10^4 Hz, raw / 10^3 cycles, so that
  ``--mode 10`` on the gateway builds the same filter as ``Accelerator(fs, [10.0])``), and is
  answered with a TuneAck whose EffectiveIndex is the mode's first decimated instant D - 1.
  Streaming begins once modes 0 .. n-1 are configured and the gateway's Heartbeat_GATEWAY
  has been received after the last of those requests. An accelerator that already has its
  filters answers a RequestId-0 request that matches a mode's active filter on the wire's
  grid with APPLIED and changes nothing; any other RequestId-0 request is an ordinary retune.
* *Retune.* A tune request, taken between two input blocks, starts a new filter at the
  mode's next decimated instant (the TuneAck's EffectiveIndex). For exactly
  N = history_needed(estimator, q_new) instants both filters run: the old one is sent with
  Pending=0 and its TuneId, the new one with Pending=1 and TuneId = RequestId % 8. Then the
  new filter alone remains, sent with Pending=0. q_new is the residual MA order of the AR(2)
  model on the new filter, ceil((2K+1 + 2D - 1) / D); the RIV estimator needs q + 3 outputs
  of the new filter, LS needs 2.
* *Re-acquisition scan* (RescanRequest, docs/protocol.md): the accelerator holds the raw
  input, so a gateway whose mode has left its filter's band asks it where the mode went. Over
  the last ``max_taps`` raw samples up to the mode's newest decimated instant, filters centred
  every 2 % from 3 % short of the request's frequency to 45 % beyond it (away from the
  active centre), within the gateway's retune range (:func:`retune_range`), each the power of
  its outputs at the newest Instants instants (fewer where the longest filter would reach
  past the samples held); the peak, a parabola through the log powers around it, then a
  least-squares AR(2) fit of the outputs of a filter there (kept within 10 %). Where the
  filter at the active centre sees more power than the peak the answer is Kept and nothing
  changes; otherwise the filter moves (RescanResult Moved) to the frequency on the wire's
  grid, at once: its outputs at the N instants up to the newest are sent as its history
  (FilteredSample, Pending=1, the new TuneId) and it is the active filter from the next
  instant on; where those N outputs do not fit in the samples held, it runs beside the old
  one as after a TuneRequest (History 0).

:class:`Accelerator` is the pure signal processing (no I/O). :class:`AcceleratorNode` puts
it on a CAN bus: raw samples in (from an iterable of blocks, or RawSample frames of the
DAQ), FilteredSample frames, TuneAck and Heartbeat_ACCEL out, TuneRequest in.

Flow control (``max_ahead``): the gateway answers every decimated instant of every mode
with one ModalResultA/B pair. With ``max_ahead=W`` the node counts, per mode, the decimated
instants it has sent and the ModalResultA frames it has received (plus the frames E2E
reports lost), and after each input block waits until no mode is more than W instants ahead
of the gateway. After ``ahead_timeout`` seconds without enough progress it counts a stall,
takes the missing results as lost and carries on, so a gateway that never answers slows the
node down but cannot hang it. The default (``None``) sends as fast as the bus takes.

``modal-gateway emulate`` runs it stand-alone, on a bus or behind an emulated SLCAN adapter.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import NamedTuple, Optional

import can
import numpy as np

from gateway.errors import UsageError
from gateway.protocol import AckStatus, Decoder, Encoder, RescanOutcome, node_ids
from gateway.protocol.codec import load_database

SUPPORT_SIGMAS = 3.0  # taps cover +-3 standard deviations of the Morlet envelope
ESTIMATORS = ("riv", "ls")
MAX_MODES = 16  # FilteredSample_M00 .. M15
FD_OUTPUTS_PER_FRAME = 13  # Sample00 .. Sample12 of FilteredSampleFD
STARTUP_REQUEST_ID = 0  # RequestId of the gateway's start-up TuneRequests (retunes use 1 .. 255)


def _wire_steps(signal: str) -> int:
    """Steps per unit of TuneRequest's scaled ``signal`` (the DBC's factor: 1e-4 -> 10000)."""
    scale = load_database().get_message_by_name("TuneRequest").get_signal_by_name(signal).scale
    return round(1.0 / scale)


FREQ_STEPS, CYCLES_STEPS = _wire_steps("FreqHz"), _wire_steps("Cycles")


def wire_value(value: float, steps: int) -> float:
    """The decimal value a scaled TuneRequest signal stands for: raw / steps, exactly rounded
    (cantools decodes raw x factor, which can be one ulp off: 123456 x 1e-4 = 12.345600000000001)."""
    return round(value * steps) / steps


def same_on_wire(a: float, b: float, steps: int) -> bool:
    """True when ``a`` and ``b`` encode to the same raw value of a signal with ``steps`` per unit."""
    return round(a * steps) == round(b * steps)


# ----------------------------------------------------------------------------- filter design
def morlet_bandwidth(cycles: float) -> float:
    """B of PyWavelets' ``cmorB-1.0`` whose envelope std is ``cycles`` / (2 pi fw) seconds.

    The envelope exp(-u^2 / B) is a Gaussian of standard deviation sqrt(B / 2) in u = t fw.
    """
    return 2.0 * (cycles / (2.0 * math.pi)) ** 2


def morlet_half_length(fs: float, fw: float, cycles: float) -> int:
    """K: the taps cover k = -K..K, three envelope standard deviations (in samples)."""
    sigma_samples = cycles * fs / (2.0 * math.pi * fw)
    return max(1, math.ceil(SUPPORT_SIGMAS * sigma_samples))


def morlet_taps(fs: float, fw: float, cycles: float) -> np.ndarray:
    """Real part of cmorB-1.0 at u = k fw / fs, k = -K..K, scaled to unit gain at fw."""
    half = morlet_half_length(fs, fw, cycles)
    b = morlet_bandwidth(cycles)
    u = np.arange(-half, half + 1) * (fw / fs)
    taps = np.exp(-u * u / b) * np.cos(2.0 * np.pi * u) / math.sqrt(math.pi * b)
    gain = abs(np.sum(taps * np.exp(-2j * np.pi * u)))  # frequency response at fw
    return taps / gain


def decimation_factor(fs: float, f0: float, samples_per_period: float) -> int:
    """D: about ``samples_per_period`` decimated samples per period of ``f0``."""
    return max(1, math.floor(fs / (samples_per_period * f0) + 0.5))


def ma_order(n_taps: int, decimation: int) -> int:
    """Residual MA order, in decimated samples, of the AR(2) model on a filter of n taps.

    The filtered response of a sampled mode under white noise is ARMA(2, n + 1) at fs;
    decimating by D raises the MA part by 2 (D - 1) input samples: n + 2 D - 1 samples in
    all, rounded up to whole decimated samples.
    """
    return -(-(n_taps + 2 * decimation - 1) // decimation)


#: The gateway's retune range (csrc/mgw_mode.c, docs/protocol.md): decimated samples per
#: period at its top and bottom, and the longest history its estimator may need (MGW_MAX_HIST).
SPP_MIN, SPP_MAX = 2.5, 32.0
MAX_HISTORY = 256
#: The re-acquisition scan (csrc/mgw_config.h, MGW_RESCAN_*): bin step, start short of the
#: guide, span beyond it, refinement's reach, most bins; the LS fit's singularity threshold.
RESCAN_STEP, RESCAN_BACK, RESCAN_SPAN, RESCAN_REFINE, RESCAN_MAX_BINS = 0.02, 0.97, 1.45, 0.1, 32
SINGULAR_EPS = 1e-10
HUGE = 1e60  # an output beyond this is no history (the gateway's MGW_HUGE)


def retune_range(fs: float, decimation: int, f0: float, cycles: float, max_taps: int,
                 max_history: int = MAX_HISTORY) -> tuple[float, float]:
    """(lowest, highest) centre the gateway retunes a mode started at ``f0`` to: from
    SPP_MAX decimated samples per period (raised until the filter and its history fit) to
    SPP_MIN, at most 0.49 fs, and never excluding f0."""
    fd = fs / decimation
    hi = fd / SPP_MIN
    if not hi < 0.49 * fs:
        hi = 0.49 * fs
    hi = max(hi, f0)

    def fits(f):
        n_taps = 2 * morlet_half_length(fs, f, cycles) + 1
        return n_taps <= max_taps and ma_order(n_taps, decimation) + 3 <= max_history

    lo = min(fd / SPP_MAX, f0)
    while not fits(lo) and lo < f0:
        lo *= 1.01
    return min(lo, f0), hi


def parallel_instants(estimator: str, q: int) -> int:
    """N: outputs of a new filter the estimator needs before it can switch to it.

    RIV's instruments reach back q + 2 samples, so it needs q + 3; LS needs 2.
    """
    return q + 3 if estimator == "riv" else 2


# ----------------------------------------------------------------------------- accelerator
class FilterOutput(NamedTuple):
    """One decimated output of one filter; ``index`` is the newest input sample it used."""

    mode: int
    index: int
    value: float
    tune_id: int
    pending: bool


class TuneRejected(Exception):
    """A tune request the accelerator refuses; ``status`` is the TuneAck's AckStatus."""

    def __init__(self, status: AckStatus, reason: str):
        super().__init__(reason)
        self.status = status


@dataclass(frozen=True)
class MorletFilter:
    """One installed filter: its design and its generation (TuneId)."""

    freq_hz: float
    cycles: float
    tune_id: int
    taps: np.ndarray

    @classmethod
    def design(cls, fs: float, freq_hz: float, cycles: float, tune_id: int) -> "MorletFilter":
        return cls(freq_hz, cycles, tune_id % 8, morlet_taps(fs, freq_hz, cycles))

    def output(self, stream: np.ndarray, end: int) -> float:
        """Taps against stream[end - len(taps) + 1 .. end], oldest sample first."""
        n = len(self.taps)
        return float(np.dot(self.taps, stream[end - n + 1 : end + 1]))


class RescanAnswer(NamedTuple):
    """What a re-acquisition scan did (:meth:`Accelerator.rescan`)."""

    outcome: RescanOutcome
    freq_hz: float  # the new centre (MOVED), else the unchanged one
    history: list  # FilterOutput of the new filter before its first active one (may be empty)
    effective: int  # first decimated instant of the new filter (MOVED)


class ModeChannel:
    """The filters of one mode: the active one and, during a transition, the pending one."""

    def __init__(self, active: MorletFilter, decimation: int):
        self.decimation = decimation
        self.start_freq = active.freq_hz  # the start-up filter's (the gateway's f0)
        self.active = active
        self.pending: Optional[MorletFilter] = None
        self.remaining = 0  # decimated instants the pending filter still runs in parallel

    def next_instant(self, index: int) -> int:
        """First decimated instant t >= ``index``: the instants are t = k D - 1, k >= 1."""
        d = self.decimation
        return -(-(index + 1) // d) * d - 1

    def start(self, new: MorletFilter, instants: int) -> None:
        """Run ``new`` in parallel for ``instants`` decimated instants, then alone."""
        self.pending, self.remaining = new, instants

    def outputs(self, mode: int, stream: np.ndarray, first: int, count: int) -> list[FilterOutput]:
        """Outputs at the decimated instants among inputs first .. first + count - 1.

        ``stream`` ends with those inputs; stream[-count] is input ``first``.
        """
        base = len(stream) - count - first  # stream position of input index 0
        events = []
        for t in range(self.next_instant(first), first + count, self.decimation):
            events.append(FilterOutput(mode, t, self.active.output(stream, base + t),
                                       self.active.tune_id, False))
            if self.pending is not None:
                events.append(FilterOutput(mode, t, self.pending.output(stream, base + t),
                                           self.pending.tune_id, True))
                self.remaining -= 1
                if self.remaining == 0:
                    self.active, self.pending = self.pending, None
        return events


class Accelerator:
    """The wavelet filter bank: raw samples in, decimated filter outputs of every mode out.

    ``modes`` are the start-up centre frequencies (Hz), which also fix each mode's
    decimation; None leaves the accelerator unconfigured until :meth:`configure` and
    :meth:`start` (the gateway's start-up TuneRequests, see the module doc). ``estimator``
    ("riv" or "ls") is the gateway's, and sets how long a new filter runs in parallel with
    the old one. ``max_taps`` is the tap memory per filter.
    """

    def __init__(self, fs: float, modes: Optional[Sequence[float]], cycles: float = 3.0,
                 samples_per_period: float = 8.0, estimator: str = "riv", max_taps: int = 4096):
        if not (math.isfinite(fs) and fs > 0):
            raise UsageError(f"sampling rate must be positive and finite, got {fs!r}")
        if modes is not None and not 1 <= len(modes) <= MAX_MODES:
            raise UsageError(f"1 to {MAX_MODES} modes are supported, got {len(modes)}")
        if not (math.isfinite(samples_per_period) and samples_per_period > 0):
            raise UsageError(f"samples per period must be positive, got {samples_per_period!r}")
        if estimator not in ESTIMATORS:
            raise UsageError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
        self.fs = float(fs)
        self.estimator = estimator
        self.max_taps = max_taps
        self.samples_per_period = float(samples_per_period)
        self.channels: list[ModeChannel] = []
        self._staged: dict[int, tuple[float, float]] = {}  # mode -> (f0, cycles) before start()
        for mode, f0 in enumerate(modes or ()):
            problem = self._design_problem(f0, cycles)
            if problem:
                raise UsageError(f"mode {mode}: {problem}")
            self.channels.append(self._channel(f0, cycles))
        # the newest inputs, zeros before the first: a filter's span, and a re-acquisition
        # scan's max_taps up to a mode's newest instant (at most a filter's span before it)
        self._history = np.zeros(2 * max_taps)
        #: Number of input samples pushed so far (= index of the next one).
        self.index = 0

    def _channel(self, f0: float, cycles: float) -> ModeChannel:
        return ModeChannel(MorletFilter.design(self.fs, f0, cycles, 0),
                           decimation_factor(self.fs, f0, self.samples_per_period))

    # -- start-up configuration (modes=None)
    @property
    def configured(self) -> bool:
        """True once the accelerator has its modes (given at construction, or :meth:`start`)."""
        return bool(self.channels)

    def configure(self, mode: int, freq_hz: float, cycles: float) -> int:
        """Before :meth:`start`: set the start-up filter (TuneId 0) of ``mode``; a mode set
        again is replaced. Returns the mode's first decimated instant, D - 1 (the TuneAck's
        EffectiveIndex). Raises :class:`TuneRejected` (REJECTED_OUT_OF_RANGE) for a mode
        beyond FilteredSample_M15 or an impossible filter."""
        if self.configured:
            raise RuntimeError("the accelerator is configured already: retune with tune()")
        if not 0 <= mode < MAX_MODES:
            raise TuneRejected(AckStatus.REJECTED_OUT_OF_RANGE, f"no mode {mode} (at most {MAX_MODES})")
        problem = self._design_problem(freq_hz, cycles)
        if problem:
            raise TuneRejected(AckStatus.REJECTED_OUT_OF_RANGE, problem)
        self._staged[mode] = (freq_hz, cycles)
        return decimation_factor(self.fs, freq_hz, self.samples_per_period) - 1

    def staged_modes(self) -> int:
        """n when modes 0 .. n-1 (and no other) are configured, else 0."""
        n = len(self._staged)
        return n if set(self._staged) == set(range(n)) else 0

    def start(self) -> None:
        """Install the configured modes' filters; the accelerator then takes samples."""
        n = self.staged_modes()
        if self.configured or n == 0:
            raise RuntimeError(f"cannot start: configured modes {sorted(self._staged)} are not 0 .. n-1")
        self.channels = [self._channel(*self._staged[mode]) for mode in range(n)]

    def decimation(self, mode: int) -> int:
        """Decimation factor D of ``mode``."""
        return self.channels[mode].decimation

    def filter(self, mode: int, pending: bool = False) -> Optional[MorletFilter]:
        """The active (or pending) filter of ``mode``."""
        channel = self.channels[mode]
        return channel.pending if pending else channel.active

    def next_instant(self, mode: int) -> int:
        """Input index of the next decimated instant of ``mode``."""
        return self.channels[mode].next_instant(self.index)

    def parallel_instants(self, mode: int, freq_hz: float, cycles: float) -> int:
        """N for a retune of ``mode`` to (``freq_hz``, ``cycles``)."""
        n_taps = 2 * morlet_half_length(self.fs, freq_hz, cycles) + 1
        return parallel_instants(self.estimator, ma_order(n_taps, self.decimation(mode)))

    def tune(self, mode: int, freq_hz: float, cycles: float, request_id: int) -> int:
        """Retune ``mode`` from its next decimated instant on; returns that input index.

        Call it between two :meth:`push` calls. The new filter (TuneId ``request_id`` % 8)
        runs in parallel with the old one for :meth:`parallel_instants` instants. Raises
        :class:`TuneRejected` for an unknown mode or an impossible filter
        (REJECTED_OUT_OF_RANGE) and while a transition is in progress (REJECTED_BUSY).
        """
        if not 0 <= mode < len(self.channels):
            raise TuneRejected(AckStatus.REJECTED_OUT_OF_RANGE, f"no mode {mode}")
        problem = self._design_problem(freq_hz, cycles)
        if problem:
            raise TuneRejected(AckStatus.REJECTED_OUT_OF_RANGE, problem)
        channel = self.channels[mode]
        if channel.pending is not None:
            raise TuneRejected(AckStatus.REJECTED_BUSY, f"mode {mode} is still in transition")
        channel.start(MorletFilter.design(self.fs, freq_hz, cycles, request_id),
                      self.parallel_instants(mode, freq_hz, cycles))
        return self.next_instant(mode)

    def rescan(self, mode: int, target: float, instants: int, request_id: int) -> RescanAnswer:
        """Re-acquire ``mode`` by a scan of the raw input (module doc); call it between two
        :meth:`push` calls. ``target`` is the gateway's guide frequency, ``instants`` how many
        decimated instants of output power each filter sums. REFUSED while the mode is in a
        transition or before its first instant."""
        channel = self.channels[mode]
        d, fw, cycles = channel.decimation, channel.active.freq_hz, channel.active.cycles
        newest = (self.index // d) * d - 1  # the mode's newest decimated instant
        if channel.pending is not None or newest < 0:
            return RescanAnswer(RescanOutcome.REFUSED, fw, [], self.next_instant(mode))
        ring = self._history[len(self._history) - (self.index - 1 - newest) - self.max_taps:]
        ring = ring[:self.max_taps]
        fmin, fmax = retune_range(self.fs, d, channel.start_freq, cycles, self.max_taps)
        f = _scan(ring, self.fs, cycles, d, instants, d / self.fs, fw, target, fmin, fmax, self.max_taps)
        f = min(max(f, fmin), fmax)
        if not abs(f - fw) > 0.0:
            return RescanAnswer(RescanOutcome.KEPT, fw, [], self.next_instant(mode))
        new = MorletFilter.design(self.fs, wire_value(f, FREQ_STEPS), cycles, request_id)
        need = parallel_instants(self.estimator, ma_order(len(new.taps), d))
        history = []
        if need <= MAX_HISTORY and (need - 1) * d + len(new.taps) <= self.max_taps:
            for j in range(need):
                y = _output_back(new.taps, ring, (need - 1 - j) * d)
                if not abs(y) <= HUGE:
                    history = []
                    break
                history.append(FilterOutput(mode, newest - (need - 1 - j) * d, y, new.tune_id, True))
        if history:
            channel.active, channel.pending = new, None
            return RescanAnswer(RescanOutcome.MOVED, new.freq_hz, history, newest + d)
        channel.start(new, need)
        return RescanAnswer(RescanOutcome.MOVED, new.freq_hz, [], self.next_instant(mode))

    def push(self, samples) -> list[FilterOutput]:
        """Filter a block of raw samples; the outputs in time order (index, mode, pending)."""
        if not self.channels:
            raise RuntimeError("the accelerator has no modes yet: configure() and start() first")
        x = np.asarray(samples, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(x)):
            raise ValueError("raw samples must be finite")
        stream = np.concatenate([self._history, x])
        events = []
        for mode, channel in enumerate(self.channels):
            events += channel.outputs(mode, stream, self.index, len(x))
        events.sort(key=lambda e: (e.index, e.mode, e.pending))
        self._history = stream[len(stream) - len(self._history):]
        self.index += len(x)
        return events

    def _design_problem(self, freq_hz: float, cycles: float) -> str:
        """Why no filter can be built for (freq_hz, cycles), or '' if one can."""
        if not (math.isfinite(freq_hz) and 0 < freq_hz < self.fs / 2):
            return f"centre frequency {freq_hz!r} Hz is not in (0, fs/2)"
        if not (math.isfinite(cycles) and cycles > 0):
            return f"cycles must be positive, got {cycles!r}"
        n_taps = 2 * morlet_half_length(self.fs, freq_hz, cycles) + 1
        if n_taps > self.max_taps:
            return f"{n_taps} taps needed, the filter memory holds {self.max_taps}"
        return ""


# ----------------------------------------------------------------------------- re-acquisition scan
def _output_back(taps: np.ndarray, ring: np.ndarray, back: int) -> float:
    """The filter's output ``back`` samples before the newest of ``ring``."""
    end = len(ring) - back
    return float(np.dot(taps, ring[end - len(taps):end]))


def _designable(fs: float, f: float, cycles: float, max_taps: int) -> Optional[np.ndarray]:
    if not (0 < f < fs / 2) or 2 * morlet_half_length(fs, f, cycles) + 1 > max_taps:
        return None
    return morlet_taps(fs, f, cycles)


def _power(taps, ring, decimation: int, n: int) -> float:
    """Sum of the squared outputs at the newest ``n`` instants, newest first."""
    total = 0.0
    for j in range(n):
        y = _output_back(taps, ring, j * decimation)
        total += y * y
    return total


def _refine(taps, ring, decimation: int, n: int, td: float) -> Optional[float]:
    """Frequency of a least-squares AR(2) fit of the outputs at the newest ``n`` instants."""
    ys = [_output_back(taps, ring, (n - 1 - t) * decimation) for t in range(n)]  # time order
    s11 = s12 = s22 = r1 = r2 = 0.0
    for t in range(2, n):
        y1, y2, y = ys[t - 1], ys[t - 2], ys[t]
        s11 += y1 * y1
        s12 += y1 * y2
        s22 += y2 * y2
        r1 += y1 * y
        r2 += y2 * y
    det = s11 * s22 - s12 * s12
    if not det > SINGULAR_EPS * (s11 * s11 + s22 * s22):
        return None
    th1, th2 = (s22 * r1 - s12 * r2) / det, (s11 * r2 - s12 * r1) / det
    disc = th1 * th1 + 4.0 * th2
    if not (-th2 > 0 and disc < 0):
        return None  # no complex pole pair
    sigma = math.log(-th2) / (2.0 * td)
    wd = math.atan2(math.sqrt(-disc), th1) / td
    return math.hypot(sigma, wd) / (2.0 * math.pi)


def _scan(ring, fs, cycles, decimation, wanted, td, fw, target, fmin, fmax, max_taps) -> float:
    """Where the mode went (module doc): the refined peak; ``target`` where the power is
    largest at an end of the range; ``fw`` where the filter at ``fw`` sees more than the peak."""
    lo, hi = ((target * RESCAN_BACK, target * RESCAN_SPAN) if target > fw
              else (target / RESCAN_SPAN, target / RESCAN_BACK))
    lo, hi = max(lo, fmin), min(hi, fmax)
    longest = 2 * morlet_half_length(fs, min(lo, fw), cycles) + 1
    if longest > max_taps:
        return target
    n = min(wanted, (max_taps - longest) // decimation + 1)
    if n < 3:
        return target
    powers, centres, c = [], [], lo
    while c <= hi and len(powers) < RESCAN_MAX_BINS:
        taps = _designable(fs, c, cycles, max_taps)
        powers.append(0.0 if taps is None else _power(taps, ring, decimation, n))
        centres.append(c)
        c *= 1.0 + RESCAN_STEP
    if not powers:
        return fw
    best = max(range(len(powers)), key=lambda k: (powers[k], -k))  # the first of equal peaks
    at_fw = _designable(fs, fw, cycles, max_taps)
    if at_fw is None or not powers[best] > _power(at_fw, ring, decimation, n):
        return fw
    if best == 0 or best + 1 >= len(powers) or not (powers[best - 1] > 0 and powers[best + 1] > 0):
        return target
    a, b, e = (math.log(powers[k]) for k in (best - 1, best, best + 1))
    den = a - 2.0 * b + e
    off = 0.5 * (a - e) / den if den < 0 else 0.0
    fc = centres[best] * (1.0 + off * RESCAN_STEP)
    taps = _designable(fs, fc, cycles, max_taps)
    f = None if taps is None else _refine(taps, ring, decimation, n, td)
    if f is None or not fc * (1.0 - RESCAN_REFINE) < f < fc * (1.0 + RESCAN_REFINE):
        return fc
    return f


# ----------------------------------------------------------------------------- CAN node
def signal_blocks(signal, block_size: int) -> Iterator[np.ndarray]:
    """Consecutive blocks of ``block_size`` samples of a 1-D signal (the last may be short)."""
    if block_size < 1:
        raise UsageError(f"block size must be at least 1 sample, got {block_size!r}")
    signal = np.asarray(signal, dtype=np.float64).reshape(-1)
    for start in range(0, len(signal), block_size):
        yield signal[start : start + block_size]


#: Heartbeats with EndOfStream=1 at the end: on a bus that loses frames a single one may be
#: lost, and the gateway would wait for its idle timeout and report a silent bus (5 % of the
#: runs at 5 % loss); three are all lost once in 8 000.
END_OF_STREAM_REPEATS = 3


@dataclass
class NodeStats:
    """What an :class:`AcceleratorNode` run did."""

    samples: int = 0  # input samples filtered
    outputs: int = 0  # filter outputs sent (pending ones included)
    tunes_applied: int = 0
    tunes_rejected: int = 0
    tunes_repeated: int = 0  # resent TuneRequests of the last applied one: its TuneAck again, nothing changes
    raw_gaps: int = 0  # bus input only: missing raw samples, replaced by zeros
    flow_stalls: int = 0  # max_ahead waits that timed out
    configure_requests: int = 0  # start-up TuneRequests (RequestId 0) taken while unconfigured
    configured_modes: int = 0  # modes the gateway configured (0: given at construction)
    tunes_unchanged: int = 0  # RequestId-0 requests that matched the active filter: acknowledged only
    scans: int = 0  # ScanRequests scanned (a repeated ScanId is answered again, not counted)
    scans_refused: int = 0  # ScanRequests while streaming, or that this accelerator cannot scan
    rescans_moved: int = 0  # RescanRequests whose scan moved the filter
    rescans_kept: int = 0  # ... that found the mode at the filter's centre
    rescans_refused: int = 0  # ... before streaming, for an unknown mode or during a transition


class ConfigureTimeout(UsageError):
    """No gateway configured the accelerator within ``configure_timeout``."""


class AcceleratorNode:
    """The accelerator as a CAN node (node ACCEL).

    ``source`` is an iterable of raw sample blocks (see :func:`signal_blocks`), or None to
    filter the RawSample / RawSampleFD frames the DAQ sends on the bus until its heartbeat
    says EndOfStream (or no raw frame came for ``daq_timeout`` s). Missing raw samples are
    replaced by zeros so that output indices stay the DAQ's. TuneRequests are served
    between blocks: a request read while a block is processed applies from the first
    decimated instant after that block; with bus input, from the first instant after the
    last raw sample received before it; a resend of the last request applied for a mode (the
    same RequestId, FreqHz and Cycles) gets the same TuneAck and changes nothing
    (``stats.tunes_repeated``). ``realtime`` paces an iterable source at fs (bus
    input is paced by the DAQ). ``fd`` sends FilteredSampleFD frames (up to 13 outputs of
    one filter each) instead of one FilteredSample frame per output. ``max_ahead`` and
    ``ahead_timeout``: flow control, see the module docstring. Heartbeat_ACCEL goes out
    every fs / ``heartbeat_hz`` input samples, and with EndOfStream=1 at the end.

    An unconfigured ``accelerator`` (``modes=None``) first waits, for up to
    ``configure_timeout`` s, for the gateway's start-up TuneRequests and its
    Heartbeat_GATEWAY (module doc), and raises :class:`ConfigureTimeout` if they do not come.
    Raw samples the DAQ sends meanwhile are kept and filtered once streaming begins.

    While it waits it also answers a ScanRequest (gateway/scan.py): it takes the first
    ``Seconds`` of its raw samples (from ``record``, the record ``source`` streams; from the
    DAQ, as they come, kept for the stream from sample 0), runs the scan bank over them
    (firmware_sim/scan_bank.py) and sends one ScanBin per bin; the configuration timeout starts
    again after that. A repeated request (the same ScanId and band) is answered with the same
    bins; one that comes while the DAQ's samples are still collected is dropped (the answer
    follows). A request it cannot serve (a bin at or above fs/2, more bins than ScanBin
    numbers, a record shorter than asked) is counted in ``stats.scans_refused`` and not
    answered. While it computes it reads no frame: a DAQ's frames wait in the bus's queue.
    """

    MAX_FRAMES_PER_SERVICE = 1000  # frames handled per look at the bus, then the node moves on

    def __init__(self, bus: can.BusABC, accelerator: Accelerator,
                 source: Optional[Iterable] = None, realtime: bool = False, fd: bool = False,
                 max_ahead: Optional[int] = None, ahead_timeout: float = 1.0,
                 heartbeat_hz: float = 10.0, daq_timeout: float = 5.0,
                 configure_timeout: float = 60.0, airspeed=None, airspeed_hz: float = 10.0,
                 raw_out: bool = False, record=None):
        self.bus = bus
        #: the whole raw record when ``source`` streams one: a scan reads its first samples
        #: there (a ``source`` without it cannot be scanned: its requests are refused)
        self.record = None if record is None else np.asarray(record, dtype=float)
        self.accelerator = accelerator
        self.source = source
        self.realtime = realtime
        self.fd = fd
        self.max_ahead = max_ahead
        self.ahead_timeout = ahead_timeout
        self.daq_timeout = daq_timeout
        self.configure_timeout = configure_timeout
        self.heartbeat_period = max(1, round(accelerator.fs / heartbeat_hz))
        # the air data system's FlightCondition frames, played by this node: the airspeed
        # (m/s, one value per input sample) at every fs / airspeed_hz-th sample
        self.airspeed = None if airspeed is None else np.asarray(airspeed, dtype=float)
        self.airspeed_period = max(1, round(accelerator.fs / airspeed_hz))
        self._next_airspeed = 0
        # the DAQ's raw samples on the bus as well (RawSample, or RawSampleFD with fd), as a DAQ
        # sending them to this node would put them there: for a gateway's pair estimator
        self.raw_out = raw_out
        self.encoder = Encoder()
        self.decoder = Decoder()
        self.stats = NodeStats()
        self._sent_instants: list[int] = []  # decimated instants sent, per mode
        self._results_seen: list[int] = []  # instants the gateway has published results up to
        self._result_tags: list[int | None] = []  # IndexTag of the last ModalResultA
        self._gateway_heartbeat = False  # Heartbeat_GATEWAY seen since the last start-up request
        if accelerator.configured:
            self._begin_streams()
        self._fd_buffers: dict[tuple[int, bool], list[FilterOutput]] = {}
        self._raw: list[float] = []  # bus input received but not yet filtered
        self._next_raw = 0  # index of the next raw sample expected from the DAQ
        self._last_raw_time = 0.0  # when the last raw frame came (monotonic clock)
        self._daq_done = False
        self._scan_answer = None  # (request, power, envelope) of the last scan
        self._rescans: dict[int, tuple[int, RescanAnswer]] = {}  # mode -> its last RescanRequest
        self._tunes: dict[int, tuple[tuple, int]] = {}  # mode -> its last applied TuneRequest, EffectiveIndex
        self._configure_deadline = 0.0
        self._scanning = False
        self._next_heartbeat = self.heartbeat_period
        ids = node_ids()
        self._daq_node, self._gateway_node = ids["DAQ"], ids["GATEWAY"]
        self._stop = threading.Event()

    def _begin_streams(self) -> None:
        """Per-mode output state, once the accelerator has its modes."""
        channels = self.accelerator.channels
        if self.fd and any(c.decimation > 255 for c in channels):
            raise UsageError("FilteredSampleFD holds a decimation factor of at most 255")
        n_modes = len(channels)
        self._sent_instants = [0] * n_modes
        self._results_seen = [0] * n_modes
        self._result_tags = [None] * n_modes

    def stop(self) -> None:
        """Ask :meth:`run` (in another thread) to end the stream early."""
        self._stop.set()

    def run(self) -> NodeStats:
        """Filter the whole source, serving tune requests; ends with EndOfStream.

        An unconfigured accelerator is configured by the gateway first (:meth:`await_configuration`).
        """
        if not self.accelerator.configured and not self.await_configuration():
            return self.stats  # stopped while waiting
        for block in self._blocks():
            self._process(block)
            self._service_bus(0.0)
            self._wait_for_gateway()
        self._flush_fd()
        for _ in range(END_OF_STREAM_REPEATS):
            self.bus.send(self.encoder.status("ACCEL", self.encoder.frames_sent,
                                           self.decoder.error_count(), end_of_stream=True))
        return self.stats

    def await_configuration(self) -> bool:
        """Serve the bus until the gateway has configured modes 0 .. n-1 and its
        Heartbeat_GATEWAY has come after the last start-up request; then install the filters.
        False if stopped meanwhile; raises :class:`ConfigureTimeout` after ``configure_timeout`` s."""
        accel = self.accelerator
        self._configure_deadline = time.monotonic() + self.configure_timeout
        while not (self._gateway_heartbeat and accel.staged_modes()):
            if self._stop.is_set():
                return False
            left = self._configure_deadline - time.monotonic()
            if left <= 0:
                raise ConfigureTimeout(self._configure_timeout_message())
            self._service_bus(min(left, 0.05))
        accel.start()
        self.stats.configured_modes = len(accel.channels)
        self._begin_streams()
        return True

    def _configure_timeout_message(self) -> str:
        staged = sorted(self.accelerator._staged)
        waited = f"no gateway configured the accelerator within {self.configure_timeout:g} s"
        if not staged:
            after = " after its scan" if self.stats.scans else ""
            return (f"{waited}: no start-up TuneRequest came{after} (run the gateway, `modal-gateway run "
                    f"--mode F0 ...` or `--mode auto`, on the same bus, or give emulate --mode F0)")
        modes = ", ".join(map(str, staged))
        if not self.accelerator.staged_modes():
            return f"{waited}: modes {modes} were configured, which are not 0 .. n-1"
        return (f"{waited}: modes {modes} were configured, but no Heartbeat_GATEWAY came after "
                f"the last request to start the stream")

    # -- input
    def _blocks(self) -> Iterator[np.ndarray]:
        if self.source is None:
            yield from self._daq_blocks()
            return
        start = time.monotonic()
        for block in self.source:
            if self._stop.is_set():
                return
            yield block
            if self.realtime:
                self._serve_until(start + self.accelerator.index / self.accelerator.fs)

    def _first_samples(self, n: int) -> np.ndarray:
        """The first ``n`` raw samples (fewer if the input ends before; none from a ``source``
        without ``record``); the DAQ's stay in the buffer the stream takes them from."""
        if self.source is not None:
            return np.zeros(0) if self.record is None else self.record[:n]
        deadline = time.monotonic() + self.daq_timeout
        while len(self._raw) < n and not self._daq_done and not self._stop.is_set():
            before = len(self._raw)
            self._service_bus(0.05)
            if len(self._raw) > before:
                deadline = time.monotonic() + self.daq_timeout
            elif time.monotonic() > deadline:
                break
        return np.array(self._raw[:n], dtype=float)

    def _on_scan_request(self, signals) -> None:
        """A ScanRequest while waiting for the configuration (class doc)."""
        from gateway.scan import ENVELOPE_MAX, MAX_BINS, bin_frequencies

        from .scan_bank import scan

        key = (int(signals["ScanId"]),) + tuple(float(signals[k]) for k in ("LoHz", "HiHz", "Seconds"))
        _, lo, hi, seconds = key
        fs = self.accelerator.fs
        if self._scanning:
            return  # a repeat while the samples are collected: the answer follows
        if not (0 < lo < hi < fs / 2) or len(bin_frequencies(lo, hi)) > MAX_BINS or not seconds > 0:
            self.stats.scans_refused += 1
            return
        if self._scan_answer is None or self._scan_answer[0] != key:
            n = int(round(seconds * fs))
            self._scanning = True  # the bus is served while the DAQ's samples come in
            try:
                x = self._first_samples(n)
            finally:
                self._scanning = False
            if len(x) < n:  # a shorter record: its bins would not be what was asked for
                self.stats.scans_refused += 1
                return
            power, envelope = scan(x, fs, bin_frequencies(lo, hi))
            self._scan_answer = (key, power, envelope)
            self.stats.scans += 1
        _, power, envelope = self._scan_answer
        for k in range(len(power)):
            p = float(power[k]) if np.isfinite(power[k]) else 0.0  # 0: not measured
            e = min(max(float(envelope[k]), 0.0), ENVELOPE_MAX) if np.isfinite(envelope[k]) else 0.0
            self._send_paced(self.encoder.scan_bin(k, p, e, last=k == len(power) - 1))
        # the gateway's start-up requests come after its reading of the bins
        self._configure_deadline = time.monotonic() + self.configure_timeout

    def _send_paced(self, msg, tries: int = 200, pause: float = 0.005) -> None:
        """Send one frame of a burst, waiting for room in a full transmit queue (socketcan's
        ENOBUFS) up to ``tries`` times ``pause`` seconds before giving up with the error."""
        for attempt in range(tries):
            try:
                self.bus.send(msg)
                return
            except can.CanError:
                if attempt == tries - 1:
                    raise
                time.sleep(pause)

    def _serve_until(self, due: float) -> None:
        """Serve the bus until the monotonic time ``due`` (real-time pacing)."""
        while not self._stop.is_set() and (left := due - time.monotonic()) > 0:
            self._service_bus(left)

    def _daq_blocks(self) -> Iterator[np.ndarray]:
        """Raw samples received from the DAQ, in blocks of what has arrived."""
        self._last_raw_time = time.monotonic()
        while not self._stop.is_set():
            self._service_bus(0.05)
            if self._raw:
                yield self._take_raw()
            elif self._daq_done or time.monotonic() - self._last_raw_time > self.daq_timeout:
                return

    def _take_raw(self) -> np.ndarray:
        block, self._raw = np.array(self._raw), []
        return block

    def _on_raw(self, samples) -> None:
        for index, value in samples:
            if index < self._next_raw:  # late or duplicate
                continue
            gap = index - self._next_raw
            self.stats.raw_gaps += gap
            self._raw.extend([0.0] * gap)
            self._raw.append(value)
            self._next_raw = index + 1
        self._last_raw_time = time.monotonic()

    # -- bus
    def _service_bus(self, timeout: float) -> None:
        """Handle the frames received so far, up to MAX_FRAMES_PER_SERVICE.

        Waits up to ``timeout`` s for the first one.
        """
        for _ in range(self.MAX_FRAMES_PER_SERVICE):
            msg = self.bus.recv(timeout)
            if msg is None:
                return
            self._dispatch(msg)
            timeout = 0.0

    def _dispatch(self, msg: can.Message) -> None:
        frame = self.decoder.decode(msg)
        if not frame.ok:
            return
        if frame.name == "ScanRequest":
            if self.accelerator.configured:
                self.stats.scans_refused += 1
            else:
                self._on_scan_request(frame.signals)
            return
        if frame.name == "RescanRequest":
            if self._raw:  # the raw samples received before the request come first
                self._process(self._take_raw())
            self._on_rescan_request(frame.signals)
            return
        if frame.name == "TuneRequest":
            if not self.accelerator.configured:
                self._on_configure_request(frame.signals)
                return
            if self._raw:  # the raw samples received before the request come first
                self._process(self._take_raw())
            self._on_tune_request(frame.signals)
        elif frame.name == "RawSample" and self.source is None:
            self._on_raw(frame.samples)
        elif frame.name == "Heartbeat" and frame.signals["Node"] == self._daq_node:
            self._daq_done = self._daq_done or bool(frame.signals["EndOfStream"])
        elif frame.name == "Heartbeat" and frame.signals["Node"] == self._gateway_node:
            self._gateway_heartbeat = True
        elif frame.name == "ModalResultA" and frame.mode < len(self._results_seen):
            self._on_result(frame.mode, int(frame.signals["IndexTag"]), frame.lost)

    def _on_configure_request(self, signals) -> None:
        """A TuneRequest before streaming: RequestId 0 configures a mode; any other is refused
        (REJECTED_BUSY: the accelerator is not streaming yet)."""
        mode, request_id = int(signals["Mode"]), int(signals["RequestId"])
        effective = 0
        if request_id != STARTUP_REQUEST_ID:
            status = AckStatus.REJECTED_BUSY
            self.stats.tunes_rejected += 1
        else:
            freq = wire_value(float(signals["FreqHz"]), FREQ_STEPS)
            cycles = wire_value(float(signals["Cycles"]), CYCLES_STEPS)
            try:
                effective = self.accelerator.configure(mode, freq, cycles)
                status = AckStatus.APPLIED
                self.stats.configure_requests += 1
                self._gateway_heartbeat = False  # the stream starts after a heartbeat after this
            except TuneRejected as exc:
                status = exc.status
                self.stats.tunes_rejected += 1
        self.bus.send(self.encoder.tune_ack(mode, request_id, effective, status))

    def _unchanged(self, mode: int, signals) -> bool:
        """A start-up request (RequestId 0) that asks for ``mode``'s active filter, on the wire's grid."""
        if int(signals["RequestId"]) != STARTUP_REQUEST_ID or not 0 <= mode < len(self.accelerator.channels):
            return False
        channel = self.accelerator.channels[mode]
        active = channel.active
        return (channel.pending is None
                and same_on_wire(active.freq_hz, float(signals["FreqHz"]), FREQ_STEPS)
                and same_on_wire(active.cycles, float(signals["Cycles"]), CYCLES_STEPS))

    def _on_rescan_request(self, signals) -> None:
        """A RescanRequest (module doc): RescanResult, and when the filter moved its TuneAck
        and the new filter's history. A repeat of the last request of a mode (same RequestId)
        is answered again with the same result and TuneAck, and changes nothing."""
        mode, request_id = int(signals["Mode"]), int(signals["RequestId"])
        target = wire_value(float(signals["FreqHz"]), FREQ_STEPS)
        accel = self.accelerator
        last = self._rescans.get(mode)
        repeat = last is not None and last[0] == request_id
        if repeat:
            answer = last[1]
        elif accel.configured and 0 <= mode < len(accel.channels):
            answer = accel.rescan(mode, target, int(signals["Instants"]), request_id)
            self._rescans[mode] = (request_id, answer)
            if answer.outcome == RescanOutcome.MOVED:
                self._tunes.pop(mode, None)  # the filter has moved since that TuneRequest
            if answer.outcome == RescanOutcome.MOVED:
                self.stats.rescans_moved += 1
            elif answer.outcome == RescanOutcome.KEPT:
                self.stats.rescans_kept += 1
            else:
                self.stats.rescans_refused += 1
        else:
            answer = RescanAnswer(RescanOutcome.REFUSED, target, [], accel.index)
            self.stats.rescans_refused += 1
        if self.fd:
            self._send_fd((mode, False))  # the old filter's outputs before the new one's
        self.bus.send(self.encoder.rescan_result(mode, request_id, answer.outcome, answer.freq_hz,
                                                 len(answer.history)))
        if answer.outcome != RescanOutcome.MOVED:
            return
        self.bus.send(self.encoder.tune_ack(mode, request_id, answer.effective))
        if repeat:
            return
        for event in answer.history:
            self.stats.outputs += 1
            if self.fd:
                self._buffer_fd(event)
            else:
                self.bus.send(self.encoder.filtered_sample(event.mode, event.index, event.value,
                                                        event.tune_id, event.pending))
        if self.fd:
            self._send_fd((mode, True))

    def _on_tune_request(self, signals) -> None:
        mode, request_id = int(signals["Mode"]), int(signals["RequestId"])
        if self._unchanged(mode, signals):  # a gateway's start-up request for what is running
            self.stats.tunes_unchanged += 1
            self.bus.send(self.encoder.tune_ack(mode, request_id, self.accelerator.next_instant(mode)))
            return
        request = (request_id, float(signals["FreqHz"]), float(signals["Cycles"]))
        last = self._tunes.get(mode)
        if last is not None and last[0] == request:
            # a resend (its TuneAck lost or late): the same answer, and the filter stays as it
            # is, in transition or not; busy with its own transition, it would be rejected
            self.stats.tunes_repeated += 1
            self.bus.send(self.encoder.tune_ack(mode, request_id, last[1]))
            return
        try:
            effective = self.accelerator.tune(mode, request[1], request[2], request_id)
            status = AckStatus.APPLIED
            self.stats.tunes_applied += 1
            self._tunes[mode] = (request, effective)
        except TuneRejected as exc:  # EffectiveIndex: where it would have applied
            status = exc.status
            known = mode < len(self.accelerator.channels)
            effective = self.accelerator.next_instant(mode) if known else self.accelerator.index
            self.stats.tunes_rejected += 1
        self.bus.send(self.encoder.tune_ack(mode, request_id, effective, status))

    # -- output
    def _process(self, block: np.ndarray) -> None:
        """Filter one block, send its outputs and, when due, a heartbeat. The block's
        FlightCondition frames go first: measured with the samples, they come before the
        filter outputs of the same samples, as on a bus where the filter takes time."""
        if self.raw_out:
            first = self.accelerator.index
            if self.fd:
                for k in range(0, len(block), 14):
                    self.bus.send(self.encoder.raw_samples_fd(first + k, [float(v) for v in block[k:k + 14]]))
            else:
                for k, v in enumerate(block):
                    self.bus.send(self.encoder.raw_sample(first + k, float(v)))
        if self.airspeed is not None:
            end = min(self.accelerator.index + len(block), len(self.airspeed))
            while self._next_airspeed < end:
                k = self._next_airspeed
                self.bus.send(self.encoder.flight_condition(k, float(self.airspeed[k])))
                self._next_airspeed += self.airspeed_period
        for event in self.accelerator.push(block):
            self.stats.outputs += 1
            if not event.pending:
                self._sent_instants[event.mode] += 1
            if self.fd:
                self._buffer_fd(event)
            else:
                self.bus.send(self.encoder.filtered_sample(event.mode, event.index, event.value,
                                                        event.tune_id, event.pending))
        if self.fd:  # a finished transition: send the new filter's last parallel outputs
            for mode, channel in enumerate(self.accelerator.channels):
                if channel.pending is None:
                    self._send_fd((mode, True))
        self.stats.samples = self.accelerator.index
        if self.accelerator.index >= self._next_heartbeat:
            self.bus.send(self.encoder.status("ACCEL", self.encoder.frames_sent,
                                           self.decoder.error_count()))
            period = self.heartbeat_period
            self._next_heartbeat = (self.accelerator.index // period + 1) * period

    def _buffer_fd(self, event: FilterOutput) -> None:
        """Collect outputs of one filter into FilteredSampleFD frames.

        A frame holds consecutive outputs of one (mode, Pending) stream and one TuneId; it
        is sent when full, when the stream's TuneId changes, and, for the pending stream,
        at the end of the block in which the transition ended (see :meth:`_process`).
        """
        key = (event.mode, event.pending)
        buffer = self._fd_buffers.setdefault(key, [])
        if buffer and buffer[0].tune_id != event.tune_id:
            self._send_fd(key)
        buffer.append(event)
        if len(buffer) == FD_OUTPUTS_PER_FRAME:
            self._send_fd(key)

    def _send_fd(self, key: tuple[int, bool]) -> None:
        buffer = self._fd_buffers.get(key)
        if buffer:
            first = buffer[0]
            self.bus.send(self.encoder.filtered_samples_fd(
                first.mode, first.index, [e.value for e in buffer], first.tune_id,
                self.accelerator.decimation(first.mode), first.pending))
            buffer.clear()

    def _flush_fd(self) -> None:
        for key in list(self._fd_buffers):
            self._send_fd(key)

    # -- flow control
    def _on_result(self, mode: int, tag: int, lost: int) -> None:
        """Count the instants a ModalResultA stands for: one, plus the results E2E found lost,
        or more when its IndexTag (input index mod 256) moved on by several decimated
        instants since the last one (a gateway publishing every N-th estimate), but never
        beyond the instants sent. Tags tell up to 255 input samples apart; beyond that,
        ``ahead_timeout`` lets the stream go on."""
        last, self._result_tags[mode] = self._result_tags[mode], tag
        step = 1 + lost
        if last is not None:
            step = max(step, ((tag - last) % 256) // self.accelerator.decimation(mode))
        # never more instants than were sent (a backward tag after a resync reads as a big step)
        self._results_seen[mode] = min(self._results_seen[mode] + step,
                                       max(self._sent_instants[mode], self._results_seen[mode]))

    def _lag(self) -> int:
        """Decimated instants the gateway is behind, on its slowest mode."""
        return max(s - r for s, r in zip(self._sent_instants, self._results_seen))

    def _wait_for_gateway(self) -> None:
        """With ``max_ahead``: wait until the gateway is at most that many instants behind."""
        if self.max_ahead is None or self._lag() <= self.max_ahead:
            return
        self._flush_fd()  # the gateway cannot catch up on outputs still in a buffer
        deadline = time.monotonic() + self.ahead_timeout
        while self._lag() > self.max_ahead:
            if self._stop.is_set():
                return
            if time.monotonic() >= deadline:
                self.stats.flow_stalls += 1
                self._results_seen = [max(r, s - self.max_ahead)
                                      for s, r in zip(self._sent_instants, self._results_seen)]
                return
            self._service_bus(0.01)
