"""Finding the modes in the HIL loop, where the gateway sees no raw samples: the accelerator's
scan (ScanRequest / ScanBin, docs/protocol.md) and the modes read from it.

The scan is what an FPGA does cheaply: a constant-Q bank of complex Morlet filters,
``BINS_PER_OCTAVE`` per octave with ``SCAN_CYCLES`` cycles each (an FPGA runs one octave's
filters on every level of a half-band decimation pyramid), run over the first seconds of the
raw samples, and per filter two accumulators, the mean of ``|c|^2`` and of ``|c|^4`` of its
output ``c``. ScanBin carries the first (as the band's mean square) and the envelope
statistic ``mean|c|^4 / (mean|c|^2)^2 - 1``: about 1 for a random-excited mode (its complex
envelope is Gaussian), about 0 for a sinusoid (a machine's line, whose envelope is constant).
firmware_sim/scan_bank.py emulates the bank; this module holds what both sides must agree on
(the bins' frequencies) and the gateway's part:

* :func:`modes_from_scan`: csrc/mgw_scan.c's peaks (the gateway node's decision, in C as the
  firmware runs it; tests/scan_oracle.py is its numpy oracle): the bins' powers that stand out of the bank's own
  estimation noise (at least ``MIN_AVERAGES`` independent averages behind the bin, a valley
  to either side deeper than ``PROMINENCE_SIGMAS`` standard deviations of its estimate, and ``CONTRAST`` times the median of the octave
  around), their frequencies interpolated (a parabola through the log powers of three bins),
  each a mode or, with an envelope statistic under ``LINE_ENVELOPE``, a harmonic line. The
  result is a gateway.acquire.AcquisitionReport, so the modes found are tracked as ``track
  --mode auto`` tracks its own (gateway.separation). No damping comes from the scan: the
  trackers estimate it.
* The exchange, the gateway's side: csrc/mgw_scanner.c (the request, its repeats with the
  same ScanId while bins are missing, the bins, the bound), which the C gateway node runs
  before its configuration (:class:`ScanPlan`, ``run --mode auto``) and :func:`scan_over_bus`
  drives over a bus by itself.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .acquire import AcquisitionReport, Candidate
from .errors import UsageError
from .protocol.e2e import C_MAX_INTERVAL_S

try:
    from ._mgw_kernel import ffi, lib
except ImportError:  # pragma: no cover - only without the compiled kernel
    ffi = lib = None

# The bank and the peak rules: csrc/mgw_scan.h's MGW_SCAN_* (tests/test_scan_peaks.py checks
# that they agree).
#: Filters per octave: bin k is centred on lo * 2^(k / BINS_PER_OCTAVE).
BINS_PER_OCTAVE = 48
#: Cycles of each filter's Morlet envelope (its response: a Gaussian of std f / SCAN_CYCLES).
SCAN_CYCLES = 60.0
#: Largest number of bins (ScanBin's 9-bit Bin) and largest envelope statistic it carries.
MAX_BINS = 512
ENVELOPE_MAX = 1.023
#: A filter spans at most this fraction of the scanned record (so that its edges, which are
#: not used, leave most of the record): the lowest bin's frequency for a record length.
MAX_SPAN = 0.5
#: Envelope half-width of the filters in standard deviations (csrc/mgw_wavelet.c's support).
SUPPORT = 3.0
#: Peaks: valley depth in standard deviations of a bin's power estimate; power over the
#: median of the octave around; envelope statistic under which a peak is a line.
PROMINENCE_SIGMAS = 4.0
CONTRAST = 4.0
#: Least number of independent averages behind a peak's bin (the record's used length times
#: the filter's noise bandwidth): with fewer, a bin's estimate is too skewed (a Gamma
#: distribution of that shape) for the standard deviations above to bound its noise.
MIN_AVERAGES = 4.0
LINE_ENVELOPE = 0.35
#: Highest bin as a fraction of the sampling rate.
MAX_FREQ_FRACTION = 0.4


def bin_frequencies(lo_hz: float, hi_hz: float) -> np.ndarray:
    """Centre frequencies of the scan's bins from ``lo_hz`` up to at most ``hi_hz`` (the C's
    grid, csrc/mgw_scan.c, which the gateway's decision uses)."""
    if lib is None:  # pragma: no cover
        raise RuntimeError("the C kernel is not built")
    n = int(lib.mgw_scan_bin_count(lo_hz, hi_hz))
    return np.array([lib.mgw_scan_bin_freq(lo_hz, float(k)) for k in range(n)])


def filter_span_s(f_hz: float) -> float:
    """Length of one filter's taps at ``f_hz``, s (2 SUPPORT envelope sigmas)."""
    return 2 * SUPPORT * SCAN_CYCLES / (2 * math.pi * f_hz)


def lowest_frequency(seconds: float) -> float:
    """The lowest bin a record of ``seconds`` allows (its filter spans MAX_SPAN of it)."""
    return filter_span_s(1.0) / (MAX_SPAN * seconds)


@dataclass(frozen=True)
class ScanRequest:
    """What the gateway asks for, as it goes on the wire (0.01 Hz and 0.01 s steps)."""

    lo_hz: float
    hi_hz: float
    seconds: float

    @classmethod
    def checked(cls, fs: float, seconds: float, band: tuple | None) -> "ScanRequest":
        """The request for ``seconds`` of a record at ``fs`` over ``band`` (default: from the
        lowest bin the record allows to MAX_FREQ_FRACTION of fs); UsageError naming the
        options when it cannot be scanned."""
        if not (math.isfinite(seconds) and 0 < seconds <= 655.35):
            raise UsageError(f"--acquire-seconds must be in (0, 655.35] for the accelerator's scan, got {seconds:g}")
        seconds = math.floor(seconds * 100 + 0.5) / 100
        lowest = math.ceil(lowest_frequency(seconds) * 100) / 100
        top = math.floor(min(MAX_FREQ_FRACTION * fs, 655.35) * 100) / 100  # on the wire's grid, not above
        if band is None:
            lo, hi = lowest, top
            if not lo < hi:
                raise UsageError(f"--acquire-seconds {seconds:g}: its scan reaches down to {lowest:g} Hz only, "
                                 f"above the highest bin at {fs:g} Hz ({top:g} Hz): scan a longer record")
            # at most MAX_BINS bins: the band's top ones
            lo = max(lo, math.ceil(hi / 2.0 ** ((MAX_BINS - 1) / BINS_PER_OCTAVE) * 100) / 100)
            return cls(lo, hi, seconds)
        if not all(math.isfinite(v) for v in band):
            raise UsageError(f"--band must be two finite frequencies, got {band[0]:g}:{band[1]:g}")
        lo, hi = (math.floor(v * 100 + 0.5) / 100 for v in band)
        if lo < lowest:
            raise UsageError(f"--band: the scan of {seconds:g} s reaches down to {lowest:g} Hz, not {lo:g} Hz "
                             f"(raise --acquire-seconds or the band's low end)")
        if not lo < hi <= top:
            raise UsageError(f"--band: the scan covers up to {top:g} Hz "
                             f"({MAX_FREQ_FRACTION:g} of fs), and its low end must be below its high end; "
                             f"got {lo:g}:{hi:g}")
        n = len(bin_frequencies(lo, hi))
        if n < 3:
            raise UsageError(f"--band {lo:g}:{hi:g} is {n} scan bin{'' if n == 1 else 's'}: a peak needs three "
                             f"(the bins are 2^(1/{BINS_PER_OCTAVE}) apart)")
        if n > MAX_BINS:
            raise UsageError(f"--band {lo:g}:{hi:g} is {n} scan bins, more than the {MAX_BINS} a scan holds "
                             f"({MAX_BINS / BINS_PER_OCTAVE:.1f} octaves)")
        return cls(lo, hi, seconds)

    @property
    def frequencies(self) -> np.ndarray:
        return bin_frequencies(self.lo_hz, self.hi_hz)


def modes_from_scan(request: ScanRequest, fs: float, power, envelope, n_modes: int | None = None) -> AcquisitionReport:
    """The modes and harmonic lines in a scan's bins: the peaks csrc/mgw_scan.c finds (module
    doc), each a mode or a harmonic line; with ``n_modes``, the strongest that many modes
    (mgw_scan_choose, as the gateway node keeps them), the others reported as left out."""
    if lib is None:  # pragma: no cover
        raise RuntimeError("the C kernel is not built")
    n = len(request.frequencies)
    power = np.ascontiguousarray(power, dtype=float)
    envelope = np.ascontiguousarray(envelope, dtype=float)
    if power.shape != (n,) or envelope.shape != (n,):
        raise ValueError(f"a scan of {request} has {n} bins, got {power.shape} and {envelope.shape}")
    band = ffi.new("mgw_scan_band *", (request.lo_hz, request.hi_hz, request.seconds))
    out = ffi.new("mgw_scan_peak[]", max(n, 1))
    found = ffi.new("uint32_t *")
    rc = lib.mgw_scan_peaks(band, ffi.cast("const mgw_real *", ffi.from_buffer(power)),
                            ffi.cast("const mgw_real *", ffi.from_buffer(envelope)), n, out, n, found)
    if rc != 0:
        raise ValueError(f"the scan of {request} cannot be read (mgw_scan_peaks: {rc})")
    lib.mgw_scan_choose(out, found[0], 0 if n_modes is None else n_modes)
    return report_of_peaks(request, fs, out, found[0])


def report_of_peaks(request: ScanRequest, fs: float, peaks, n: int) -> AcquisitionReport:
    """The first ``n`` of ``peaks`` (``mgw_scan_peak``, after mgw_scan_choose) as a report:
    the chosen modes, the modes not chosen (kind "limit") and the harmonic lines."""
    modes, rejected = [], []
    for p in peaks[0:n]:
        if p.line:
            rejected.append(Candidate(float(p.freq_hz), math.nan, math.nan, float(p.contrast), float(p.envelope),
                                      float(p.power), "harmonic",
                                      f"envelope {p.envelope:.2f} (a random-excited mode has about 1)"))
        else:
            modes.append((bool(p.chosen), Candidate(float(p.freq_hz), math.nan, math.nan, float(p.contrast),
                                                    float(p.envelope), float(p.power), "mode", "")))
    kept = [c for chosen, c in modes if chosen]
    rejected += [Candidate(c.freq_hz, c.damping, c.clarity, c.contrast, c.envelope, c.power, "limit",
                           f"not among the {len(kept)} strongest") for chosen, c in modes if not chosen]
    return AcquisitionReport(fs, request.seconds, (request.lo_hz, request.hi_hz), tuple(kept),
                             tuple(sorted(rejected, key=lambda c: c.freq_hz)))


def scan_lines(report: AcquisitionReport, bins: int) -> list[str]:
    """What the gateway prints of a scan (as track prints an acquisition)."""
    out = [f"scan: {report.seconds:g} s, {report.band[0]:g}..{report.band[1]:g} Hz in {bins} bins: "
           f"{len(report.modes)} mode{'' if len(report.modes) == 1 else 's'}, {len(report.harmonics)} harmonic"]
    for k, m in enumerate(report.modes):
        out.append(f"  mode {k}: {m.freq_hz:.4f} Hz, contrast {m.contrast:.1f}, envelope {m.envelope:.2f}")
    for c in report.rejected:
        out.append(f"  {c.kind}: {c.freq_hz:.4f} Hz, contrast {c.contrast:.1f}, envelope {c.envelope:.2f}: {c.reason}")
    return out


def compute_allowance(request: ScanRequest) -> float:
    """Seconds a software accelerator may take to compute a scan (the emulator: 4-12 s for
    418 bins over 120 s at 1 kHz), beyond collecting its samples."""
    return 5.0 + 0.2 * request.seconds


def timeout_message(got: int, n: int, timeout: float) -> str:
    """Why a scan did not complete: ``got`` of its ``n`` bins within ``timeout`` s."""
    what = "no ScanBin came" if got == 0 else f"{got} of {n} bins came"
    return (f"the accelerator's scan: {what} within {timeout:g} s (the accelerator must "
            "wait for its configuration with the requested seconds of raw samples at hand, "
            "`emulate --input FILE` or `--from-bus` without --mode, and run at the gateway's "
            "--fs: it ignores a request with a bin at or above its fs/2)")


@dataclass(frozen=True)
class ScanPlan:
    """A scan the gateway node runs before its configuration (``run --mode auto``; the C node's
    cfg.acquire): the request, the most modes kept (None: every one found, up to the 16 a bus
    carries), the separation rule's cycles or the template's for all, and the scanner's
    timers (s: a repeat after ``retry`` without a new bin, doubling; the bound ``timeout``)."""

    request: ScanRequest
    max_modes: int | None = None
    separate: bool = True
    scan_id: int = 0
    retry: float = 5.0
    timeout: float = 60.0


def fresh_scan_id() -> int:
    """A ScanId for a new run (an accelerator answers a ScanId it has answered before only for
    the same request)."""
    return int(time.monotonic_ns() // 1000) % 16


class CScanner:
    """A C scanner (csrc/mgw_scanner.h: the gateway's side of a scan) and the buffers it
    fills; ``counter``: the first ScanRequest's alive counter."""

    def __init__(self, request: ScanRequest, scan_id: int, retry: float, timeout: float, counter: int = 0):
        if lib is None:  # pragma: no cover
            raise RuntimeError("the C kernel is not built")
        n = len(request.frequencies)
        cap = lib.mgw_scanner_peaks_for(n)
        self.request, self.n_bins, self.timeout = request, n, timeout
        self.power = ffi.new("mgw_real[]", max(n, 1))
        self.envelope = ffi.new("mgw_real[]", max(n, 1))
        self.peaks = ffi.new("mgw_scan_peak[]", cap)
        self.lines = ffi.new("mgw_line[]", cap)
        cfg = ffi.new("mgw_scanner_config *")
        lib.mgw_scanner_config_default(cfg, request.lo_hz, request.hi_hz, request.seconds)
        cfg.scan_id = scan_id % 16
        cfg.retry = max(1, round(min(retry, C_MAX_INTERVAL_S) * 1e6))
        cfg.timeout = max(1, round(min(timeout, C_MAX_INTERVAL_S) * 1e6))
        self.c = ffi.new("mgw_scanner *")
        rc = lib.mgw_scanner_init(self.c, cfg, self.power, self.envelope, n, self.peaks, self.lines, cap)
        if rc != lib.MGW_SCANNER_OK:
            raise ValueError(f"the scanner refused {request} (code {rc})")
        self.c.counter = counter % 15  # P11's alive counter: 0 .. 14

    @property
    def bins(self) -> tuple[np.ndarray, np.ndarray]:
        """(power, envelope) per bin; NaN where a bin has not come."""
        n = self.n_bins
        return (np.array(ffi.unpack(self.power, n), dtype=float),
                np.array(ffi.unpack(self.envelope, n), dtype=float))

    def report(self, fs: float) -> AcquisitionReport:
        """The complete scan's peaks (chosen as the last mgw_scan_choose over them left them)."""
        return report_of_peaks(self.request, fs, self.peaks, self.c.n_peaks)

    def failure(self) -> str:
        return timeout_message(int(self.c.stats.bins), self.n_bins, self.timeout)


def scan_over_bus(bus, request: ScanRequest, timeout: float, retry: float = 5.0, scan_id: int | None = None,
                  clock=time.monotonic, counter: int = 0) -> tuple[np.ndarray, np.ndarray, int]:
    """Ask the accelerator on ``bus`` for ``request``: (power, envelope) per bin and the next
    ScanRequest alive counter. The exchange is the C scanner's (csrc/mgw_scanner.c, the one
    the gateway node runs for ``run --mode auto``): the request is repeated (same ScanId: no
    new scan, the same bins again) after ``retry`` seconds without a new bin while bins are
    missing, the wait doubling; UsageError after ``timeout`` seconds, and for a bus that
    fails. ``scan_id`` None: a fresh one (an accelerator answers a ScanId it has answered
    before only for the same request). ``counter``: the first request's alive counter (one
    sender's count goes on: an accelerator that has seen the same counter last takes the
    request as a repeat and drops it, and only the next try gets through)."""
    import can

    from .protocol.e2e import c_ticks
    from .protocol.frame import Frame

    if scan_id is None:
        scan_id = fresh_scan_id()
    sc = CScanner(request, scan_id, retry, timeout, counter)
    c = sc.c

    def send():
        if c.send:
            try:
                bus.send(Frame.classic(lib.MGW_ID_SCAN_REQUEST, bytes(ffi.buffer(c.request, 8))))
            except can.CanError:
                pass  # the next try repeats it (a bus that is gone fails in recv below)

    lib.mgw_scanner_start(c, c_ticks(clock()))
    send()
    while True:
        if lib.mgw_scanner_tick(c, c_ticks(clock())) == lib.MGW_SCANNER_ERR_TIMEOUT:
            raise UsageError(sc.failure())
        send()
        try:
            msg = bus.recv(0.05)
        except (can.CanError, OSError) as exc:
            raise UsageError(f"the bus failed during the accelerator's scan: {exc}") from None
        if msg is None or msg.arbitration_id != lib.MGW_ID_SCAN_BIN or msg.is_extended_id or msg.is_remote_frame \
                or msg.is_error_frame:
            continue
        data = bytes(msg.data)
        if lib.mgw_scanner_bin(c, data, len(data), c_ticks(clock())) == lib.MGW_SCANNER_COMPLETE:
            power, envelope = sc.bins
            return power, envelope, int(c.counter)
