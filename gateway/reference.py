"""The tracking algorithm in plain numpy, written to be read; the C kernel computes the same.

Per mode, at the input rate fs:

1. *Wavelet filter.* The real part of PyWavelets' complex Morlet ``cmorB-1.0`` at scale
   fs / fw, with B = 2 (cycles / 2 pi)^2, truncated at 3 envelope standard deviations and
   normalised to unit gain at fw. It is evaluated only every D-th input (decimation to about
   ``samples_per_period`` samples per period), so it costs len / D multiply-adds per input.
2. *AR(2) estimator* on the decimated output y: y[m] = th1 y[m-1] + th2 y[m-2] + e[m]. The
   residual e is a moving average of order q (filter length plus decimation, in decimated
   samples), which biases least squares (``ls``, the paper's estimator). Instrumental variables
   (``riv``, the default) use z[m] = (y[m-q-1], y[m-q-2]), uncorrelated with e[m]. Both keep the
   exponentially weighted sums R = sum w z phi^T, r = sum w z y and solve th = R^-1 r.
3. *Bounds.* LS: sigma^2 R^-1 W2/W1. RIV: the sandwich R^-1 Omega R^-T W2/W1 with Omega the
   long-run covariance of the scores z e truncated at lag q. Then J P J^T with J by central
   differences of (th1, th2) -> (f, zeta).
4. *Adaptation.* When |f - fw| > tolerance fw (and more than 3 sigma_f), a filter at f runs in
   parallel with the old one until it has q + 3 outputs; then its outputs replace the
   estimator's history and the estimation carries on without restarting.
"""

from __future__ import annotations

import math

import numpy as np

from .config import ESTIMATORS, INVALID_MASK, SPP_MAX, SPP_MIN, STATUS_BITS, TrackerConfig
from .estimates import ESTIMATE_DTYPE

MAX_TAPS = 4096  # the kernel's MGW_MAX_TAPS
MAX_HIST = 512  # the extension's MGW_MAX_HIST (gateway/_build.py's HOST_LIMITS)
SUPPORT = 3.0
WARMUP_FRACTION = 0.25
SINGULAR_EPS = 1e-10
TINY = 1e-200
SILENCE_RATIO = 1e-4
FAST_MEMORY_FACTOR = 8.0
HUGE = 1e60
GUIDE_SHORT_FACTOR = 4.0  # the short guide forgets this many times faster than the estimator
RETUNE_FLOOR_K = 7.0  # a retune needs a drift of this many noise floors (see Mode._maybe_start_retune)
REACQUIRE_K = 7.0  # a re-acquisition: the short guide this many of its floors outside the band ...
REACQUIRE_PERSIST = 0.125  # ... for this many memories in a row
REACQUIRE_KEEP = 0.125  # a re-acquisition keeps this many memories' weight of the old statistics
FOLLOW_UPS = 3  # then up to this many retunes ...
FOLLOW_UP_K = 3.0  # ... need only this many floors, until the guide is inside the tolerance
DAMPING_MEMORIES = 16.0  # the noise floor's damping is the mean over this many memories ...
DAMPING_MIN = 0.01  # ... and at least this
DAMPING_PRIOR = 0.02  # a typical structural damping ratio, until the mean has its data
DRIFT_MEMORY_FRACTION = 0.5  # memory while the mode drifts (one memory after each retune)
RESCAN_STEP = 0.02  # re-acquisition scan (mgw_rescan.h): filters every 2 % ...
RESCAN_BACK = 0.97  # ... from 3 % short of the guide's target ...
RESCAN_SPAN = 1.45  # ... to 45 % beyond it, away from the old centre ...
RESCAN_MEMORIES = 0.5  # ... over the last half memory; the peak refined by least squares ...
RESCAN_REFINE = 0.1  # ... kept within 10 % of it
RESCAN_MAX_BINS = 32
LAG_ONSET = 2.0  # slope of the frequency's sigma in the lag beyond the covariance's sigma (MGW_LAG_ONSET)

ST = STATUS_BITS
RIV, LS = ESTIMATORS["riv"], ESTIMATORS["ls"]


# ----------------------------------------------------------------------------- wavelet
def wavelet_bandwidth(cycles: float) -> float:
    """PyWavelets' B of ``cmorB-1.0`` whose envelope std is cycles / (2 pi fw)."""
    c = cycles / (2.0 * math.pi)
    return 2.0 * c * c


def wavelet_half_length(fs: float, fw: float, cycles: float) -> int:
    sigma = cycles * fs / (2.0 * math.pi * fw)
    return max(1, int(math.ceil(SUPPORT * sigma)))


def wavelet_taps(fs: float, fw: float, cycles: float) -> np.ndarray:
    """Real part of psi(k / s), k = -K..K, s = fs / fw, normalised to unit gain at fw."""
    half = wavelet_half_length(fs, fw, cycles)
    b = wavelet_bandwidth(cycles)
    u = [(i - half) * fw / fs for i in range(2 * half + 1)]
    # math.exp / math.cos (the C library) rather than numpy's vector versions: same last bits as C.
    env = np.array([math.exp(-x * x / b) for x in u])
    carrier = np.array([math.cos(2.0 * math.pi * x) for x in u])
    gain = 0.0
    for e, c in zip(env, carrier):
        gain += e * c * c
    return env * carrier / gain


def fir_output(taps: np.ndarray, window: np.ndarray) -> float:
    """Taps against the newest len(taps) samples of ``window``.

    Summed in eight interleaved partial sums, then pairwise, exactly as the kernel's
    ``mgw_wavelet_apply`` does, so that both give the same bits.
    """
    n = len(taps)
    pad = (-n) % 8
    prod = np.concatenate([taps * window[len(window) - n :], np.zeros(pad)])
    acc = np.zeros(8)
    for row in prod.reshape(-1, 8):
        acc += row
    return float(((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7])))


# ----------------------------------------------------------------------------- AR(2)
def ma_order(fs: float, fw: float, cycles: float, decim: int) -> int:
    """Residual MA order q, in decimated samples, of the AR(2) model on a filter at fw.

    A(q) y_f = h * (plant MA(2) + A v) has order len + 1 at fs; decimating by D multiplies it
    by a polynomial of order 2 (D - 1): len + 2 D - 1 input samples, rounded up.
    """
    n = 2 * wavelet_half_length(fs, fw, cycles) + 1
    return (n + 2 * decim - 1 + decim - 1) // decim


def history_needed(method: int, q: int) -> int:
    return 2 if method == LS else q + 3


class AR2:
    """Exponentially weighted AR(2) fit (RIV or LS) in information form.

    The 2 x 2 algebra is written out in scalars, in the kernel's order of operations, so that
    the reference and the C kernel can be compared to the last bits.
    """

    def __init__(self, method: int, lam: float, q: int, theta0):
        self.method, self.lam, self.q = method, lam, q
        self.fast_lam = math.exp(math.log(lam) * FAST_MEMORY_FACTOR)
        self.short_lam = math.exp(math.log(lam) * GUIDE_SHORT_FACTOR)
        self.hist: list[float] = []  # previous samples, oldest first
        self.theta = [float(theta0[0]), float(theta0[1])]
        self.cov = [0.0, 0.0, 0.0]  # (11, 12, 22)
        self.flush()

    def flush(self) -> None:
        self.R = [0.0, 0.0, 0.0, 0.0]  # sum w z phi^T, row major
        self.r = [0.0, 0.0]  # sum w z y
        self.g0 = [0.0, 0.0, 0.0]  # sum w s s^T (11, 12, 22), s = z e
        self.g1 = [0.0, 0.0, 0.0, 0.0]  # sum w s u^T, u = sum of the q previous scores
        self.yy = self.ee = self.w1 = self.w2 = 0.0
        self.fast = 0.0  # short-term power of y (memory / FAST_MEMORY_FACTOR)
        self.G = [0.0, 0.0, 0.0]  # least-squares guide: sum w phi phi^T (11, 12, 22)
        self.gr = [0.0, 0.0]  # sum w phi y
        self.Gs = [0.0, 0.0, 0.0]  # the same with the short guide's forgetting
        self.grs = [0.0, 0.0]
        self.guide = self.guide_short = None  # cos of each guide's pole angle, or None
        self.scores: list[tuple[float, float]] = []
        self.updates = 0

    def past(self, k: int) -> float:
        return self.hist[-k]

    def set_history(self, hist, q: int) -> None:
        self.hist = list(hist)[-MAX_HIST:]
        self.q = q

    def _push(self, y: float) -> None:
        self.hist.append(y)
        del self.hist[:-MAX_HIST]

    def update(self, y: float) -> int:
        lam, R, r = self.lam, self.R, self.r
        if len(self.hist) < history_needed(self.method, self.q):
            self._push(y)
            return ST["warmup"]
        phi = (self.past(1), self.past(2))
        z = phi if self.method == LS else (self.past(self.q + 1), self.past(self.q + 2))
        R[0] = lam * R[0] + z[0] * phi[0]
        R[1] = lam * R[1] + z[0] * phi[1]
        R[2] = lam * R[2] + z[1] * phi[0]
        R[3] = lam * R[3] + z[1] * phi[1]
        r[0] = lam * r[0] + z[0] * y
        r[1] = lam * r[1] + z[1] * y
        G, gr, Gs, grs, ls = self.G, self.gr, self.Gs, self.grs, self.short_lam
        G[0] = lam * G[0] + phi[0] * phi[0]
        G[1] = lam * G[1] + phi[0] * phi[1]
        G[2] = lam * G[2] + phi[1] * phi[1]
        gr[0] = lam * gr[0] + phi[0] * y
        gr[1] = lam * gr[1] + phi[1] * y
        Gs[0] = ls * Gs[0] + phi[0] * phi[0]
        Gs[1] = ls * Gs[1] + phi[0] * phi[1]
        Gs[2] = ls * Gs[2] + phi[1] * phi[1]
        grs[0] = ls * grs[0] + phi[0] * y
        grs[1] = ls * grs[1] + phi[1] * y
        self.yy = lam * self.yy + y * y
        self.fast = self.fast_lam * self.fast + (1.0 - self.fast_lam) * (y * y)
        self.w1 = lam * self.w1 + 1.0
        self.w2 = lam * lam * self.w2 + 1.0
        self.updates += 1
        total = self.yy + self.ee + R[0] + R[1] + R[2] + R[3] + self.g0[0] + self.g0[2]
        if not math.isfinite(total):  # overflow: start afresh rather than carry inf or NaN
            self.flush()
            self._push(y)
            return ST["no_excitation"]
        if not self.yy > TINY * self.w1:  # no signal at all
            self.flush()
            self._push(y)
            return ST["no_excitation"]

        status = 0
        # Excitation stopped: the sums only decay, theta would be a stale one reported as new.
        if self.fast < SILENCE_RATIO * (self.yy / self.w1):
            status |= ST["no_excitation"]
        det = R[0] * R[3] - R[1] * R[2]
        norm = R[0] * R[0] + R[1] * R[1] + R[2] * R[2] + R[3] * R[3]
        inv = [0.0, 0.0, 0.0, 0.0]
        if abs(det) > SINGULAR_EPS * norm:
            inv = [R[3] / det, -R[1] / det, -R[2] / det, R[0] / det]
            self.theta = [inv[0] * r[0] + inv[1] * r[1], inv[2] * r[0] + inv[3] * r[1]]
        else:
            status |= ST["no_excitation"]

        res = y - self.theta[0] * phi[0] - self.theta[1] * phi[1]  # a posteriori residual
        s = (z[0] * res, z[1] * res)
        self.ee = lam * self.ee + res * res
        if self.method == RIV:
            u0 = u1 = 0.0
            for k in range(1, min(len(self.scores), self.q) + 1):
                u0 += self.scores[-k][0]
                u1 += self.scores[-k][1]
            g0, g1 = self.g0, self.g1
            g0[0] = lam * g0[0] + s[0] * s[0]
            g0[1] = lam * g0[1] + s[0] * s[1]
            g0[2] = lam * g0[2] + s[1] * s[1]
            g1[0] = lam * g1[0] + s[0] * u0
            g1[1] = lam * g1[1] + s[0] * u1
            g1[2] = lam * g1[2] + s[1] * u0
            g1[3] = lam * g1[3] + s[1] * u1
            self.scores.append(s)
            del self.scores[:-MAX_HIST]
        if not status & ST["no_excitation"]:
            status |= self._covariance(inv)
        self.guide, self.guide_short = _guide_cos(self.G, self.gr), _guide_cos(self.Gs, self.grs)
        self._push(y)
        return status

    def discount(self, keep: float) -> None:
        """Scale the statistics down to ``keep`` of their weight sum (theta is unchanged)."""
        if not self.w1 > keep:
            return
        a = keep / self.w1
        for v in (self.R, self.r, self.g0, self.g1, self.G, self.gr):
            for i in range(len(v)):
                v[i] = a * v[i]
        self.yy, self.ee, self.w1, self.w2 = a * self.yy, a * self.ee, a * self.w1, a * a * self.w2

    def _covariance(self, inv) -> int:
        scale = self.w2 / self.w1
        if self.method == LS:  # sigma^2 R^-1 W2/W1 (R symmetric)
            s2 = self.ee / self.w1
            self.cov = [s2 * scale * inv[0], s2 * scale * (0.5 * (inv[1] + inv[2])), s2 * scale * inv[3]]
            return 0
        g0, g1 = self.g0, self.g1
        # Omega = g0 + g1 + g1^T: long-run covariance of the scores, truncated at lag q
        o11, o12, o22 = g0[0] + g1[0] + g1[0], g0[1] + g1[1] + g1[2], g0[2] + g1[3] + g1[3]
        status = 0
        if not (o11 > 0 and o22 > 0 and o11 * o22 - o12 * o12 > SINGULAR_EPS * o11 * o22):
            o11, o12, o22 = g0
            status = ST["cov_fallback"]
        # cov = R^-1 Omega R^-T W2/W1
        a = inv[0] * o11 + inv[1] * o12
        b = inv[0] * o12 + inv[1] * o22
        c = inv[2] * o11 + inv[3] * o12
        d = inv[2] * o12 + inv[3] * o22
        self.cov = [scale * (a * inv[0] + b * inv[1]), scale * (a * inv[2] + b * inv[3]),
                    scale * (c * inv[2] + d * inv[3])]
        return status


def _guide_cos(G, gr):
    """cos of the pole angle of the least-squares AR(2) fit in ``G``, ``gr``; None when the fit
    is singular or has no complex pole pair."""
    det = G[0] * G[2] - G[1] * G[1]
    if not det > SINGULAR_EPS * (G[0] * G[0] + G[2] * G[2]):
        return None
    th1 = (G[2] * gr[0] - G[1] * gr[1]) / det
    th2 = (G[0] * gr[1] - G[1] * gr[0]) / det
    if not -th2 > 0.0:
        return None
    c = th1 / (2.0 * math.sqrt(-th2))
    return c if abs(c) < 1.0 else None


def _cos_at(f: float, td: float) -> float:
    """cos of the pole angle of a mode at ``f``; 1 at or below 0, -1 at or above the decimated
    Nyquist frequency (a band edge beyond either then never excludes a guide)."""
    if not f > 0.0:
        return 1.0
    if not f * td < 0.5:
        return -1.0
    return math.cos(2.0 * math.pi * f * td)


def _lag_gain(lam: float, short_lam: float) -> float:
    """Lag of an estimate with forgetting factor lam behind a linearly drifting mode, per Hz
    between the guides with lam and short_lam: the ratio A / (A - As) of their weights' mean
    ages, A = lam / (1 - lam); 0 when a memory is too long to tell."""
    if not (lam < 1.0 and short_lam < lam):
        return 0.0
    a = lam / (1.0 - lam)
    a_s = short_lam / (1.0 - short_lam)
    return a / (a - a_s)


def _freq_of_cos(c: float, td: float) -> float:
    return math.atan2(math.sqrt(1.0 - c * c), c) / (2.0 * math.pi * td)


# ----------------------------------------------------------------------------- modal
def ar2_from_modal(f: float, zeta: float, td: float) -> tuple[float, float]:
    """(th1, th2) of the AR(2) whose poles are the mode (f, zeta) sampled every td."""
    w = 2.0 * math.pi * f
    rad = math.exp(-zeta * w * td)
    return 2.0 * rad * math.cos(w * math.sqrt(1.0 - zeta * zeta) * td), -rad * rad


def _pole(theta, td: float):
    """(sigma, omega_d, omega_n, r) of the poles of z^2 - th1 z - th2, r = sqrt(-(th1^2 + 4 th2));
    None for real poles (the kernel's ``pole_of``)."""
    disc = theta[0] * theta[0] + 4.0 * theta[1]
    if not (-theta[1] > 0.0 and disc < 0.0):
        return None
    r = math.sqrt(-disc)
    sigma = math.log(-theta[1]) / (2.0 * td)
    wd = math.atan2(r, theta[0]) / td
    return sigma, wd, math.sqrt(sigma * sigma + wd * wd), r


def modal_from_theta(theta, td: float):
    """(f, zeta, status) of the poles of z^2 - th1 z - th2; None values for real poles."""
    p = _pole(theta, td)
    if p is None:
        return None, None, ST["real_poles"]
    sigma, _, wn, _ = p
    return wn / (2.0 * math.pi), -sigma / wn, (ST["unstable"] if sigma > 0 else 0)


def modal_estimate(theta, cov, td: float):
    """(f, zeta, sigma_f, sigma_zeta, status); sigmas from J P J^T, J the exact derivatives.

    Written out in the kernel's order of operations (``mgw_modal_estimate``).
    """
    p = _pole(theta, td)
    if p is None:
        return None, ST["real_poles"]
    sigma, wd, wn, r = p
    th1, th2 = theta
    ds2 = 1.0 / (2.0 * td * th2)
    dwd1 = -1.0 / (r * td)
    dwd2 = th1 / (2.0 * r * th2 * td)
    dwn1 = wd * dwd1 / wn
    dwn2 = (sigma * ds2 + wd * dwd2) / wn
    wn2 = wn * wn
    j00 = dwn1 / (2.0 * math.pi)
    j01 = dwn2 / (2.0 * math.pi)
    j10 = sigma * dwn1 / wn2
    j11 = (sigma * dwn2 - wn * ds2) / wn2
    # J P J^T, P = cov symmetric (11, 12, 22)
    a = j00 * cov[0] + j01 * cov[1]
    b = j00 * cov[1] + j01 * cov[2]
    c = j10 * cov[0] + j11 * cov[1]
    d = j10 * cov[1] + j11 * cov[2]
    vf, vz = a * j00 + b * j01, c * j10 + d * j11
    # As the C kernel: an overflowed variance is MGW_HUGE, not inf or NaN.
    vf = vf if math.isfinite(vf) else HUGE
    vz = vz if math.isfinite(vz) else HUGE
    status = ST["unstable"] if sigma > 0 else 0
    return (wn / (2.0 * math.pi), -sigma / wn, math.sqrt(max(vf, 0.0)), math.sqrt(max(vz, 0.0))), status


# ----------------------------------------------------------------------------- one mode
class Mode:
    """Software part of one mode: estimator, modal parameters, adaptation, filter transition."""

    START, SWAP = 1, 2

    def __init__(self, cfg: TrackerConfig):
        self.cfg = cfg
        self.decim = cfg.decimation
        self.td = self.decim / cfg.fs
        self.fw = cfg.f0
        if not self._fits(cfg.f0):
            raise ValueError("wavelet filter too long for MAX_TAPS / MAX_HIST")
        fd = cfg.fs / self.decim
        self.fw_max = max(min(fd / SPP_MIN, 0.49 * cfg.fs), cfg.f0)
        lo = min(fd / SPP_MAX, cfg.f0)
        while not self._fits(lo) and lo < cfg.f0:
            lo *= 1.01
        self.fw_min = min(lo, cfg.f0)
        self.method = ESTIMATORS[cfg.estimator]
        theta0 = ar2_from_modal(cfg.f0, 0.01, self.td)
        self.lambda_steady = math.exp(-self.td / cfg.memory)
        self.lambda_drift = math.exp(-self.td / (DRIFT_MEMORY_FRACTION * cfg.memory))
        self.memory_steps = int(math.ceil(cfg.memory / self.td))
        self.drift_steps = 0
        self.est = AR2(self.method, self.lambda_steady, self.ma_order(cfg.f0), theta0)
        self.min_retune_steps = int(math.ceil(cfg.retune_interval / self.td))
        self.pending = False
        self.fw_pending = 0.0
        self.q_pending = 0
        self.phist: list[float] = []
        self.since_retune = 0
        self.carry = 0
        self.last = None
        self.retunes = 0
        self.reacquiring = False
        self.follow_ups = 0  # retunes left at FOLLOW_UP_K floors after a re-acquisition
        self.outside = 0  # consecutive estimates with the short guide outside the band
        self.reacquire_steps = int(math.ceil(REACQUIRE_PERSIST * cfg.memory / self.td))
        self.lambda_damping = math.exp(-self.td / (DAMPING_MEMORIES * cfg.memory))
        self.zeta_sum = self.zeta_w = 0.0  # running mean of the valid damping estimates
        self.lag_gain_steady = _lag_gain(self.lambda_steady, self.est.short_lam)
        self.lag_gain_drift = _lag_gain(self.lambda_drift, self.est.short_lam)
        self.lag = 0.0  # the estimate's lag behind the mode (Hz), smoothed
        self._centre()

    def _centre(self) -> None:
        """Guide values (cos of the pole angle) at the edges of the retune tolerance and of the
        filter's band, and Hz per unit of cos at the centre."""
        fw, td, tol, band = self.fw, self.td, self.cfg.tolerance, 0.5 / self.cfg.cycles
        a = 2.0 * math.pi * fw * td
        self.c_tol = (_cos_at(fw * (1.0 + tol), td), _cos_at(fw * (1.0 - tol), td))
        self.c_band = (_cos_at(fw * (1.0 + band), td), _cos_at(fw * (1.0 - band), td))
        self.c_centre = math.cos(a)
        self.hz_per_cos = 1.0 / (math.sin(a) * 2.0 * math.pi * td)

    def ma_order(self, fw: float) -> int:
        return ma_order(self.cfg.fs, fw, self.cfg.cycles, self.decim)

    def _fits(self, fw: float) -> bool:
        n = 2 * wavelet_half_length(self.cfg.fs, fw, self.cfg.cycles) + 1
        return n <= MAX_TAPS and history_needed(RIV, self.ma_order(fw)) <= MAX_HIST

    def _held(self, status: int):
        if self.last is not None:
            return (*self.last, self.fw, status | ST["held"])
        return (self.fw, 0.0, self.fw, 1.0, self.fw, status | ST["held"])

    def _finish_retune(self) -> None:
        """The swap once the pending filter's outputs are in: they become the estimator's
        history (a re-acquisition keeps only a little of the statistics)."""
        self.est.set_history(self.phist, self.q_pending)
        self.fw = self.fw_pending
        self._centre()
        if self.reacquiring:
            self.est.discount(REACQUIRE_KEEP * self.cfg.memory / self.td)
            self.reacquiring, self.follow_ups = False, FOLLOW_UPS
        elif self.follow_ups > 0:
            self.follow_ups -= 1
        self.pending, self.phist = False, []
        self.since_retune = 0
        self.drift_steps = self.memory_steps
        self.retunes += 1

    def retune_now(self, hist) -> None:
        """Complete a requested retune at once with the pending filter's outputs at the last
        instants (oldest first); the next estimate carries ``retuned``."""
        if not (self.pending and not self.phist and len(hist) == history_needed(self.method, self.q_pending)):
            raise ValueError("no retune waiting to start, or the wrong number of outputs")
        self.phist = list(hist)
        self._finish_retune()
        self.carry |= ST["retuned"]

    def reject_reacquisition(self) -> None:
        """A scan found the mode still at the centre: no retune, and the short guide must stay
        outside the band for another REACQUIRE_PERSIST memories before the next try."""
        self.pending, self.phist, self.reacquiring = False, [], False
        self.outside = 0

    def retarget(self, fw: float) -> None:
        """Move a requested retune whose filter has not started yet to ``fw``."""
        if not (self.pending and not self.phist and self.fw_min <= fw <= self.fw_max):
            raise ValueError("no retune waiting to start, or fw out of range")
        self.fw_pending, self.q_pending = fw, self.ma_order(fw)

    def update(self, y: float, y_pending: float | None = None):
        """One decimated filter output (and the pending filter's, when given) ->
        (action, (f, zeta, sf, sz, fw, status))."""
        status, self.carry = self.carry, 0
        self.since_retune += 1
        if not (math.isfinite(y) and abs(y) <= HUGE):
            return 0, self._held(status | ST["bad_input"])
        # A shorter memory for one memory after each retune: the mode is drifting.
        self.est.lam = self.lambda_drift if self.drift_steps > 0 else self.lambda_steady
        gain = self.lag_gain_drift if self.drift_steps > 0 else self.lag_gain_steady
        if self.drift_steps > 0:
            self.drift_steps -= 1
        st = self.est.update(y)
        status |= st
        # the lag: the short guide's lead over the long one, scaled by the ratio of ages,
        # smoothed over the short guide's memory
        e = self.est
        if e.guide is not None and e.guide_short is not None:
            b = gain * (e.guide - e.guide_short) * self.hz_per_cos
            self.lag = e.short_lam * self.lag + (1.0 - e.short_lam) * b
        action = 0
        if self.pending and y_pending is not None:
            if not (math.isfinite(y_pending) and abs(y_pending) <= HUGE):
                self.pending, self.phist, self.reacquiring = False, [], False
                status |= ST["bad_input"]
            else:
                self.phist.append(y_pending)
                status |= ST["retuning"]
                if len(self.phist) >= history_needed(self.method, self.q_pending):
                    self._finish_retune()
                    status |= ST["retuned"]
                    action = self.SWAP
        if self.est.w1 * (1.0 - self.est.lam) < WARMUP_FRACTION:
            status |= ST["warmup"]
        if st & (ST["warmup"] | ST["no_excitation"]):
            return action, self._held(status)
        mod, st = modal_estimate(self.est.theta, self.est.cov, self.td)
        status |= st
        if st & ST["real_poles"]:
            return action, self._held(status)
        if abs(self.lag) > mod[2]:  # the frequency's bound, widened where the lag exceeds the variance's
            mod = (mod[0], mod[1], LAG_ONSET * abs(self.lag) - (LAG_ONSET - 1.0) * mod[2], mod[3])
        if not status & ST["warmup"]:
            self.last = mod
            if not status & INVALID_MASK:
                self.zeta_sum = self.lambda_damping * self.zeta_sum + mod[1]
                self.zeta_w = self.lambda_damping * self.zeta_w + 1.0
        if action == 0:
            action, status = self._maybe_start_retune(mod, status)
        return action, (*mod, self.fw, status)

    def _maybe_start_retune(self, mod, status: int):
        """Retune when the least-squares guide (light-tailed, unlike RIV's frequency) has left
        the tolerance and lies more than RETUNE_FLOOR_K noise floors from the centre, at most
        once per minimum interval; re-acquire at once (and forget the old filter's data at the
        swap) when the short guide has left the filter's band by REACQUIRE_K floors. The floor
        is the frequency's efficient standard deviation at this memory, zeta f / (4 pi tau)."""
        if not self.cfg.adapt or self.pending or status & INVALID_MASK:
            return 0, status
        # the damping's running mean; until its window has filled, the prior fills the rest
        full = 1.0 / (1.0 - self.lambda_damping)
        zeta = (self.zeta_sum + DAMPING_PRIOR * (full - self.zeta_w)) / full
        # over the estimator's effective span W1^2 / W2 samples (2 memories once warmed up)
        e = self.est
        floor2 = max(abs(zeta), DAMPING_MIN) * mod[0] * e.w2 / (2.0 * math.pi * e.w1 * e.w1 * self.td)
        g, gs, target, reacquire = self.est.guide, self.est.guide_short, None, False
        c_centre = self.c_centre
        if gs is not None and not self.c_band[0] <= gs <= self.c_band[1]:
            drift = (gs - c_centre) * self.hz_per_cos
            if drift * drift > REACQUIRE_K * REACQUIRE_K * GUIDE_SHORT_FACTOR * floor2:
                self.outside += 1
                if self.outside >= self.reacquire_steps:
                    target, reacquire = _freq_of_cos(gs, self.td), True
            else:
                self.outside = 0
        else:
            self.outside = 0
        if target is None and self.since_retune >= self.min_retune_steps and g is not None:
            if not self.c_tol[0] <= g <= self.c_tol[1]:
                k = FOLLOW_UP_K if self.follow_ups > 0 else RETUNE_FLOOR_K
                moved = mod[0] - self.fw
                drift = (g - c_centre) * self.hz_per_cos
                # the estimate must have moved half the tolerance the same way, and the filter
                # moves by the smaller step: a neighbouring mode leaking into the filter pulls
                # the guide, not RIV
                if drift * drift > k * k * floor2 and abs(moved) > 0.5 * self.cfg.tolerance * self.fw \
                        and (moved > 0.0) == (drift < 0.0):  # drift is in cos, falling with f
                    target = _freq_of_cos(g, self.td)
                    if abs(moved) < abs(target - self.fw):  # the smaller of the two steps
                        target = mod[0]
            else:
                self.follow_ups = 0
        if target is None:
            return 0, status
        if target < self.fw_min:
            target, status = self.fw_min, status | ST["clamped"]
        elif target > self.fw_max:
            target, status = self.fw_max, status | ST["clamped"]
        if not abs(target - self.fw) > 0.5 * self.cfg.tolerance * self.fw:
            return 0, status
        self.pending, self.fw_pending, self.reacquiring = True, target, reacquire
        self.q_pending, self.phist = self.ma_order(target), []
        return self.START, status


# ----------------------------------------------------------------------------- re-acquisition scan
def rescan_instants(fs: float, cycles: float, decim: int, lo: float, wanted: int) -> int:
    """Decimated instants of the scan: at most ``wanted``, as many as the longest filter of the
    range (at ``lo``) finds in the input history; 0 when not even three (``mgw_rescan_instants``)."""
    n = 2 * wavelet_half_length(fs, lo, cycles) + 1
    if n > MAX_TAPS:
        return 0
    fit = min((MAX_TAPS - n) // decim + 1, wanted)
    return 0 if fit < 3 else fit


def _output_back(taps: np.ndarray, ring: np.ndarray, back: int) -> float:
    """The filter's output ``back`` samples before the newest of ``ring``."""
    return fir_output(taps, ring[: len(ring) - back] if back else ring)


def _power(taps: np.ndarray, ring: np.ndarray, decim: int, instants: int) -> float:
    """Sum of the squared outputs of the filter at the newest ``instants`` instants, newest first."""
    power = 0.0
    for j in range(instants):
        y = _output_back(taps, ring, j * decim)
        power += y * y
    return power


def rescan(ring: np.ndarray, fs: float, cycles: float, decim: int, wanted: int, td: float, fw: float,
           target: float, fmin: float, fmax: float) -> float:
    """Where a mode that left its filter's band went (``mgw_rescan``): the centre at which a
    filter's output power over the last ``wanted`` decimated instants of ``ring`` (raw input,
    newest last; fewer where the ring is too short for the longest filter run) peaks, between RESCAN_BACK short of the guide's ``target`` and RESCAN_SPAN
    beyond it (away from ``fw``), interpolated by a parabola in log power, refined by a
    least-squares AR(2) fit of the outputs of a filter there; ``target`` when the power is
    largest at an end of the range; ``fw`` (the mode has not left) when the filter at ``fw``
    sees more than the peak."""
    if target > fw:
        lo, hi = target * RESCAN_BACK, target * RESCAN_SPAN
    else:
        lo, hi = target / RESCAN_SPAN, target / RESCAN_BACK
    lo = fmin if lo < fmin else lo
    hi = fmax if hi > fmax else hi
    # the instants every filter it runs finds in the ring, the old centre's included
    instants = rescan_instants(fs, cycles, decim, lo if lo < fw else fw, wanted)
    if instants < 3:
        return target
    p, c, best, c_best = [], lo, 0, lo
    while c <= hi and len(p) < RESCAN_MAX_BINS:
        fits = 2 * wavelet_half_length(fs, c, cycles) + 1 <= MAX_TAPS
        p.append(_power(wavelet_taps(fs, c, cycles), ring, decim, instants) if fits else 0.0)
        if p[-1] > p[best]:
            best, c_best = len(p) - 1, c
        c *= 1.0 + RESCAN_STEP
    n = len(p)
    # the mode is where the power is: not at the old centre if its filter sees more
    if n == 0 or 2 * wavelet_half_length(fs, fw, cycles) + 1 > MAX_TAPS:
        return fw
    if not p[best] > _power(wavelet_taps(fs, fw, cycles), ring, decim, instants):
        return fw
    if best + 1 >= n or best == 0 or not p[best - 1] > 0.0 or not p[best + 1] > 0.0:
        return target  # largest at an end: the mode is beyond the range, or just short of it
    a, b, d = math.log(p[best - 1]), math.log(p[best]), math.log(p[best + 1])
    den = a - 2.0 * b + d
    off = 0.5 * (a - d) / den if den < 0.0 else 0.0
    fc = c_best * (1.0 + off * RESCAN_STEP)
    if 2 * wavelet_half_length(fs, fc, cycles) + 1 > MAX_TAPS:
        return fc
    taps = wavelet_taps(fs, fc, cycles)
    n = instants
    y2 = _output_back(taps, ring, (n - 1) * decim)
    y1 = _output_back(taps, ring, (n - 2) * decim)
    s11 = s12 = s22 = r1 = r2 = 0.0
    for t in range(2, n):
        y = _output_back(taps, ring, (n - 1 - t) * decim)
        s11 += y1 * y1
        s12 += y1 * y2
        s22 += y2 * y2
        r1 += y1 * y
        r2 += y2 * y
        y2, y1 = y1, y
    det = s11 * s22 - s12 * s12
    if not det > SINGULAR_EPS * (s11 * s11 + s22 * s22):
        return fc
    f, _, st = modal_from_theta(((s22 * r1 - s12 * r2) / det, (s11 * r2 - s12 * r1) / det), td)
    if f is None or not (fc * (1.0 - RESCAN_REFINE) < f < fc * (1.0 + RESCAN_REFINE)):
        return fc
    return f


class ReferenceTracker:
    """Filter + Mode over a stream of input samples; same interface as ``kernel.Tracker``."""

    def __init__(self, config: TrackerConfig):
        self.config = config
        self.mode = Mode(config)
        self.filters = [wavelet_taps(config.fs, config.f0, config.cycles), None]
        self.history = np.zeros(MAX_TAPS)  # newest input last
        self.phase = 0
        self.index = 0

    @property
    def decimation(self) -> int:
        return self.mode.decim

    @property
    def retunes(self) -> int:
        return self.mode.retunes

    @property
    def wavelet_freq_hz(self) -> float:
        return self.mode.fw

    @property
    def taps(self) -> np.ndarray:
        return self.filters[0]

    def _start_retune(self, ring: np.ndarray) -> None:
        """The mode asked for a retune: the pending filter (``mgw_tracker``'s start_retune). A
        re-acquisition goes where the scan of the raw input finds the mode, or nowhere when
        the mode is still at the centre, and its filter's history comes from the same input."""
        m, cfg = self.mode, self.config
        reacquiring = m.reacquiring and cfg.rescan
        if reacquiring:
            wanted = int(math.ceil(RESCAN_MEMORIES * cfg.memory / m.td))
            f = rescan(ring, cfg.fs, cfg.cycles, m.decim, wanted, m.td, m.fw, m.fw_pending, m.fw_min, m.fw_max)
            f = m.fw_min if f < m.fw_min else (m.fw_max if f > m.fw_max else f)
            if not abs(f - m.fw) > 0.0:  # the old centre: the mode has not left
                m.reject_reacquisition()
                return
            m.retarget(f)
        taps = wavelet_taps(cfg.fs, m.fw_pending, cfg.cycles)
        if reacquiring:
            need = history_needed(m.method, m.q_pending)
            if need <= MAX_HIST and (need - 1) * m.decim + len(taps) <= MAX_TAPS:
                hist = [_output_back(taps, ring, (need - 1 - j) * m.decim) for j in range(need)]
                if all(abs(y) <= HUGE for y in hist):
                    m.retune_now(hist)
                    self.filters = [taps, None]
                    return
        self.filters[1] = taps

    def process(self, x) -> np.ndarray:
        x = np.asarray(np.atleast_1d(x), dtype=np.float64)
        bad = ~np.isfinite(x)
        x = np.where(bad, 0.0, x)
        d = self.mode.decim
        stream = np.concatenate([self.history, x])
        base = len(self.history)
        rows = []
        i = 0
        while i < len(x):
            step = d - self.phase  # inputs up to the next decimated instant
            if i + step > len(x):
                if bad[i:].any():
                    self.mode.carry |= ST["bad_input"]
                self.phase += len(x) - i
                break
            if bad[i : i + step].any():
                self.mode.carry |= ST["bad_input"]
            i += step
            self.phase = 0
            window = stream[: base + i]
            y = fir_output(self.filters[0], window)
            yp = fir_output(self.filters[1], window) if self.filters[1] is not None else None
            action, est = self.mode.update(y, yp)
            rows.append((self.index + i - 1, *est))
            if action == Mode.START:
                self._start_retune(window[-MAX_TAPS:])
            elif action == Mode.SWAP:
                self.filters = [self.filters[1], None]
        self.index += len(x)
        self.history = stream[-MAX_TAPS:]
        return np.array(rows, dtype=ESTIMATE_DTYPE) if rows else np.zeros(0, dtype=ESTIMATE_DTYPE)
