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
* :func:`scan_over_bus`: send the request, collect the bins (a repeated request with the same
  ScanId while bins are missing), time out with one line.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .acquire import AcquisitionReport, Candidate
from .errors import UsageError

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
    doc), each a mode or a harmonic line; with ``n_modes``, the strongest that many modes,
    the others reported as left out."""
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
    found_ = []
    for p in out[0:found[0]]:
        line = bool(p.line)
        found_.append(Candidate(float(p.freq_hz), math.nan, math.nan, float(p.contrast), float(p.envelope),
                                float(p.power), "harmonic" if line else "mode",
                                f"envelope {p.envelope:.2f} (a random-excited mode has about 1)" if line else ""))
    modes = [c for c in found_ if c.kind == "mode"]
    rejected = [c for c in found_ if c.kind != "mode"]
    if n_modes is not None and len(modes) > n_modes:
        keep = sorted(sorted(modes, key=lambda c: -c.power)[:n_modes], key=lambda c: c.freq_hz)
        rejected += [Candidate(c.freq_hz, c.damping, c.clarity, c.contrast, c.envelope, c.power, "limit",
                               f"not among the {n_modes} strongest") for c in modes if c not in keep]
        modes = keep
    return AcquisitionReport(fs, request.seconds, (request.lo_hz, request.hi_hz), tuple(modes),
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


def scan_over_bus(bus, request: ScanRequest, timeout: float, retry: float = 5.0, scan_id: int | None = None,
                  clock=time.monotonic, encoder=None) -> tuple[np.ndarray, np.ndarray]:
    """Ask the accelerator on ``bus`` for ``request`` and return (power, envelope) per bin.
    The request is repeated (same ScanId: no new scan, the same bins again) after ``retry``
    seconds without a new bin while bins are missing, the wait doubling (an accelerator
    that scans in software takes seconds; a repeat it reads after answering only sends the
    bins again, which the gateway then ignores); UsageError after ``timeout`` seconds, and for
    a bus that fails. ``scan_id`` None: a fresh one (an accelerator answers a ScanId it has
    answered before only for the same request). ``encoder`` (gateway.protocol.Encoder): the
    sender's, whose alive counters go on (a new one starts at 0, which an accelerator that
    has seen 0 last takes as a repeat and drops: the next try gets through)."""
    import can

    from .protocol import Decoder, Encoder

    if scan_id is None:
        scan_id = int(time.monotonic_ns() // 1000) % 16
    n = len(request.frequencies)
    power, envelope = np.full(n, np.nan), np.full(n, np.nan)
    have = np.zeros(n, dtype=bool)
    encoder, decoder = encoder or Encoder(), Decoder(clock=clock)
    start = clock()
    asked = None
    last_bin = start
    wait = retry
    while not have.all():
        now = clock()
        if now - start > timeout:
            got = int(have.sum())
            what = ("no ScanBin came" if got == 0 else f"{got} of {n} bins came")
            raise UsageError(f"the accelerator's scan: {what} within {timeout:g} s (the accelerator must "
                             "wait for its configuration with the requested seconds of raw samples at hand, "
                             "`emulate --input FILE` or `--from-bus` without --mode, and run at the gateway's "
                             "--fs: it ignores a request with a bin at or above its fs/2)")
        if asked is None or (now - max(asked, last_bin) > wait):
            try:
                bus.send(encoder.scan_request(scan_id, request.lo_hz, request.hi_hz, request.seconds))
            except can.CanError:
                pass  # the next try repeats it (a bus that is gone fails in recv below)
            if asked is not None:
                wait *= 2
            asked = now
        try:
            msg = bus.recv(0.05)
        except (can.CanError, OSError) as exc:
            raise UsageError(f"the bus failed during the accelerator's scan: {exc}") from None
        if msg is None:
            continue
        frame = decoder.decode(msg)
        if not frame.ok or frame.name != "ScanBin":
            continue
        k = int(frame.signals["Bin"])
        if k < n:
            power[k], envelope[k] = float(frame.signals["Power"]), float(frame.signals["Envelope"])
            have[k] = True
            last_bin = clock()
    return power, envelope
