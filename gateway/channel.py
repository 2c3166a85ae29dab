"""The C channel (csrc/mgw_channel.c): one mode's whole gateway logic, and a node of them.

:class:`Channel` binds one ``mgw_channel``: frames of its mode in (FilteredSample classic and
FD, TuneAck), a stale mark, a bus failure, the end of stream; estimate rows and frames to
send out. It keeps no state of its own: everything is in the C struct.

:class:`ChannelNode` routes a bus's frames to its channels by CAN ID, one C call per frame,
and sends what they return; frames that are no channel's (heartbeats, a DAQ's raw samples,
unknown IDs) are decoded by the protocol codec for the end of stream and the counters.
It is the gateway node built on the channels, checked frame for frame against
:class:`gateway.node.GatewayNode` (tests/test_channel.py).
"""

from __future__ import annotations

import time

import can
import numpy as np

from .config import TrackerConfig
from .errors import UsageError
from .protocol import Decoder
from .protocol.controller import controller_error
from .protocol.e2e import c_ticks
from .protocol.frame import Frame
from .results import ROW_DTYPE

try:
    from ._mgw_kernel import ffi, lib
except ImportError:  # pragma: no cover - only without the compiled kernel
    ffi = lib = None

FILTERED_BASE, FILTERED_FD, TUNE_ACK = 0x200, 0x210, 0x081
E2E_FIELDS = ("ok", "repeated", "ok_some_lost", "wrong_sequence", "wrong_crc", "no_new_data", "lost")
STAT_FIELDS = ("frames", "rejected_frames", "estimates", "published", "retunes", "tune_requests",
               "tune_retries", "tunes_abandoned", "transitions_lost", "samples_bridged", "gaps",
               "late_samples", "resyncs", "stale_events", "nonfinite", "frames_sent", "pack_failures")


def _fill_mode_config(c, config: TrackerConfig) -> None:
    c.fs, c.f0, c.cycles, c.memory_s = config.fs, config.f0, config.cycles, config.memory
    c.tolerance, c.min_retune_s = config.tolerance, config.min_retune
    c.samples_per_period = config.samples_per_period
    c.estimator = lib.MGW_EST_LS if config.estimator == "ls" else lib.MGW_EST_RIV
    c.adapt = 1 if config.adapt else 0


class Channel:
    """One ``mgw_channel`` (see csrc/mgw_channel.h); times in seconds of the caller's clock."""

    def __init__(self, config: TrackerConfig, mode: int, publish: bool = True, publish_every: int = 1,
                 ack_timeout: int = 25, max_retries: int = 3, max_bridge: int = 64,
                 stale_after: float = 1.0, request_ids=None):
        if lib is None:  # pragma: no cover
            raise RuntimeError("the C kernel is not built")
        cfg = ffi.new("mgw_channel_config *")
        mode_cfg = ffi.new("mgw_mode_config *")
        _fill_mode_config(mode_cfg, config)
        lib.mgw_channel_config_default(cfg, mode_cfg, mode)
        cfg.publish = 1 if publish else 0
        cfg.publish_every = publish_every
        cfg.ack_timeout = ack_timeout
        cfg.max_retries = max_retries
        cfg.max_bridge = max_bridge
        cfg.stale_after = round(stale_after * 1e6)
        self._request_ids = request_ids if request_ids is not None else ffi.new("uint8_t *", 1)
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

    # -------------------------------------------------------------- frames in
    def filtered(self, data: bytes, now: float) -> int:
        return lib.mgw_channel_filtered(self.c, data, len(data), c_ticks(now))

    def filtered_fd(self, fd, counter: int, status: int, now: float) -> int:
        return lib.mgw_channel_filtered_fd(self.c, fd, counter, status, c_ticks(now))

    def ack(self, ack, counter: int, status: int, now: float) -> int:
        return lib.mgw_channel_ack(self.c, ack, counter, status, c_ticks(now))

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
        s = self.c.stats
        return {name: int(getattr(s, name)) for name in STAT_FIELDS}

    def e2e(self) -> dict:
        total = ffi.new("mgw_e2e_counters *")
        lib.mgw_channel_e2e_totals(self.c, total)
        return {name: int(getattr(total, name)) for name in E2E_FIELDS}


class ChannelNode:
    """A gateway node of C channels behind ``bus`` (see the module doc); ``handle(msg)`` per
    received frame, ``check_stale(now)`` about every 0.2 s."""

    def __init__(self, bus: can.BusABC, configs: list[TrackerConfig], sink=None, publish: bool = True,
                 publish_every: int = 1, ack_timeout: int = 25, max_retries: int = 3, max_bridge: int = 64,
                 stale_after: float = 1.0, clock=time.monotonic, error_frames: str | None = "socketcan"):
        self.bus, self.sink, self.clock = bus, sink, clock
        self.fs = configs[0].fs
        self.error_frames = error_frames
        self._request_ids = ffi.new("uint8_t *", 1)  # one RequestId sequence for all modes
        self.channels = [Channel(c, m, publish=publish, publish_every=publish_every, ack_timeout=ack_timeout,
                                 max_retries=max_retries, max_bridge=max_bridge, stale_after=stale_after,
                                 request_ids=self._request_ids)
                         for m, c in enumerate(configs)]
        self.decoder = Decoder(clock=clock)  # the frames that are no channel's
        self._fd, self._ack = ffi.new("mgw_filtered_sample_fd *"), ffi.new("mgw_tune_ack *")
        self._counter = ffi.new("uint8_t *")
        # Frames with a wrong CRC whose mode cannot be trusted: (FilteredSampleFD, none), (TuneAck, none).
        self._crc_fd, self._crc_ack = ffi.new("mgw_e2e_checker *"), ffi.new("mgw_e2e_checker *")
        lib.mgw_e2e_init(self._crc_fd, 0x5000 + FILTERED_FD, lib.MGW_E2E_P05, 1, 0)
        lib.mgw_e2e_init(self._crc_ack, 0x5000 + TUNE_ACK, lib.MGW_E2E_P11, 1, 0)
        self._rows: list[tuple] = []
        self.frames = self.error_frame_count = self.node_rejected = 0
        self.controller: dict = {}
        self.end_of_stream = False

    def handle(self, msg: can.Message) -> None:
        self.frames += 1
        now = self.clock()
        mid = msg.arbitration_id
        if not (msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame):
            data = bytes(msg.data or b"")
            n = len(self.channels)
            if FILTERED_BASE <= mid < FILTERED_BASE + n:
                ch = self.channels[mid - FILTERED_BASE]
                ch.filtered(data, now)
                self._collect(ch)
                return
            if mid == FILTERED_FD and len(data) == 64:
                st = lib.mgw_unpack_filtered_sample_fd(data, len(data), self._fd, self._counter)
                if st == lib.MGW_FRAME_WRONG_CRC:
                    lib.mgw_e2e_record_wrong_crc(self._crc_fd)
                    self.node_rejected += 1
                    return
                if self._fd.mode < n:
                    ch = self.channels[self._fd.mode]
                    ch.filtered_fd(self._fd, self._counter[0], st, now)
                    self._collect(ch)
                    return
            if mid == TUNE_ACK and len(data) == 8:
                st = lib.mgw_unpack_tune_ack(data, len(data), self._ack, self._counter)
                if st == lib.MGW_FRAME_WRONG_CRC:
                    lib.mgw_e2e_record_wrong_crc(self._crc_ack)
                    self.node_rejected += 1
                    return
                if self._ack.mode < n:
                    ch = self.channels[self._ack.mode]
                    ch.ack(self._ack, self._counter[0], st, now)
                    self._collect(ch)
                    return
        if msg.is_error_frame:
            self.error_frame_count += 1
            if self.error_frames == "socketcan":
                err = controller_error(msg)
                for event in err.events():
                    self.controller[event] = self.controller.get(event, 0) + 1
                if err.bus_off:
                    self._stale_all(now, publish=False)
        frame = self.decoder.decode(msg, now)
        if not frame.ok:
            self.node_rejected += 1
            return
        if frame.message == "Heartbeat_ACCEL" and frame.signals.get("EndOfStream"):
            for ch in self.channels:
                ch.finish()
                self._collect(ch)
            self.end_of_stream = True

    def check_stale(self, now: float) -> None:
        """Flag the modes without a filtered sample for ``stale_after`` s (once per silence)."""
        for ch in self.channels:
            if ch.stale_due(now):
                self._mark_stale(ch, now, publish=True)

    def _stale_all(self, now: float, publish: bool) -> None:
        for ch in self.channels:
            if not ch.c.stale and ch.c.have_rx:
                self._mark_stale(ch, now, publish)

    def _mark_stale(self, ch: Channel, now: float, publish: bool) -> None:
        ch.mark_stale(publish)
        self._collect(ch)
        polled = self.clock()  # E2E supervision of every stream, at the time of the mark
        for other in self.channels:
            other.poll(polled)
        self.decoder.poll(polled)

    def _collect(self, ch: Channel) -> None:
        sink = self.sink
        for row in ch.rows():
            self._rows.append(row)
            if sink is not None:
                sink.write(*row)
        for frame in ch.frames():
            self.bus.send(frame)

    # -------------------------------------------------------------- counters
    def e2e(self) -> dict:
        total = {name: 0 for name in E2E_FIELDS}
        parts = [ch.e2e() for ch in self.channels]
        parts.append(vars(self.decoder.totals()))
        for c in (self._crc_fd, self._crc_ack):
            parts.append({name: int(getattr(c.counters, name)) for name in E2E_FIELDS})
        for part in parts:
            for name in E2E_FIELDS:
                total[name] += part[name]
        return total

    def stats(self) -> dict:
        total = {name: 0 for name in STAT_FIELDS}
        for ch in self.channels:
            for name, v in ch.stats().items():
                total[name] += v
        total["rejected_frames"] += self.node_rejected
        return total

    def rows(self) -> np.ndarray:
        return np.array(self._rows, dtype=ROW_DTYPE)
