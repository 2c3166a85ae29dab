"""Two modes tracked as a pair by the C kernel (csrc/mgw_pair.h): a recursive AR(4) fit by
instrumental variables on the subsampled raw response, split into the two modes' AR(2)
factors. For a pair of close modes one of which is heavily damped (a flutter pair's flap mode
at 10-20 %), where a wavelet filter narrow enough to separate them is as long as the damped
mode's decay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import UsageError
from .estimates import ESTIMATE_DTYPE
from .kernel import _lib

#: mgw_pair_init's error codes -> what to tell the user.
_ERRORS = {
    "MGW_ERR_FS": "the sampling rate must be positive and finite",
    "MGW_ERR_FREQ": "the pair's frequencies must satisfy 0 < lower < higher, below the decimated Nyquist frequency",
    "MGW_ERR_SPP": "samples per period must be in [2.5, 32]",
    "MGW_ERR_MEMORY": "the memory must be at least one decimated sample long (inf: no forgetting)",
    "MGW_ERR_TAPS": "the lag (residual MA order) or the number of instruments is outside the kernel's limits",
}


@dataclass(frozen=True)
class PairConfig:
    """A mode pair: sampling rate, the two modes' expected frequencies (start values; the
    higher one sets the decimation), memory, decimated samples per period of the higher mode,
    residual MA order, instruments (lagged samples beyond it; more than the four parameters make
    the fit's spread shrink with the record, csrc/mgw_pair.h)."""

    fs: float
    f_lo: float
    f_hi: float
    memory_s: float = 20.0
    samples_per_period: float = 5.0
    lag: int = 4
    instruments: int = 12

    @property
    def decimation(self) -> int:
        return max(1, int(math.floor(self.fs / (self.samples_per_period * self.f_hi) + 0.5)))

    def fill(self, lib, cfg) -> None:
        """Write them into an ``mgw_pair_config`` (``lib``: the kernel build it belongs to)."""
        lib.mgw_pair_config_default(cfg, self.fs, self.f_lo, self.f_hi)
        cfg.memory_s, cfg.samples_per_period, cfg.lag = self.memory_s, self.samples_per_period, self.lag
        cfg.instruments = self.instruments


@dataclass(frozen=True)
class PairFromScan:
    """A pair whose two frequencies the gateway node takes from the accelerator's scan (the
    two strongest modes found; ``run --mode auto --pair auto``): the other settings of
    :class:`PairConfig`."""

    fs: float
    memory_s: float = PairConfig.memory_s
    samples_per_period: float = PairConfig.samples_per_period
    lag: int = PairConfig.lag
    instruments: int = PairConfig.instruments

    def with_frequencies(self, f_lo: float, f_hi: float) -> PairConfig:
        return PairConfig(fs=self.fs, f_lo=f_lo, f_hi=f_hi, memory_s=self.memory_s,
                          samples_per_period=self.samples_per_period, lag=self.lag, instruments=self.instruments)


class PairTracker:
    """The C pair estimator over a stream of raw samples."""

    def __init__(self, config: PairConfig, precision: str = "double"):
        mod = _lib(precision)
        self._ffi, self._lib = mod.ffi, mod.lib
        self.config = config
        self._real = np.float64 if precision == "double" else np.float32
        if not 0 <= config.lag <= self._lib.MGW_PAIR_MAX_LAG:
            raise UsageError(f"pair lag {config.lag}: must be 0..{self._lib.MGW_PAIR_MAX_LAG}")
        if not 4 <= config.instruments <= self._lib.MGW_PAIR_MAX_INST:
            raise UsageError(f"pair instruments {config.instruments}: must be 4..{self._lib.MGW_PAIR_MAX_INST}")
        cfg = self._ffi.new("mgw_pair_config *")
        config.fill(self._lib, cfg)
        self._state = self._ffi.new("mgw_pair *")
        rc = self._lib.mgw_pair_init(self._state, cfg)
        if rc != self._lib.MGW_OK:
            name = next((n for n in _ERRORS if getattr(self._lib, n) == rc), None)
            raise UsageError(f"pair {config.f_lo:g} Hz + {config.f_hi:g} Hz at fs={config.fs:g} Hz: "
                                 f"{_ERRORS.get(name, f'refused (code {rc})')}")
        size = self._ffi.sizeof("mgw_pair_estimate")
        r = self._real
        self._dtype = np.dtype({"names": ["index", "freq_hz", "damping", "freq_sigma_hz", "damping_sigma", "status"],
                                "formats": [np.uint64, (r, 2), (r, 2), (r, 2), (r, 2), (np.uint32, 2)],
                                "offsets": [self._ffi.offsetof("mgw_pair_estimate", n) for n in
                                            ("index", "freq_hz", "damping", "freq_sigma_hz", "damping_sigma",
                                             "status")],
                                "itemsize": size})

    @property
    def decimation(self) -> int:
        return int(self._state.decim)

    def process(self, x) -> list[np.ndarray]:
        """Feed samples (any length); the new estimates of the two modes, lower frequency first,
        each as ESTIMATE_DTYPE rows (``wavelet_freq_hz`` is 0: a pair has no wavelet filter)."""
        x = np.ascontiguousarray(np.atleast_1d(np.asarray(x, dtype=self._real)))
        if x.ndim != 1:
            raise UsageError("samples must be a 1-D array")
        n = x.shape[0]
        cap = int(self._lib.mgw_pair_max_estimates(self._state, n))
        raw = np.zeros(cap, dtype=self._dtype)
        consumed = self._ffi.new("size_t *")
        k = self._lib.mgw_pair_process(self._state, self._ffi.cast("const mgw_real *", self._ffi.from_buffer(x)), n,
                                       self._ffi.cast("mgw_pair_estimate *", self._ffi.from_buffer(raw)), cap,
                                       consumed)
        if consumed[0] != n:  # pragma: no cover - the capacity is exact
            raise RuntimeError("kernel stopped early")
        out = []
        for m in range(2):
            e = np.zeros(k, dtype=ESTIMATE_DTYPE)
            e["index"] = raw["index"][:k]
            for name in ("freq_hz", "damping", "freq_sigma_hz", "damping_sigma", "status"):
                e[name] = raw[name][:k, m]
            out.append(e)
        return out
