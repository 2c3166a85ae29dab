"""The gateway node: frames from the bus -> one C channel per mode -> results.

Data flow, one way: bus -> the mode's ``mgw_channel`` (csrc/mgw_channel.c, bound in
gateway.channel; one C call per frame) -> result rows -> sinks (CSV, ModalResult frames on
the bus). The only thing sent back upstream is what a channel decides: a TuneRequest when its
mode has drifted from its filter. The node keeps no per-mode state: it routes frames by CAN
ID (FilteredSample_Mxx by its ID, FilteredSampleFD and TuneAck by the mode they carry), sends
what the channels return, and does what only a host does: the receive loop, idle and stale
timing, reconnecting a bus, the start-up handshake's timers, controller error frames. Frames
that are no channel's (heartbeats, a DAQ's raw samples, unknown IDs) go through the protocol
Decoder, for the end of stream and the counters.

What each channel does (all of it in C; tests/test_channel.py holds it, frame for frame,
to tests/reference_node.py, the Python implementation this replaced):

Retune handshake, per mode: the kernel asks for a filter at f (MGW_ACT_START); the node
rounds f to the TuneRequest's resolution, retargets the kernel to that value and sends the
request. The accelerator answers TuneAck with the input index E from which it computes the
new filter alongside the old one (FilteredSample frames with Pending=1 at the same indices).
From E on, the node waits for both outputs of an instant before feeding the kernel; the kernel
swaps once it has the new filter's history (MGW_ACT_SWAP). A request not acknowledged within
``ack_timeout`` decimated instants is sent again, up to ``max_retries`` times, then abandoned
(the kernel will ask again). A transition that loses a pending frame is abandoned likewise.

Faults on the bus (see tests/test_faults.py), per mode, on the active filter's samples:

* A sample index that does not advance by the decimation D: a late or repeated instant
  (index not newer than the last one, by less than ``max_bridge`` instants) is dropped; a
  gap of up to ``max_bridge`` lost instants is bridged: each missing output is predicted
  from the last two with the AR(2) model of the last estimate, fed to the kernel and its
  estimate flagged ``bridged`` (invalid); any other jump (accelerator restarted with its
  indices from zero, a longer loss, an index off the decimation grid) resynchronises: the
  mode's estimator starts afresh (``resync``, then warm-up), a retune in flight is
  dropped, and after a backward jump the result times continue from the last one.
  A transition (retune) in progress when a gap occurs is abandoned.
* No filtered sample for ``stale_after`` seconds of wall time: the mode's last estimate is
  republished flagged ``stale`` (ModalResult without VALID) once, and the E2E supervision
  (NO_NEW_DATA) is polled.
* A non-finite estimate field (the kernel is not expected to produce one) is written as 0
  and flagged ``nonfinite``. Every frame the decoder does not pass as new, intact data is
  ignored.
* Error frames: the controller's reports (``protocol.controller``: bus-off, error passive,
  warnings, overflows, restarts, ...) are counted by name in ``stats.controller``. A bus-off
  flags every mode's last estimate ``stale`` at once (the controller is off the bus: no
  sample can arrive and no mark can be sent); the first fresh sample after the controller
  restarts clears it, and the E2E counters show what was lost meanwhile.

On clean input (indices advancing by D, no pause) none of this changes a result bit.

Start-up configuration (docs/protocol.md, "Start-up configuration"). ``run`` first sends,
for every mode, a TuneRequest with RequestId 0 (retunes use 1 .. 255), the mode's f0 rounded
to the request's 1e-4 Hz step as a retune rounds it, and its cycles; the kernel keeps its
exact f0, so an accelerator already running that filter changes nothing and the results are
those of ``track``. The handshake completes inside the receive loop, so frames that arrive
meanwhile (an accelerator that streams on its own configuration) are served as usual: a
request without its TuneAck is sent again after ``configure_retry`` s (the interval doubling
up to 2 s) until ``configure_timeout`` s have passed. Once every mode is acknowledged the node
sends Heartbeat_GATEWAY, which starts an accelerator that waits for its configuration, and
repeats it every 0.2 s until the first filtered sample. An accelerator that rejects a mode,
or stays silent for ``configure_timeout`` s, raises :class:`ConfigureError`; one that streams
without ever acknowledging (a source that does not implement the handshake) is tracked as it
streams, and counted in ``stats.configure_unanswered``. ``configure=False`` skips it all
(a node fed by frames that no accelerator sends, as in ``bench-gateway``). The requests are
packed by the channels (``mgw_channel_configure``); the retries run on the loop's 0.2 s ticks.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import can
import numpy as np

from .channel import (DATA_ID_ACK, DATA_ID_FD, FILTERED_BASE, FILTERED_FD, TUNE_ACK, Channel, e2e_counters, ffi,
                      lib)
from .config import STATUS_BITS, TrackerConfig
from .protocol import AckStatus, Decoder, Encoder
from .protocol.controller import controller_error
from .protocol.e2e import E2ECounters, c_ticks
from .protocol.frame import Frame
from .results import ROW_DTYPE
from .runner import reopen_bus, serve

#: RequestId of the start-up TuneRequests; the retune path uses 1 .. 255.
STARTUP_REQUEST_ID = 0
_MAX_CONFIGURE_INTERVAL = 2.0  # s: the longest wait between two sends of a start-up request
_HEARTBEAT_REPEAT = 0.2  # s: Heartbeat_GATEWAY again while no filtered sample has come
_STALE = STATUS_BITS["stale"]
#: GatewayStats fields that are the channels' counters added up.
_CHANNEL_SUMS = ("estimates", "retunes", "tune_requests", "tune_retries", "tunes_abandoned", "transitions_lost",
                 "samples_bridged", "gaps", "late_samples", "resyncs", "stale_events", "nonfinite")


@dataclass
class GatewayStats:
    frames: int = 0
    estimates: int = 0
    retunes: int = 0
    tune_requests: int = 0
    tune_retries: int = 0
    tunes_abandoned: int = 0
    transitions_lost: int = 0
    samples_bridged: int = 0  # lost instants predicted
    gaps: int = 0  # gaps bridged
    late_samples: int = 0  # repeated or out-of-order instants dropped
    resyncs: int = 0
    stale_events: int = 0
    error_frames: int = 0
    controller: dict = field(default_factory=dict)  # controller error events by name (error frames)
    rejected_frames: int = 0  # frames that were not new intact data (E2E, CRC, length, value)
    nonfinite: int = 0
    bus_failures: int = 0  # the bus raised on receive or send
    send_failures: int = 0
    reconnects: int = 0
    end_of_stream: bool = False
    stopped: bool = False  # run() ended on a stop request (SIGINT/SIGTERM), not the end of stream
    configured: bool = False  # every mode's start-up TuneRequest was acknowledged
    configure_requests: int = 0  # start-up TuneRequests sent (first sends and resends)
    configure_retries: int = 0  # of which resends
    configure_unanswered: int = 0  # modes never acknowledged by an accelerator that streamed anyway
    e2e: dict = field(default_factory=dict)
    frame_errors: dict = field(default_factory=dict)


class BusSilent(RuntimeError):
    """No frame arrived within the idle timeout."""


class BusLost(RuntimeError):
    """The bus failed and could not be opened again."""


class ConfigureError(BusSilent):
    """The accelerator did not take the start-up configuration: no TuneAck (and no frame)
    within ``configure_timeout``, a rejected mode, or no stream after the acknowledgements.
    A BusSilent, so that callers that handle a silent bus handle it too."""


@dataclass
class _Startup:
    """The start-up handshake in progress (see the module doc)."""

    deadline: float
    next_send: float
    interval: float
    acked: set = field(default_factory=set)
    sends: int = 1  # times each unacknowledged request has been sent
    heartbeat_sent: bool = False
    streaming: bool = False  # a filtered sample has come


class GatewayNode:
    """One C channel per mode behind a bus (see the module doc)."""

    def __init__(self, bus: can.BusABC, configs: list[TrackerConfig], sink=None, publish: bool = True,
                 ack_timeout: int = 25, max_retries: int = 3, idle_timeout: float = 10.0,
                 max_bridge: int = 64, stale_after: float = 1.0, reopen=None,
                 reconnect_timeout: float = 10.0, publish_every: int = 1,
                 keep_rows: bool = True, error_frames: str | None = "socketcan",
                 configure: bool = True, configure_timeout: float | None = None,
                 configure_retry: float = 0.2, clock=time.monotonic):
        """``reopen()``, if given, opens the bus again after it failed (an unplugged serial
        adapter, a bus interface gone): the node keeps its channels and retries for
        ``reconnect_timeout`` seconds before giving up with BusLost.

        ``publish_every``: ModalResult frames carry the 1st, (N+1)th, (2N+1)th ... estimate of
        each mode (a stale mark is always sent); the sink and :meth:`rows` get every one.

        ``keep_rows=False``: the node keeps no rows in memory (:meth:`rows` is then an error),
        only the sink and ``latest`` get them: what a gateway that runs for days needs (two
        modes at 125 estimates/s would otherwise keep about 5 GB a day).

        ``error_frames``: how the bus's error frames encode the controller's reports:
        ``"socketcan"`` (linux/can/error.h, what python-can's socketcan backend delivers; see
        ``protocol.controller``) or None (count error frames, decode nothing).

        ``clock``: seconds, for the frames' times (E2E supervision, stale marks)."""
        if error_frames not in ("socketcan", None):
            raise ValueError(f"error_frames must be 'socketcan' or None, got {error_frames!r}")
        if isinstance(publish_every, bool) or not isinstance(publish_every, int) or publish_every < 1:
            raise ValueError(f"publish_every must be an integer >= 1, got {publish_every!r}")
        if lib is None:  # pragma: no cover - only without the compiled kernel
            raise RuntimeError("the C kernel is not built (pip install -e .)")
        self.error_frames = error_frames
        self.publish_every = publish_every
        self.bus = bus
        self.reopen = reopen
        self.reconnect_timeout = reconnect_timeout
        self.configs = configs
        self.fs = configs[0].fs
        self.sink = sink
        self.publish = publish
        self.idle_timeout = idle_timeout
        self.stale_after = stale_after
        self.clock = clock
        self.configure_at_start = configure
        self.configure_timeout = idle_timeout if configure_timeout is None else configure_timeout
        if not (configure_retry > 0 and self.configure_timeout > 0):
            raise ValueError(f"configure_retry and configure_timeout must be positive, got "
                             f"{configure_retry!r}, {configure_timeout!r}")
        self.configure_retry = configure_retry
        self._startup: _Startup | None = None
        self._request_ids = ffi.new("uint8_t *", 1)  # one RequestId sequence for all modes
        self.channels = [Channel(c, m, publish=publish, publish_every=publish_every, ack_timeout=ack_timeout,
                                 max_retries=max_retries, max_bridge=max_bridge, stale_after=stale_after,
                                 request_ids=self._request_ids)
                         for m, c in enumerate(configs)]
        self._by_id = {FILTERED_BASE + m: ch for m, ch in enumerate(self.channels)}
        self.encoder = Encoder()  # the node's own frames (Heartbeat_GATEWAY)
        self.decoder = Decoder(clock=clock)  # the frames that are no channel's
        self._fd, self._ack = ffi.new("mgw_filtered_sample_fd *"), ffi.new("mgw_tune_ack *")
        self._counter = ffi.new("uint8_t *")
        # FD and TuneAck frames with a wrong CRC cannot be trusted to name their mode.
        self._crc_fd, self._crc_ack = ffi.new("mgw_e2e_checker *"), ffi.new("mgw_e2e_checker *")
        lib.mgw_e2e_init(self._crc_fd, DATA_ID_FD, lib.MGW_E2E_P05, 1, 0)
        lib.mgw_e2e_init(self._crc_ack, DATA_ID_ACK, lib.MGW_E2E_P11, 1, 0)
        self._stats = GatewayStats()
        self._node_rejected = 0  # frames no channel took that were not new intact data
        self._rows: list[tuple] | None = [] if keep_rows else None
        self.latest: dict[int, tuple] = {}  # mode -> (time_s, estimate tuple)
        self._filtered = lib.mgw_channel_filtered
        self._buffer = ffi.buffer

    @property
    def stats(self) -> GatewayStats:
        """The node's counters with the channels' added up (read them; the node writes them)."""
        st = self._stats
        sums = dict.fromkeys(_CHANNEL_SUMS, 0)
        rejected = 0
        for ch in self.channels:
            s = ch.c.stats
            for name in _CHANNEL_SUMS:
                sums[name] += getattr(s, name)
            rejected += s.rejected_frames
        for name, value in sums.items():
            setattr(st, name, int(value))
        st.rejected_frames = self._node_rejected + int(rejected)
        return st

    # ------------------------------------------------------------------ main loop
    def run(self, max_seconds: float | None = None, progress=None, stop=None) -> GatewayStats:
        """Serve the bus until the accelerator's end of stream (or the time limit), through the
        one receive loop of the live commands (gateway.runner).

        ``progress(node)`` is called about once a second of wall time. ``stop``, if given,
        is polled between bursts of frames: once true, the run ends as at the end of stream,
        with ``stats.stopped`` set (see gateway.stopping). A silent bus raises BusSilent, a
        bus that failed and could not be reopened BusLost.
        """
        st = self._stats
        try:
            if self.configure_at_start and not st.configured and self._startup is None:
                self.configure(self.clock())
            served = serve(self, self.idle_timeout, max_seconds=max_seconds, stop=stop,
                           progress=(lambda: progress(self)) if progress is not None else None,
                           reopen=self.reopen, reconnect_timeout=self.reconnect_timeout, clock=self.clock)
            st.reconnects += served.reconnects
            if served.reason == "stopped":
                st.stopped = True
            elif served.reason == "idle":
                raise BusSilent(served.detail)
            elif served.reason == "bus_lost":
                raise BusLost(served.detail)
        finally:
            st.e2e = self.e2e_totals().as_dict()
            st.frame_errors = {k.value if hasattr(k, "value") else str(k): v
                               for k, v in self.decoder.frame_errors.items()}
        return self.stats

    # the receive loop's handler interface (gateway.runner)
    @property
    def done(self) -> bool:
        return self._stats.end_of_stream

    def frame(self, msg: can.Message) -> bool:
        self.handle(msg)
        return True  # any frame is activity

    def tick(self, now: float) -> None:
        self.check_stale(now)
        if self._startup is not None:
            self._configure_tick(now)

    def bus_failed(self, exc: Exception) -> None:
        """The bus raised: every mode's next estimate is flagged stale (it is reopened next)."""
        if self.reopen is None:
            return
        self._stats.bus_failures += 1
        for ch in self.channels:
            ch.bus_failed()

    def drained(self) -> None:
        pass

    # ------------------------------------------------------------------ start-up configuration
    def configure(self, now: float | None = None) -> None:
        """Start the start-up handshake: every mode's TuneRequest with RequestId 0 (module doc).

        :meth:`run` calls it (``configure=True``) and completes it as frames arrive; called
        by hand, it only sends the requests, and ``run(...)`` then waits for the answers.
        """
        now = time.monotonic() if now is None else now
        self._startup = _Startup(deadline=now + self.configure_timeout,
                                 next_send=now + self.configure_retry, interval=self.configure_retry)
        for mode in range(len(self.channels)):
            self._send_startup_request(mode)

    def _send_startup_request(self, mode: int) -> None:
        """The mode's start-up TuneRequest, packed by its channel (the mode's TuneRequest
        stream has one alive counter, the channel's): f0 on the request's grid, its cycles."""
        ch = self.channels[mode]
        if lib.mgw_channel_configure(ch.c) != lib.MGW_CHANNEL_OK:
            cfg = self.configs[mode]
            raise ConfigureError(f"mode {mode}: {cfg.f0:g} Hz, {cfg.cycles:g} cycles do not fit a TuneRequest")
        self._stats.configure_requests += 1
        self._collect(ch)

    def _send_gateway_heartbeat(self) -> None:
        sent = self.encoder.frames_sent + sum(ch.c.stats.frames_sent for ch in self.channels)
        self._send(self.encoder.status("GATEWAY", sent, min(self.error_count(), 65535)))

    def _configure_tick(self, now: float) -> None:
        """The handshake's timers (on the loop's 0.2 s checks): resends, heartbeat, the bound."""
        s = self._startup
        if not s.heartbeat_sent:
            missing = [m for m in range(len(self.channels)) if m not in s.acked]
            if now >= s.deadline:
                if s.streaming:  # streams on its own configuration, never answers: track it as is
                    self._stats.configure_unanswered = len(missing)
                    self._startup = None
                    return
                raise ConfigureError(
                    f"the accelerator did not acknowledge the start-up TuneRequest of mode"
                    f"{'s' if len(missing) > 1 else ''} {', '.join(map(str, missing))} within "
                    f"{self.configure_timeout:g} s ({s.sends} sends each) and sent no filtered sample")
            if now >= s.next_send:
                for mode in missing:
                    self._stats.configure_retries += 1
                    self._send_startup_request(mode)
                s.sends += 1
                s.interval = min(2.0 * s.interval, _MAX_CONFIGURE_INTERVAL)
                s.next_send = now + s.interval
            return
        if now >= s.deadline:
            raise ConfigureError(f"the accelerator acknowledged every mode's start-up TuneRequest "
                                 f"but sent no filtered sample within {self.configure_timeout:g} s")
        if now >= s.next_send:  # the heartbeat may have been lost
            self._send_gateway_heartbeat()
            s.next_send = now + _HEARTBEAT_REPEAT

    def _on_startup_ack(self, signals) -> None:
        s = self._startup
        mode = signals["Mode"]
        if s.heartbeat_sent or mode in s.acked:
            return
        status = signals.get("AckStatus")
        if status == AckStatus.REJECTED_BUSY:
            return  # in a transition: the next resend asks again
        if status != AckStatus.APPLIED:
            cfg = self.configs[mode]
            name = getattr(status, "name", str(status))
            raise ConfigureError(f"the accelerator rejected the start-up configuration of mode {mode} "
                                 f"({cfg.f0:g} Hz, {cfg.cycles:g} cycles): {name} (it has fewer modes, "
                                 f"or cannot build that filter)")
        s.acked.add(mode)
        if len(s.acked) == len(self.channels):
            self._send_gateway_heartbeat()  # configuration complete: the accelerator may stream
            s.heartbeat_sent = True
            s.next_send = time.monotonic() + _HEARTBEAT_REPEAT
            s.deadline = time.monotonic() + self.configure_timeout
            self._configured()

    def _configured(self) -> None:
        s = self._startup
        if s.heartbeat_sent and s.streaming:
            self._stats.configured = True
            self._startup = None

    # ------------------------------------------------------------------ frames
    def handle(self, msg: can.Message) -> None:
        """Route one received frame to its channel (one C call) and send what it returns."""
        self._stats.frames += 1
        if not (msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame):
            mid = msg.arbitration_id
            ch = self._by_id.get(mid)
            if ch is not None:  # FilteredSample_Mxx: the common case
                data = bytes(msg.data or b"")
                rc = self._filtered(ch.c, data, len(data), c_ticks(self.clock()))
                if self._startup is not None and rc == lib.MGW_CHANNEL_OK:
                    self._startup.streaming = True
                    self._configured()
                self._collect(ch)
                return
            if mid == FILTERED_FD or mid == TUNE_ACK:
                if self._routed(msg, mid):
                    return
        if msg.is_error_frame:
            self._stats.error_frames += 1
            if self.error_frames == "socketcan":
                self._on_controller_error(controller_error(msg))
        frame = self.decoder.decode(msg)
        if not frame.ok:
            self._node_rejected += 1
            return
        if frame.message == "Heartbeat_ACCEL" and frame.signals.get("EndOfStream"):
            for ch in self.channels:
                ch.finish()
                self._collect(ch)
            self._stats.end_of_stream = True

    def _routed(self, msg: can.Message, mid: int) -> bool:
        """An FD or TuneAck frame to the channel of the mode it carries; False: not routable
        (wrong length, a mode without a channel), for the Decoder to count."""
        data = bytes(msg.data or b"")
        now = self.clock()
        n = len(self.channels)
        if mid == FILTERED_FD:
            if len(data) != 64:
                return False
            st = lib.mgw_unpack_filtered_sample_fd(data, 64, self._fd, self._counter)
            if st == lib.MGW_FRAME_WRONG_CRC:
                lib.mgw_e2e_record_wrong_crc(self._crc_fd)
                self._node_rejected += 1
                return True
            if self._fd.mode >= n:
                return False
            ch = self.channels[self._fd.mode]
            rc = ch.filtered_fd(self._fd, self._counter[0], st, now)
            if self._startup is not None and rc == lib.MGW_CHANNEL_OK:
                self._startup.streaming = True
                self._configured()
            self._collect(ch)
            return True
        if len(data) != 8:
            return False
        st = lib.mgw_unpack_tune_ack(data, 8, self._ack, self._counter)
        if st == lib.MGW_FRAME_WRONG_CRC:
            lib.mgw_e2e_record_wrong_crc(self._crc_ack)
            self._node_rejected += 1
            return True
        if self._ack.mode >= n:
            return False
        ch = self.channels[self._ack.mode]
        rc = ch.ack(self._ack, self._counter[0], st, now)
        self._collect(ch)
        if rc == lib.MGW_CHANNEL_OK and self._ack.request_id == STARTUP_REQUEST_ID and self._startup is not None:
            self._on_startup_ack({"Mode": int(self._ack.mode), "AckStatus": AckStatus(self._ack.ack_status)
                                  if self._ack.ack_status <= 2 else int(self._ack.ack_status)})
        return True

    def _collect(self, ch: Channel) -> None:
        """The rows and frames of the channel's last call: to the rows, ``latest``, the sink, the bus."""
        out = ch.c.out
        n = out.n_rows
        if n:
            rows, fs, mode, sink, keep = out.rows, self.fs, ch.mode, self.sink, self._rows
            latest = self.latest
            for k in range(n):
                r = rows[k]
                e = r.est
                t = r.time_index / fs
                est = (e.freq_hz, e.damping, e.freq_sigma_hz, e.damping_sigma, e.wavelet_freq_hz, e.status)
                if keep is not None:
                    keep.append((t, mode, *est))
                latest[mode] = (t, est)
                if sink is not None:
                    sink.write(t, mode, *est)
        n = out.n_frames
        if n:
            frames, buffer = out.frames, self._buffer
            for k in range(n):
                f = frames[k]
                self._send(Frame.classic(f.can_id, buffer(f.data, f.len)))

    # ------------------------------------------------------------------ per mode
    def check_stale(self, now: float) -> None:
        """Flag the modes without a filtered sample for ``stale_after`` s (once per silence)."""
        for ch in self.channels:
            if ch.stale_due(now):
                self._mark_stale(ch, publish=self.publish)

    def _mark_stale(self, ch: Channel, publish: bool) -> None:
        """Flag the mode's last estimate stale (and publish it so flagged) until fresh data;
        the E2E supervision of every stream is polled."""
        ch.mark_stale(publish)
        if ch.mode in self.latest:
            t, est = self.latest[ch.mode]
            self.latest[ch.mode] = (t, (*est[:5], est[5] | _STALE))
        self._collect(ch)
        now = self.clock()
        for other in self.channels:
            other.poll(now)
        self.decoder.poll(now)

    def _on_controller_error(self, err) -> None:
        """Count what the controller reported. Bus-off: the controller receives nothing more
        until it restarts, so every mode's last estimate is stale at once (not published:
        nothing can be sent); fresh samples after the restart clear it as after a silence."""
        counts = self._stats.controller
        for event in err.events():
            counts[event] = counts.get(event, 0) + 1
        if err.bus_off:
            for ch in self.channels:
                if not ch.c.stale and ch.c.have_rx:
                    self._mark_stale(ch, publish=False)

    def _send(self, msg: can.Message) -> None:
        try:
            self.bus.send(msg)
        except (can.CanError, OSError) as exc:
            self._stats.send_failures += 1
            self._reconnect(exc)

    def _reconnect(self, exc: Exception) -> None:
        """A send failed: mark every mode stale and open the bus again, or raise BusLost."""
        self.bus_failed(exc)
        bus, detail = reopen_bus(self.bus, exc, self.reopen, self.reconnect_timeout)
        if bus is None:
            raise BusLost(detail) from exc
        self.bus = bus
        self._stats.reconnects += 1

    # ------------------------------------------------------------------ counters and rows
    def e2e_totals(self) -> E2ECounters:
        """The E2E counters of every received stream added up (the channels' and the rest)."""
        total = self.decoder.totals()
        for ch in self.channels:
            total.add(ch.e2e())
        for c in (self._crc_fd, self._crc_ack):
            total.add(e2e_counters(c.counters))
        return total

    def error_count(self) -> int:
        """E2E errors plus frames of known IDs with a wrong length or a bad value."""
        return self.e2e_totals().errors + self.decoder.error_count() - self.decoder.totals().errors

    def rows(self) -> np.ndarray:
        """All result rows so far (ROW_DTYPE)."""
        if self._rows is None:
            raise RuntimeError("this node keeps no rows (keep_rows=False): they went to its sink")
        return np.array(self._rows, dtype=ROW_DTYPE)
