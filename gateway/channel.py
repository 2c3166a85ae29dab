"""The C channel (csrc/mgw_channel.c): one mode's whole gateway logic, and a node of them.

:class:`Channel` binds one ``mgw_channel``: frames of its mode in (FilteredSample classic and
FD, TuneAck), a stale mark, a bus failure, the end of stream; estimate rows and frames to
send out. It keeps no state of its own: everything is in the C struct.

:class:`gateway.node.GatewayNode` routes a bus's frames to its channels.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from .config import TrackerConfig
from .errors import UsageError
from .protocol.codec import message_specs
from .protocol.e2e import E2ECounters, c_ticks
from .protocol.frame import Frame
from .results import ROW_DTYPE

try:
    from ._mgw_kernel import ffi, lib
except ImportError:  # pragma: no cover - only without the compiled kernel
    ffi = lib = None

#: Modes one bus carries (FilteredSample_M00 .. M15): the most a gateway node tracks.
MAX_MODES = lib.MGW_NUM_MODES if lib is not None else None
_SPECS = message_specs()  # CAN IDs and Data IDs from the DBC, never copied
FILTERED_BASE = _SPECS["FilteredSample_M00"].message.frame_id  # + mode: FilteredSample_Mxx
FILTERED_FD = _SPECS["FilteredSampleFD"].message.frame_id
TUNE_ACK = _SPECS["TuneAck"].message.frame_id
DATA_ID_FD, DATA_ID_ACK = _SPECS["FilteredSampleFD"].data_id, _SPECS["TuneAck"].data_id
E2E_FIELDS = tuple(f.name for f in fields(E2ECounters))  # = mgw_e2e_counters
#: The fields of mgw_channel_stats, in order (the firmware driver prints them so).
STAT_FIELDS = ("frames", "rejected_frames", "estimates", "published", "retunes", "tune_requests",
               "tune_retries", "tunes_abandoned", "transitions_lost", "samples_bridged", "gaps",
               "late_samples", "resyncs", "stale_events", "nonfinite", "frames_sent", "pack_failures",
               "rescan_requests", "rescans_kept", "rescan_fallbacks", "pending_unused")


def _row_dtype():
    """numpy's view of an ``mgw_channel_row`` (offsets from cffi: no layout copied by hand)."""
    off = ffi.offsetof
    est = off("mgw_channel_row", "est")
    real = np.float64 if ffi.sizeof("mgw_real") == 8 else np.float32
    names = ["time_index", "mode", "freq_hz", "damping", "freq_sigma_hz", "damping_sigma", "wavelet_freq_hz",
             "status"]
    offsets = [off("mgw_channel_row", "time_index"), off("mgw_channel_row", "mode")]
    offsets += [est + off("mgw_estimate", n) for n in names[2:]]
    formats = [np.int64, np.uint8] + [real] * 5 + [np.uint32]
    return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                     "itemsize": ffi.sizeof("mgw_channel_row")})


_ROW_VIEW = _row_dtype() if ffi is not None else None


def out_rows(rows, n: int, fs: float) -> np.ndarray:
    """The first ``n`` rows of an ``mgw_channel_row`` buffer as ROW_DTYPE rows."""
    raw = np.frombuffer(ffi.buffer(rows, n * _ROW_VIEW.itemsize), dtype=_ROW_VIEW)
    out = np.empty(n, dtype=ROW_DTYPE)
    out["time_s"] = raw["time_index"] / fs
    for name in ROW_DTYPE.names[1:]:
        out[name] = raw[name]
    return out


def _fill_mode_config(c, config: TrackerConfig) -> None:
    c.fs, c.f0, c.cycles, c.memory_s = config.fs, config.f0, config.cycles, config.memory
    c.tolerance, c.min_retune_s = config.tolerance, config.retune_interval
    c.samples_per_period = config.samples_per_period
    c.estimator = lib.MGW_EST_LS if config.estimator == "ls" else lib.MGW_EST_RIV
    c.adapt = 1 if config.adapt else 0
    c.rescan = 1 if config.rescan else 0


def channel_config(config: TrackerConfig, mode: int, publish: bool = True, publish_every: int = 1,
                   ack_timeout: int = 25, max_retries: int = 3, max_bridge: int = 64,
                   stale_after: float = 1.0, cfg=None):
    """An ``mgw_channel_config`` (into ``cfg`` if given): the C defaults with these settings."""
    if lib is None:  # pragma: no cover
        raise RuntimeError("the C kernel is not built")
    cfg = ffi.new("mgw_channel_config *") if cfg is None else cfg
    mode_cfg = ffi.new("mgw_mode_config *")
    _fill_mode_config(mode_cfg, config)
    lib.mgw_channel_config_default(cfg, mode_cfg, mode)
    cfg.publish = 1 if publish else 0
    cfg.publish_every = publish_every
    cfg.ack_timeout = ack_timeout
    cfg.max_retries = max_retries
    cfg.max_bridge = max_bridge
    cfg.stale_after = round(stale_after * 1e6)
    return cfg


class Channel:
    """One ``mgw_channel`` (see csrc/mgw_channel.h); times in seconds of the caller's clock.

    Standalone (``Channel(config, mode, ...)``) it owns its output buffers; the channels of a
    :class:`gateway.node.GatewayNode` are views (:meth:`of`) of the C node's channels."""

    def __init__(self, config: TrackerConfig, mode: int, publish: bool = True, publish_every: int = 1,
                 ack_timeout: int = 25, max_retries: int = 3, max_bridge: int = 64,
                 stale_after: float = 1.0):
        cfg = channel_config(config, mode, publish, publish_every, ack_timeout, max_retries, max_bridge,
                             stale_after)
        self._request_ids = ffi.new("uint8_t *", 1)
        cfg.request_ids = self._request_ids
        self.config, self.mode = config, mode
        self.fs = config.fs
        n_rows, n_frames = lib.mgw_channel_rows_per_call(max_bridge), lib.mgw_channel_frames_per_call(max_bridge)
        self._rows = ffi.new("mgw_channel_row[]", n_rows)
        self._frames = ffi.new("mgw_channel_frame[]", n_frames)
        self.c = ffi.new("mgw_channel *")
        rc = lib.mgw_channel_init(self.c, cfg, self._rows, n_rows, self._frames, n_frames)
        if rc != lib.MGW_CHANNEL_OK:
            raise UsageError(f"mode {mode}: the channel refused its configuration (code {rc})")
        self._fd = ffi.new("mgw_filtered_sample_fd *")
        self._ack = ffi.new("mgw_tune_ack *")
        self._est = ffi.new("mgw_estimate *")

    @classmethod
    def of(cls, c, config: TrackerConfig, mode: int, owner) -> "Channel":
        """A view of the C channel ``c`` that ``owner`` (the node's C memory) keeps alive."""
        self = cls.__new__(cls)
        self.c, self.config, self.mode, self.fs, self._owner = c, config, mode, config.fs, owner
        self._est = ffi.new("mgw_estimate *")
        return self

    # -------------------------------------------------------------- frames in
    def filtered(self, data: bytes, now: float) -> int:
        return lib.mgw_channel_filtered(self.c, data, len(data), c_ticks(now))

    def filtered_fd(self, fd, counter: int, status: int, now: float) -> int:
        return lib.mgw_channel_filtered_fd(self.c, fd, counter, status, c_ticks(now))

    def ack(self, ack, counter: int, status: int, now: float) -> int:
        return lib.mgw_channel_ack(self.c, ack, counter, status, c_ticks(now))

    def estimate(self, index: int, freq_hz: float, damping: float, freq_sigma_hz: float, damping_sigma: float,
                 wavelet_freq_hz: float, status: int) -> int:
        """An estimate made in software (a DAQ's signal through the C tracker) out through the
        channel: its row, and its ModalResult frames when published."""
        e = self._est
        e.index, e.freq_hz, e.damping, e.freq_sigma_hz = index, freq_hz, damping, freq_sigma_hz
        e.damping_sigma, e.wavelet_freq_hz, e.status = damping_sigma, wavelet_freq_hz, status
        return lib.mgw_channel_estimate(self.c, e)

    def estimates(self, est: np.ndarray) -> tuple[np.ndarray, list]:
        """Estimates made in software (ESTIMATE_DTYPE rows: a pair estimator's, which has no
        C tracker of this channel) out through the channel, as :meth:`samples` returns them."""
        parts, frames = [], []
        for r in est:
            self.estimate(int(r["index"]), float(r["freq_hz"]), float(r["damping"]), float(r["freq_sigma_hz"]),
                          float(r["damping_sigma"]), float(r["wavelet_freq_hz"]), int(r["status"]))
            out = self.c.out
            if out.n_rows:
                parts.append(out_rows(out.rows, out.n_rows, self.fs))
                frames.append(list(self.frames()))
        rows = np.concatenate(parts) if parts else np.zeros(0, dtype=ROW_DTYPE)
        return rows, frames

    def samples(self, tracker, x: np.ndarray) -> tuple[np.ndarray, list]:
        """Raw samples through ``tracker`` (a gateway.kernel.Tracker of this mode's
        configuration: the filter in software) and out through the channel: (ROW_DTYPE
        rows, for each row the list of frames its estimate sent)."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        ptr = ffi.cast("mgw_real *", x.ctypes.data)
        used = ffi.new("size_t *")
        parts, frames, done, n = [], [], 0, len(x)
        while True:
            lib.mgw_channel_samples(self.c, tracker._state, ptr + done, n - done, used)
            done += int(used[0])
            out = self.c.out
            if out.n_rows:
                parts.append(out_rows(out.rows, out.n_rows, self.fs))
                sent = list(self.frames())
                k = 0
                for i in range(out.n_rows):
                    m = out.rows[i].n_frames
                    frames.append(sent[k:k + m])
                    k += m
            if done >= n:
                break
        rows = np.concatenate(parts) if parts else np.zeros(0, dtype=ROW_DTYPE)
        return rows, frames

    def stale_due(self, now: float) -> bool:
        return bool(lib.mgw_channel_stale_due(self.c, c_ticks(now)))

    def mark_stale(self, publish: bool) -> None:
        lib.mgw_channel_mark_stale(self.c, 1 if publish else 0)

    def bus_failed(self) -> None:
        lib.mgw_channel_bus_failed(self.c)

    def finish(self) -> None:
        lib.mgw_channel_finish(self.c)

    def poll(self, now: float) -> None:
        lib.mgw_channel_poll(self.c, c_ticks(now))

    # -------------------------------------------------------------- what came out
    def rows(self):
        """(time_s, mode, f, zeta, sf, sz, fw, status) of the last call's estimates."""
        out, fs, mode = self.c.out, self.fs, self.mode
        for k in range(out.n_rows):
            r = out.rows[k]
            e = r.est
            yield (r.time_index / fs, mode, e.freq_hz, e.damping, e.freq_sigma_hz, e.damping_sigma,
                   e.wavelet_freq_hz, e.status)

    def frames(self):
        out = self.c.out
        for k in range(out.n_frames):
            f = out.frames[k]
            yield Frame.classic(f.can_id, ffi.buffer(f.data, f.len))

    def stats(self) -> dict:
        """The channel's counters (mgw_channel_stats) by name."""
        s = self.c.stats
        return {name: int(getattr(s, name)) for name in STAT_FIELDS}

    def e2e(self) -> E2ECounters:
        """The E2E counters of the channel's streams added up."""
        total = ffi.new("mgw_e2e_counters *")
        lib.mgw_channel_e2e_totals(self.c, total)
        return e2e_counters(total)


def e2e_counters(c) -> E2ECounters:
    """An ``mgw_e2e_counters`` (or a struct holding them) as :class:`E2ECounters`."""
    return E2ECounters(**{name: int(getattr(c, name)) for name in E2E_FIELDS})
