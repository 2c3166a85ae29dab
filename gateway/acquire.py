"""Automatic mode acquisition: the structural modes of a response record found with no user
frequencies, and narrow harmonic lines (rotating machinery, mains) flagged as such instead of
being reported as modes with zero damping.

Output-only and single-channel: the structure is broadband-excited (ambient, a random shaker
force, turbulence) and measured with sensor noise. ``acquire(x, fs)`` returns an
:class:`AcquisitionReport` whose ``frequencies`` seed the trackers (``--mode auto``).

Algorithm (plain numpy; every size is bounded so that it ports to C without heap, see the end):

1. *Octave pyramid.* The first ``seconds`` of the record, centred, are low-pass filtered (a
   fixed 55-tap Blackman-windowed sinc, cut-off at the next level's Nyquist) and decimated by 2,
   level after level. Level ``L`` (rate ``r = fs / 2**L``) owns the band ``[0.1 r, 0.25 r]``
   (level 0: up to ``0.4 fs``) and sees it through a fixed 181-tap FIR band-pass
   ``[0.065 r, 0.3 r]``: every mode is identified where its pole angle is 0.2 pi .. 0.5 pi, with
   the same lag span in periods at every level, and without the much stronger, oversampled and
   unresolved lower modes (an FIR has zeros only: it moves no pole).
2. *Covariance-driven stochastic subspace identification (SSI-COV) per level.* Covariances
   ``R[k]``, ``k = 1 .. 2 I - 1`` (``I = BLOCK_ROWS``; lag 0 left out, where white sensor noise
   adds), weighted by an exponential lag window ``e^(-a k)`` (every pole moves inward by the same
   factor ``e^-a``, undone exactly afterwards: the poorly estimated long lags weigh less), in the
   ``I x I`` Hankel matrix ``H[i, j] = R[i + j + 1]``; one SVD ``H = U S V^T``; for each order
   ``n = 2, 4, .. MAX_ORDER``: ``O = U_n S_n^1/2``, ``A_n`` by least squares from
   ``O[1:] = O[:-1] A_n``, its eigenvalues ``mu`` -> ``lambda = r (ln mu + a)``, frequency
   ``|lambda| / 2 pi``, damping ``-Re(lambda) / |lambda|``.
3. *Stabilisation diagram.* A pole is stable when the order below has one within
   ``STABLE_FREQ`` (relative) in frequency and ``STABLE_DAMPING`` (relative) or
   ``STABLE_DAMPING_ABS`` in damping. Stable poles in the level's band are clustered by
   frequency (a gap over ``CLUSTER_GAP`` relative separates clusters; one pole per order, the
   nearest the median); a cluster stable at ``MIN_CLARITY`` of the orders or more is a
   candidate with the medians of its frequency and damping, and its *clarity* (that fraction).
4. *One line, one candidate.* The clearest candidates first, each absorbs the others within
   ``MERGE_WIDTHS`` half-power half-widths (the same mode on two levels). Then neighbours in
   frequency with no *valley* between them (the lowest point of the smoothed spectrum between
   them over the lower of their peaks above ``VALLEY_MAX``) are one line: a mode split in two
   poles by a short record's spectral ripple, or a bump on a stronger mode's flank; the line
   with the higher peak stays. Two real modes have a valley (the chain's pair 7 % apart:
   0.04-0.2; splits and flank bumps: 0.7-1.3). A line that absorbed one of a comparable peak
   (``SPLIT_PEAKS``: the two halves of a split mode) takes as its frequency the top of the
   spectrum, smoothed by its half-power half-width, over the span of both.
5. *Contrast.* A candidate's peak (the Hann periodogram of the whole record, smoothed by a
   Gaussian of half its half-power half-width, at least ``CONTRAST_BINS / T``) over its
   background: the spectrum's floor (a low quantile over an octave either side) plus the modal
   spectra of the other candidates. A mode needs ``MIN_CONTRAST``; noise poles on a flat floor
   have about 1.
6. *Harmonic test.* A sinusoid added to the response is an undamped pole that the
   stabilisation finds extremely clearly. Its band is isolated by a complex Gaussian band-pass
   (std ``max(zeta f, LINE_BW / T)``, and once more at least ``WANDER_BW f`` wide for a line whose
   speed wanders) and of the output ``z`` the *envelope statistic*
   ``g = var(|z|^2) / mean(|z|^2)^2`` is taken: 1 for a random-excited mode (``z`` complex
   Gaussian, ``|z|^2`` exponential), 0 for a constant-amplitude line (``(2 q + 1) / (q + 1)^2``
   for a line ``q`` times the random power in the band). Harmonic: ``g < HARMONIC_ENVELOPE``, or
   ``|zeta| < HARMONIC_DAMPING`` with ``g < UNCLEAR_ENVELOPE``. (Lines measure ``g`` <= 0.1 and
   ``|zeta|`` <= 0.2 %; modes ``g`` >= 0.3 in the 120 s records of the chain.)
7. *Selection.* Damping below ``-HARMONIC_DAMPING`` (growing) or above ``MAX_DAMPING``: rejected.
   ``n_modes`` keeps the strongest (modal power, ``pi`` x peak x half-width).

Record length: a mode is acquired reliably when the record holds some 50 decay time constants
of it, ``zeta 2 pi f T >= 50`` (the chain's 3.5 Hz, 2 % mode: 120 s, the default). Shorter
records give the split poles and flank bumps of step 4 more often than the tests can remove.

A C port needs (no heap; sizes fixed at compile time): the record (``N`` samples) and a second
buffer of ``N`` for the filtered level; the fixed filter taps; ``2 I`` covariances per level
(``O(N I)`` multiply-adds); the ``I x I`` SVD (one-sided Jacobi, ``2 I^2`` doubles), the least
squares ``(I - 1) x n`` (Householder QR) and the eigenvalues of a real ``n x n`` matrix
(Hessenberg reduction and shifted QR), ``n <= MAX_ORDER``; the poles of one level
(``(MAX_ORDER / 2)^2`` pairs) and a table of ``MAX_CANDIDATES``; one real FFT of the record for
the periodogram (in place, ``N`` a power of two or a mixed-radix plan) and, per candidate, two
complex FFTs of one level's ``2 N / 2**L`` points for the envelope test.

Errors (bad samples, too short a record, a band outside ``[0, fs/2)``) raise
:class:`~gateway.errors.UsageError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import UsageError

# ----------------------------------------------------------------------------- settings
#: Seconds of response used by default (the record's first seconds).
DEFAULT_SECONDS = 120.0
#: The lowest frequency searched has this many cycles in the record.
MIN_CYCLES = 100.0
#: Block rows of the Hankel matrix (BLOCK_ROWS x BLOCK_ROWS) and highest model order.
BLOCK_ROWS = 40
MAX_ORDER = 24
#: Exponential lag window e^(-LAG_TAPER k / (2 BLOCK_ROWS)) on the covariances.
LAG_TAPER = 1.5
#: A level's own band, as fractions of its rate (level 0 reaches LEVEL_TOP), and the margin
#: by which its clusters may reach past it (a mode at a boundary is seen by both levels).
LEVEL_LO, LEVEL_HI, LEVEL_TOP = 0.1, 0.25, 0.4
LEVEL_MARGIN = 0.97, 1.03
#: Decimation low-pass taps; band-pass taps and edges (fractions of the level's rate).
DECIMATION_TAPS = 55
BAND_TAPS = 181
BAND_EDGES = 0.065, 0.3
BAND_TOP = 0.45
#: A level needs this many samples.
MIN_LEVEL_SAMPLES = 10 * BLOCK_ROWS + BAND_TAPS
#: Stabilisation: frequency change (relative), damping change (relative, or absolute).
STABLE_FREQ = 0.01
STABLE_DAMPING = 0.4
STABLE_DAMPING_ABS = 0.004
#: Clustering gap (relative) and the least clarity of a candidate.
CLUSTER_GAP = 0.01
MIN_CLARITY = 0.3
#: Duplicates: within MERGE_WIDTHS half-power half-widths (or MERGE_REL relative); clarities
#: within CLARITY_TIE are a tie, broken by the nearness to the level's band centre.
MERGE_WIDTHS = 2.0
MERGE_REL = 0.01
CLARITY_TIE = 0.1
#: Valley test: points searched between two lines, the highest valley of two separate lines.
VALLEY_POINTS = 23
VALLEY_MAX = 0.5
#: Two merged poles with peaks within this ratio are the halves of one split mode.
SPLIT_PEAKS = 0.5
#: Contrast: smoothing in half-power half-widths and at least in bins (1 / T), the floor's
#: quantile and reach in octaves either side, the least contrast of a mode.
CONTRAST_SMOOTHING = 0.5
CONTRAST_BINS = 4.0
FLOOR_QUANTILE = 0.2
FLOOR_OCTAVES = 1.0
MIN_CONTRAST = 3.0
#: Harmonic test: narrowest band (in 1 / T), relative band of a wandering line, thresholds.
LINE_BW = 2.0
WANDER_BW = 0.005
HARMONIC_ENVELOPE = 0.15
HARMONIC_DAMPING = 0.002
UNCLEAR_ENVELOPE = 0.6
#: Largest damping ratio of a mode.
MAX_DAMPING = 0.2
#: Candidates kept at most (the clearest).
MAX_CANDIDATES = 64

KINDS = ("mode", "harmonic", "weak", "damping", "limit")


# ----------------------------------------------------------------------------- report
@dataclass(frozen=True)
class Candidate:
    """One line found in the response.

    ``kind``: ``"mode"``; ``"harmonic"`` (a narrow line: a sinusoid in the response);
    ``"weak"`` (no clear peak above the floor and the other lines' flanks); ``"damping"``
    (negative, or above ``MAX_DAMPING``); ``"limit"`` (a mode left out by ``n_modes``).
    """

    freq_hz: float
    damping: float
    #: Fraction of the model orders at which the pole is present and stable (0..1).
    clarity: float
    #: Peak over the floor plus the other lines' flanks (a power ratio; a mode needs 3).
    contrast: float
    #: Envelope statistic of the band-passed response: ~1 random-excited mode, ~0 a line.
    envelope: float
    #: Modal power, pi x peak PSD x half-power half-width (signal units squared).
    power: float
    kind: str
    reason: str = ""


@dataclass(frozen=True)
class AcquisitionReport:
    """What :func:`acquire` found: ``modes`` and ``rejected``, each by frequency."""

    fs: float
    seconds: float
    band: tuple
    modes: tuple
    rejected: tuple

    @property
    def frequencies(self) -> list:
        """The modes' frequencies (Hz), to seed the trackers."""
        return [m.freq_hz for m in self.modes]

    @property
    def harmonics(self) -> tuple:
        """The lines flagged as harmonics."""
        return tuple(c for c in self.rejected if c.kind == "harmonic")

    def lines(self, weak: bool = False) -> list:
        """A readable summary, one line per mode and rejected line (``weak`` ones only on
        request: they are the stabilisation's noise)."""
        n_weak = sum(c.kind == "weak" for c in self.rejected)
        out = [f"acquisition: {self.seconds:g} s at {self.fs:g} Hz, {self.band[0]:.3g}.."
               f"{self.band[1]:.3g} Hz: {len(self.modes)} mode{'' if len(self.modes) == 1 else 's'}"
               f", {len(self.harmonics)} harmonic, {len(self.rejected)} rejected"]
        for k, m in enumerate(self.modes):
            out.append(f"  mode {k}: {m.freq_hz:.4f} Hz, damping {100 * m.damping:.2f} %, "
                       f"clarity {m.clarity:.2f}, contrast {m.contrast:.1f}, envelope "
                       f"{m.envelope:.2f}")
        for c in self.rejected:
            if c.kind == "weak" and not weak:
                continue
            out.append(f"  {c.kind}: {c.freq_hz:.4f} Hz, damping {100 * c.damping:.3f} %, "
                       f"clarity {c.clarity:.2f}, contrast {c.contrast:.1f}, envelope "
                       f"{c.envelope:.2f}: {c.reason}")
        if n_weak and not weak:
            out.append(f"  ({n_weak} weak line{'' if n_weak == 1 else 's'} not shown)")
        return out


# ----------------------------------------------------------------------------- input checks
def _number(value, what: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise UsageError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise UsageError(f"{what} must be finite, got {value!r}")
    return number


def _checked(x, fs, n_modes, band, seconds):
    """``(samples, fs, (lo, hi))`` or :class:`UsageError`."""
    fs = _number(fs, "sampling rate")
    if fs <= 0:
        raise UsageError(f"sampling rate must be positive, got {fs!r} Hz")
    x = np.asarray(x)
    if x.dtype.kind == "c":
        raise UsageError("acquisition needs a real signal, got complex samples")
    if x.dtype.kind not in "biuf":
        raise UsageError(f"acquisition needs numeric samples, got dtype {x.dtype}")
    if x.ndim != 1:
        raise UsageError(f"acquisition needs one channel (a 1-D signal), got shape {x.shape}")
    seconds = DEFAULT_SECONDS if seconds is None else _number(seconds, "seconds")
    if seconds <= 0:
        raise UsageError(f"seconds must be positive, got {seconds!r}")
    if n_modes is not None and (isinstance(n_modes, bool) or
                                not isinstance(n_modes, (int, np.integer)) or n_modes < 1):
        raise UsageError(f"n_modes must be a positive integer, got {n_modes!r}")
    n = min(x.size, int(round(seconds * fs)))
    x = x[:n].astype(float)
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        raise UsageError(f"acquisition needs finite samples; sample {bad[0]} is {x[bad[0]]!r}")
    top = LEVEL_TOP * fs
    if band is None:
        lo, hi = 0.0, top
    else:
        try:
            lo, hi = band
        except (TypeError, ValueError):
            raise UsageError(f"band must be two frequencies (lo, hi) in Hz, got {band!r}") from None
        lo, hi = _number(lo, "band's lower edge"), _number(hi, "band's upper edge")
        if lo < 0 or hi <= lo:
            raise UsageError(f"band must satisfy 0 <= lo < hi, got {lo:g}..{hi:g} Hz")
        if hi >= fs / 2:
            raise UsageError(f"band {lo:g}..{hi:g} Hz reaches the Nyquist frequency "
                             f"{fs / 2:g} Hz (fs {fs:g} Hz)")
        if lo >= top:
            raise UsageError(f"band {lo:g}..{hi:g} Hz starts above {top:g} Hz ({LEVEL_TOP:g} fs),"
                             f" the highest frequency acquisition resolves")
        hi = min(hi, top)
    duration = n / fs
    f_min = MIN_CYCLES / duration if n else math.inf
    if n < MIN_LEVEL_SAMPLES or f_min >= hi:
        raise UsageError(
            f"record too short for acquisition: {n} samples ({duration:g} s at {fs:g} Hz); it "
            f"needs {MIN_LEVEL_SAMPLES} samples or more and {MIN_CYCLES:g} cycles of the lowest "
            f"frequency searched (below {hi:g} Hz: {MIN_CYCLES / hi:g} s or more)")
    if np.ptp(x) == 0:
        raise UsageError("acquisition needs a varying signal; the record is constant")
    return x, fs, (max(lo, f_min), hi)


# ----------------------------------------------------------------------------- pyramid
def _lowpass_taps(cutoff: float, taps: int) -> np.ndarray:
    """Blackman-windowed sinc low-pass, ``cutoff`` in cycles per sample, unit DC gain."""
    k = np.arange(taps) - (taps - 1) / 2
    h = 2 * cutoff * np.sinc(2 * cutoff * k) * np.blackman(taps)
    return h / h.sum()


_DECIMATION = _lowpass_taps(0.25, DECIMATION_TAPS)
_BANDPASS = (_lowpass_taps(BAND_TOP, BAND_TAPS) - _lowpass_taps(BAND_EDGES[0], BAND_TAPS),
             _lowpass_taps(BAND_EDGES[1], BAND_TAPS) - _lowpass_taps(BAND_EDGES[0], BAND_TAPS))


def _decimate(y: np.ndarray) -> np.ndarray:
    """Low-pass (cut-off at a quarter of the rate) and keep every second sample."""
    return np.convolve(y, _DECIMATION, mode="valid")[::2]


def _own_band(level: int, rate: float) -> tuple:
    return LEVEL_LO * rate, (LEVEL_TOP if level == 0 else LEVEL_HI) * rate


def _centrality(c) -> float:
    """Distance of a candidate from its level's band centre, in octaves."""
    lo, hi = _own_band(c["level"], c["rate"])
    return abs(math.log2(c["f"] / math.sqrt(lo * hi)))


# ----------------------------------------------------------------------------- SSI-COV
def _ssi_poles(y: np.ndarray, rate: float) -> list:
    """Per model order 2, 4, .. MAX_ORDER: ``(freq_hz, damping)`` arrays of its poles."""
    i = BLOCK_ROWS
    size = 1 << int(math.ceil(math.log2(2 * y.size)))
    spec = np.fft.rfft(y, size)
    alpha = LAG_TAPER / (2 * i)
    r = np.fft.irfft(spec * np.conj(spec), size)[: 2 * i + 1] / y.size
    r *= np.exp(-alpha * np.arange(2 * i + 1))
    u, s, _ = np.linalg.svd(r[1 + np.add.outer(np.arange(i), np.arange(i))])
    out = []
    for n in range(2, MAX_ORDER + 1, 2):
        obs = u[:, :n] * np.sqrt(s[:n])
        a = np.linalg.lstsq(obs[:-1], obs[1:], rcond=None)[0]
        mu = np.linalg.eigvals(a)
        mu = mu[(mu.imag > 0) & (np.abs(mu) > 0)]
        lam = (np.log(mu) + alpha) * rate
        out.append((np.abs(lam) / (2 * math.pi), -lam.real / np.abs(lam)))
    return out


def _stable(poles) -> list:
    """Per order: which of its poles have a pole of the order below close in frequency and
    damping (none for the lowest order)."""
    masks = [np.zeros(poles[0][0].size, dtype=bool)]
    for (f, z), (fp, zp) in zip(poles[1:], poles[:-1]):
        if f.size == 0 or fp.size == 0:
            masks.append(np.zeros(f.size, dtype=bool))
            continue
        df = np.abs(f[:, None] - fp[None, :]) / f[:, None]
        j = np.argmin(df, axis=1)
        near = df[np.arange(f.size), j] <= STABLE_FREQ
        dz = np.abs(z - zp[j])
        masks.append(near & (dz <= np.maximum(STABLE_DAMPING * np.abs(z), STABLE_DAMPING_ABS)))
    return masks


def _clusters(poles, masks, lo: float, hi: float) -> list:
    """Clusters of the stable poles in [lo, hi): ``(freq, damping, clarity)`` each."""
    orders, fs_, zs = [], [], []
    for k, ((f, z), m) in enumerate(zip(poles, masks)):
        sel = m & (f >= lo) & (f < hi) & (np.abs(z) < 1.0)
        orders += [k] * int(sel.sum())
        fs_ += f[sel].tolist()
        zs += z[sel].tolist()
    if not fs_:
        return []
    idx = np.argsort(fs_)
    orders, fs_, zs = np.array(orders)[idx], np.array(fs_)[idx], np.array(zs)[idx]
    out = []
    breaks = np.flatnonzero(np.diff(fs_) / fs_[1:] > CLUSTER_GAP) + 1
    for part in np.split(np.arange(fs_.size), breaks):
        median = np.median(fs_[part])
        best = {}
        for p in part:
            if orders[p] not in best or abs(fs_[p] - median) < abs(fs_[best[orders[p]]] - median):
                best[orders[p]] = p
        pick = np.array(list(best.values()))
        out.append((float(np.median(fs_[pick])), float(np.median(zs[pick])),
                    pick.size / len(poles)))
    return out


# ----------------------------------------------------------------------------- spectra
class _Spectrum:
    """A record in the frequency domain: its Hann-windowed periodogram (smoothed values and a
    floor) and, on demand, band-passed analytic signals."""

    def __init__(self, y: np.ndarray, rate: float):
        self.y, self.n, self.rate = y, y.size, rate
        self._pgram = self._spec = None

    def _periodogram(self) -> np.ndarray:
        if self._pgram is None:
            w = np.hanning(self.n)
            # one-sided PSD (units^2 / Hz)
            spec = np.fft.rfft(self.y * w)
            self._pgram = 2 * np.abs(spec) ** 2 / (np.sum(w * w) * self.rate)
            self.pos = np.arange(self._pgram.size) * self.rate / self.n
        return self._pgram

    def smoothed(self, f: float, sigma: float) -> float:
        """The periodogram averaged under a Gaussian of std ``sigma`` (>= 1.5 bins) at ``f``."""
        pgram = self._periodogram()
        sigma = max(sigma, 1.5 * self.rate / self.n)
        lo, hi = np.searchsorted(self.pos, (f - 4 * sigma, f + 4 * sigma))
        if hi <= lo:
            return 0.0
        w = np.exp(-0.5 * ((self.pos[lo:hi] - f) / sigma) ** 2)
        return float(np.dot(w, pgram[lo:hi]) / w.sum())

    def floor(self, f: float) -> float:
        """The broadband floor near ``f``: the FLOOR_QUANTILE quantile of the periodogram over
        FLOOR_OCTAVES either side, as the mean of an exponential variable with that quantile (a
        lower envelope: the noise and the lowest flanks, not the peaks)."""
        pgram = self._periodogram()
        r = 2.0 ** FLOOR_OCTAVES
        lo, hi = np.searchsorted(self.pos, (f / r, f * r))
        if hi <= lo:
            return 0.0
        return float(np.quantile(pgram[lo:hi], FLOOR_QUANTILE)) / -math.log(1 - FLOOR_QUANTILE)

    def band(self, f: float, sigma: float) -> np.ndarray:
        """The record through a complex Gaussian band-pass at ``f`` (power response of std
        ``sigma``), the filter's transients at both ends cut off."""
        if self._spec is None:
            nfft = 1 << int(math.ceil(math.log2(2 * self.n)))
            self._spec = np.fft.fft(self.y, nfft)
            self.freq = np.fft.fftfreq(nfft, 1.0 / self.rate)
        z = np.fft.ifft(self._spec * np.exp(-0.25 * ((self.freq - f) / sigma) ** 2))[: self.n]
        sigma_t = 1.0 / (2 * math.pi * sigma * math.sqrt(2))  # the filter's impulse response
        edge = min(int(math.ceil(3 * sigma_t * self.rate)), self.n // 4)
        return z[edge: self.n - edge]


def _half_width(c, duration: float) -> float:
    """Half-power half-width of a candidate, at least the record's resolution 1 / T."""
    return max(abs(c["z"]) * c["f"], 1.0 / duration)


def _shape(nu, f: float, zeta: float):
    """Unit-peak power spectrum of a mode (one degree of freedom, displacement) at ``nu``."""
    u = np.asarray(nu) / f
    d = 2 * zeta
    return d * d / ((1 - u * u) ** 2 + (d * u) ** 2)


def _valley(a, b, whole, duration: float) -> float:
    """Lowest point of the smoothed spectrum between lines ``a`` < ``b`` over the lower of
    their peaks (smoothing: half the narrower half-width, at least CONTRAST_BINS / T)."""
    hw = max(min(abs(a["z"]) * a["f"], abs(b["z"]) * b["f"]), 1.0 / duration)
    sigma = max(CONTRAST_SMOOTHING * hw, CONTRAST_BINS / duration)
    top = min(whole.smoothed(a["f"], sigma), whole.smoothed(b["f"], sigma))
    grid = np.linspace(a["f"], b["f"], VALLEY_POINTS + 2)[1:-1]
    low = min(whole.smoothed(g, sigma) for g in grid)
    return low / top if top > 0 else math.inf


def _one_per_line(cands, whole, duration: float) -> list:
    """Step 4 of the module docstring: duplicates, then neighbours with no valley between.

    A line that absorbed one with a peak at least SPLIT_PEAKS times its own (a duplicate of its
    own level, or a neighbour with no valley: the halves of a split mode) takes as its frequency
    the top of the spectrum, smoothed by its half-power half-width, over the span of both (half
    a half-width beyond)."""
    sigma = CONTRAST_BINS / duration
    for c in cands:
        c["top"] = whole.smoothed(c["f"], sigma)
    kept = []
    for c in sorted(cands, key=lambda c: (-round(c["clarity"] / CLARITY_TIE), _centrality(c))):
        for k in kept:
            width = max(abs(k["z"]) * k["f"], abs(c["z"]) * c["f"], MERGE_REL * k["f"])
            if abs(c["f"] - k["f"]) <= MERGE_WIDTHS * width:
                if c["level"] == k["level"] and c["top"] >= SPLIT_PEAKS * k["top"]:
                    k["span"] = (min(k["span"][0], c["f"]), max(k["span"][1], c["f"]))
                break
        else:
            kept.append(dict(c, span=(c["f"], c["f"])))
    kept = sorted(kept[:MAX_CANDIDATES], key=lambda c: c["f"])
    i = 0
    while i < len(kept) - 1:
        a, b = kept[i], kept[i + 1]
        if _valley(a, b, whole, duration) <= VALLEY_MAX:
            i += 1
            continue
        keep, other = (a, b) if a["top"] >= b["top"] else (b, a)
        keep = dict(keep)
        if other["top"] >= SPLIT_PEAKS * keep["top"]:
            keep["span"] = (min(a["span"][0], b["span"][0]), max(a["span"][1], b["span"][1]))
        kept[i:i + 2] = [keep]
        i = max(i - 1, 0)
    for k in kept:
        if k["span"][1] > k["span"][0]:
            hw = _half_width(k, duration)
            grid = np.linspace(k["span"][0] - hw / 2, k["span"][1] + hw / 2, VALLEY_POINTS + 2)
            k["f"] = float(grid[np.argmax([whole.smoothed(g, hw) for g in grid])])
    return kept


def _contrasts(cands, whole, duration: float) -> None:
    """Set each candidate's ``peak``, ``contrast`` and ``power`` (step 5)."""
    for c in cands:
        hw = _half_width(c, duration)
        c["peak"] = whole.smoothed(c["f"], max(CONTRAST_SMOOTHING * hw, CONTRAST_BINS / duration))
        c["floor"] = whole.floor(c["f"])
        c["power"] = math.pi * c["peak"] * hw
    for c in cands:
        back = c["floor"]
        for o in cands:
            if o is not c:
                zo = max(abs(o["z"]), 1.0 / (duration * o["f"]))
                back += max(o["peak"] - o["floor"], 0.0) * float(_shape(c["f"], o["f"], zo))
        c["contrast"] = c["peak"] / back if back > 0 else math.inf


def _envelope(z: np.ndarray) -> float:
    """var(|z|^2) / mean(|z|^2)^2: 1 for complex Gaussian z, 0 for a constant amplitude."""
    p = np.abs(z) ** 2
    mean = p.mean()
    return float(p.var() / mean ** 2) if mean > 0 else 1.0


def _classify(c, duration: float) -> tuple:
    f, z = c["f"], c["z"]
    sigma = max(abs(z) * f, LINE_BW / duration)
    sp = c["sp"]
    g = min(_envelope(sp.band(f, sigma)), _envelope(sp.band(f, max(sigma, WANDER_BW * f))))
    c["envelope"] = g
    if c["contrast"] < MIN_CONTRAST:
        return "weak", (f"no clear peak: {c['contrast']:.1f} times the floor and the other "
                        f"lines' flanks (a mode needs {MIN_CONTRAST:g})")
    if g < HARMONIC_ENVELOPE or (abs(z) < HARMONIC_DAMPING and g < UNCLEAR_ENVELOPE):
        return "harmonic", (f"narrow line of constant amplitude: envelope statistic {g:.2f} "
                            f"(a random-excited mode has about 1), damping {100 * z:.3f} %")
    if z < -HARMONIC_DAMPING:
        return "damping", f"negative damping {100 * z:.2f} % (growing)"
    if z > MAX_DAMPING:
        return "damping", f"damping {100 * z:.1f} % above {100 * MAX_DAMPING:g} %"
    return "mode", ""


# ----------------------------------------------------------------------------- acquisition
def acquire(x, fs, n_modes=None, band=None, seconds=None) -> AcquisitionReport:
    """Find the structural modes in the first ``seconds`` (default 120) of ``x`` (at ``fs`` Hz).

    ``band`` ``(lo, hi)`` Hz restricts the search (default: ``MIN_CYCLES / seconds`` up to
    ``0.4 fs``); ``n_modes`` keeps the strongest ``n_modes`` modes (the others are rejected
    with kind ``"limit"``). Raises :class:`UsageError` for bad input.
    """
    y, fs, (lo, hi) = _checked(x, fs, n_modes, band, seconds)
    duration = y.size / fs
    y = y - y.mean()
    whole = _Spectrum(y, fs)
    cands = []
    rate, level = fs, 0
    while True:
        own_lo, own_hi = _own_band(level, rate)
        last = own_lo <= lo or y.size // 2 < MIN_LEVEL_SAMPLES
        if own_lo * LEVEL_MARGIN[0] < hi and own_hi * LEVEL_MARGIN[1] > lo:
            c_lo = lo if last else max(lo, own_lo * LEVEL_MARGIN[0])
            c_hi = min(hi, own_hi * (LEVEL_MARGIN[1] if level else 1.0))
            bp = np.convolve(y, _BANDPASS[0 if level == 0 else 1], mode="valid")
            poles = _ssi_poles(bp, rate)
            sp = _Spectrum(bp, rate)
            for f, z, clarity in _clusters(poles, _stable(poles), c_lo, c_hi):
                if clarity >= MIN_CLARITY:
                    cands.append(dict(f=f, z=z, clarity=clarity, level=level, rate=rate, sp=sp))
        if last:
            break
        y = _decimate(y)
        rate, level = rate / 2, level + 1

    cands = _one_per_line(cands, whole, duration)
    _contrasts(cands, whole, duration)
    found = []
    for c in cands:
        kind, reason = _classify(c, duration)
        found.append(Candidate(c["f"], c["z"], c["clarity"], c["contrast"], c["envelope"],
                               c["power"], kind, reason))
    modes = [c for c in found if c.kind == "mode"]
    rejected = [c for c in found if c.kind != "mode"]
    if n_modes is not None and len(modes) > n_modes:
        strongest = sorted(modes, key=lambda c: -c.power)[:n_modes]
        rejected += [Candidate(c.freq_hz, c.damping, c.clarity, c.contrast, c.envelope, c.power,
                               "limit", f"beyond the {n_modes} strongest mode"
                               f"{'' if n_modes == 1 else 's'}")
                     for c in modes if c not in strongest]
        modes = strongest
    return AcquisitionReport(fs, duration, (lo, hi), tuple(sorted(modes, key=lambda c: c.freq_hz)),
                             tuple(sorted(rejected, key=lambda c: c.freq_hz)))


__all__ = ["AcquisitionReport", "Candidate", "KINDS", "acquire"]
