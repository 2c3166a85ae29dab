"""Pythonic wrapper over the C kernel (``csrc/``) built by cffi: numpy blocks in, estimates out."""

from __future__ import annotations

import numpy as np

from .config import ESTIMATORS, TrackerConfig
from .errors import UsageError
from .estimates import ESTIMATE_DTYPE

try:
    from . import _mgw_kernel as _double
except ImportError as exc:  # pragma: no cover - only without a build
    raise ImportError(
        "the C kernel extension is not built; install the package with `pip install .`"
    ) from exc

try:
    from . import _mgw_kernel_f32 as _single
except ImportError:  # pragma: no cover
    _single = None

#: Messages of the kernel's MGW_ERR_* codes (the codes from csrc/mgw_config.h via cffi).
ERRORS = {
    _double.lib.MGW_ERR_NULL: "null pointer",
    _double.lib.MGW_ERR_FS: "sampling rate must be positive and finite",
    _double.lib.MGW_ERR_FREQ: "centre frequency must lie inside (0, fs/2)",
    _double.lib.MGW_ERR_CYCLES: "wavelet cycles must be positive and finite",
    _double.lib.MGW_ERR_MEMORY: "memory must be positive, finite and at least one estimator step",
    _double.lib.MGW_ERR_TOLERANCE: "tolerance must be in (0, 1)",
    _double.lib.MGW_ERR_TAPS: "wavelet filter too long for the kernel's MGW_MAX_TAPS / MGW_MAX_HIST "
                              "(raise the mode frequency, lower cycles)",
    _double.lib.MGW_ERR_ESTIMATOR: "unknown estimator",
    _double.lib.MGW_ERR_SPP: "samples per period out of range",
    _double.lib.MGW_ERR_INTERVAL: "minimum retune interval must be >= 0 and finite",
}


def _lib(precision: str):
    if precision == "double":
        return _double
    if precision == "float":
        if _single is None:  # pragma: no cover
            raise UsageError("the single-precision kernel is not built")
        return _single
    raise UsageError(f"precision must be 'double' or 'float', got {precision!r}")


def _check(rc: int) -> None:
    if rc != 0:
        raise UsageError(ERRORS.get(rc, f"kernel error {rc}"))


def _fill_config(ffi, lib, cfg: TrackerConfig):
    c = ffi.new("mgw_mode_config *")
    lib.mgw_mode_config_default(c, cfg.fs, cfg.f0)
    c.cycles = cfg.cycles
    c.memory_s = cfg.memory
    c.tolerance = cfg.tolerance
    c.min_retune_s = cfg.retune_interval
    c.samples_per_period = cfg.samples_per_period
    c.estimator = ESTIMATORS[cfg.estimator]
    c.adapt = 1 if cfg.adapt else 0
    c.rescan = 1 if cfg.rescan else 0
    return c


def _struct_dtype(ffi, real) -> np.dtype:
    """numpy view of the C ``mgw_estimate`` layout."""
    names = [name for name in ESTIMATE_DTYPE.names]
    formats = [np.uint64] + [real] * 5 + [np.uint32]
    offsets = [ffi.offsetof("mgw_estimate", name) for name in names]
    return np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": ffi.sizeof("mgw_estimate")}
    )


class Tracker:
    """One mode tracked by the C kernel: wavelet filter, AR(2) estimator, bounds, adaptation."""

    def __init__(self, config: TrackerConfig, precision: str = "double"):
        mod = _lib(precision)
        self._ffi, self._lib = mod.ffi, mod.lib
        self.config = config
        self._real = np.float64 if precision == "double" else np.float32
        self._state = self._ffi.new("mgw_tracker *")
        _check(self._lib.mgw_tracker_init(self._state, _fill_config(self._ffi, self._lib, config)))
        self._raw_dtype = _struct_dtype(self._ffi, self._real)
        # the double build's struct begins with ESTIMATE_DTYPE's packed layout (the float
        # build's holds floats: copied field by field)
        self._prefix = all(self._raw_dtype.fields[name][1] == ESTIMATE_DTYPE.fields[name][1]
                           and self._raw_dtype.fields[name][0] == ESTIMATE_DTYPE.fields[name][0]
                           for name in ESTIMATE_DTYPE.names)

    @property
    def decimation(self) -> int:
        return int(self._state.mode.decim)

    @property
    def wavelet_freq_hz(self) -> float:
        return float(self._state.mode.fw)

    @property
    def retunes(self) -> int:
        return int(self._state.mode.retunes)

    @property
    def delay(self) -> int:
        """Delay of the active filter, samples."""
        return int(self._state.filt[self._state.active].half)

    @property
    def taps(self) -> np.ndarray:
        f = self._state.filt[self._state.active]
        return np.frombuffer(self._ffi.buffer(f.taps), dtype=self._real)[: f.len].astype(np.float64)

    def process(self, x) -> np.ndarray:
        """Feed samples (any length, 1 included); return the new estimates (ESTIMATE_DTYPE)."""
        x = np.ascontiguousarray(np.atleast_1d(np.asarray(x, dtype=self._real)))
        if x.ndim != 1:
            raise UsageError("samples must be a 1-D array")
        n = x.shape[0]
        cap = int(self._lib.mgw_tracker_max_estimates(self._state, n))
        raw = np.zeros(cap, dtype=self._raw_dtype)
        consumed = self._ffi.new("size_t *")
        k = self._lib.mgw_tracker_process(
            self._state,
            self._ffi.cast("const mgw_real *", self._ffi.from_buffer(x)),
            n,
            self._ffi.cast("mgw_estimate *", self._ffi.from_buffer(raw)),
            cap,
            consumed,
        )
        if consumed[0] != n:  # pragma: no cover - the capacity is exact
            raise RuntimeError("kernel stopped early")
        if self._prefix:
            # ESTIMATE_DTYPE is the struct's first itemsize bytes: one copy of those per row
            rows = raw.view(np.uint8).reshape(cap, self._raw_dtype.itemsize)[:k, : ESTIMATE_DTYPE.itemsize]
            return np.ascontiguousarray(rows).view(ESTIMATE_DTYPE).reshape(k)
        out = np.empty(k, dtype=ESTIMATE_DTYPE)
        for name in ESTIMATE_DTYPE.names:
            out[name] = raw[name][:k]
        return out


class ModeEstimator:
    """The software part alone (estimator, bounds, adaptation), fed decimated filter outputs.

    This is what runs behind the CAN gateway: the filtering happens in the accelerator.
    """

    def __init__(self, config: TrackerConfig, precision: str = "double"):
        mod = _lib(precision)
        self._ffi, self._lib = mod.ffi, mod.lib
        self.config = config
        self.precision = precision
        self._state = self._ffi.new("mgw_mode *")
        _check(self._lib.mgw_mode_init(self._state, _fill_config(self._ffi, self._lib, config)))
        self._est = self._ffi.new("mgw_estimate *")

    @property
    def decimation(self) -> int:
        return int(self._state.decim)

    @property
    def wavelet_freq_hz(self) -> float:
        return float(self._state.fw)

    @property
    def pending_freq_hz(self) -> float | None:
        return float(self._state.fw_pending) if self._state.pending else None

    def ma_order(self, fw: float) -> int:
        return int(self._lib.mgw_mode_ma_order(self._state, fw))

    def cancel_retune(self) -> None:
        self._lib.mgw_mode_cancel_retune(self._state)

    @property
    def pending_history(self) -> list[float]:
        """The new filter's outputs collected so far during a transition, oldest first."""
        return [float(self._state.phist[i]) for i in range(int(self._state.pcount))] if self._state.pending else []

    @property
    def reacquiring(self) -> bool:
        """The requested retune is a re-acquisition (the mode left its filter's band)."""
        return bool(self._state.pending and self._state.reacquiring)

    def reject_reacquisition(self) -> None:
        """Cancel a requested re-acquisition: a scan found the mode at the filter's centre."""
        self._lib.mgw_mode_reject_reacquisition(self._state)

    def retune_now(self, hist) -> None:
        """Complete a requested retune at once with the new filter's outputs at the last
        instants (oldest first; as many as :attr:`pending_outputs_needed`)."""
        buf = self._ffi.new("mgw_real[]", [float(v) for v in hist])
        _check(self._lib.mgw_mode_retune_now(self._state, buf, len(hist)))

    def flag(self, bits: int) -> None:
        self._lib.mgw_mode_flag(self._state, bits)

    @property
    def pending_outputs_needed(self) -> int:
        """Outputs of the pending filter still needed before the swap (0 when none pending)."""
        if not self._state.pending:
            return 0
        need = 2 if self.config.estimator == "ls" else int(self._state.q_pending) + 3
        return need - int(self._state.pcount)

    @property
    def retunes(self) -> int:
        return int(self._state.retunes)

    def retarget(self, fw: float) -> None:
        """Move a requested retune that has not started yet to ``fw``."""
        _check(self._lib.mgw_mode_retarget(self._state, fw))

    def update(self, y: float, y_pending: float | None = None) -> tuple[int, tuple]:
        """One decimated output (and the pending filter's, during a retune).

        Returns (action, (freq_hz, damping, freq_sigma_hz, damping_sigma, wavelet_freq_hz, status)).
        """
        has = y_pending is not None
        action = self._lib.mgw_mode_update(self._state, y, y_pending if has else 0.0, 1 if has else 0,
                                           self._est)
        e = self._est
        return int(action), (
            float(e.freq_hz),
            float(e.damping),
            float(e.freq_sigma_hz),
            float(e.damping_sigma),
            float(e.wavelet_freq_hz),
            int(e.status),
        )
