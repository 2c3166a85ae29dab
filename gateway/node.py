"""The gateway node: filtered samples from the bus -> C kernel (software part) -> results.

Data flow, one way: bus -> ``protocol.Decoder`` (E2E) -> one ``kernel.ModeEstimator`` per mode
-> result rows -> sinks (CSV, ModalResult frames on the bus). The only thing sent back
upstream is what the kernel decides: a TuneRequest when a mode has drifted from its filter.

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
(a node fed by frames that no accelerator sends, as in ``bench-gateway``). None of this is
on the common path: the retries run on the loop's 0.2 s checks.

Common path. A classic FilteredSample frame of the active filter with the next alive
counter and the next instant, while no retune is acknowledged or due for a retry and nothing
is owed to the mode (stash, carried flags, a stale mark), is handled by one C call,
``mgw_link_filtered`` (csrc/mgw_link.c): unpack, E2E count in the Decoder's own (C) checker,
estimator update, ModalResult A and B packed with the Encoder's counters. While a mode is on
that path ("hot"), its place in the stream, its last two values, its result counters and its
estimate count live in its ``mgw_link_io``; the node takes them back (``_cool``) before
anything else touches the mode (a frame the call declines, a TuneAck, a stale mark, a bus
failure, the end of stream, :meth:`sync`) and hands them over again (``_heat``) once nothing
is owed to it. Every other frame takes the general path above, so both give the same bytes,
estimates and counters (tests/test_link_fastpath.py); ``fast=False`` turns the common path
off.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import can
import numpy as np

from .config import NODE_INVALID_MASK, STATUS_BITS, TrackerConfig
from .kernel import ModeEstimator
from .protocol import AckStatus, Decoder, Encoder, ResultStatus
from .protocol.controller import controller_error
from .protocol.e2e import c_ticks
from .protocol.frame import Frame
from .reference import ar2_from_modal
from .results import ROW_DTYPE

#: Resolution of TuneRequest.FreqHz (the DBC's factor).
TUNE_FREQ_STEP = 1e-4
#: RequestId of the start-up TuneRequests; the retune path uses 1 .. 255.
STARTUP_REQUEST_ID = 0
_MAX_CONFIGURE_INTERVAL = 2.0  # s: the longest wait between two sends of a start-up request
_HEARTBEAT_REPEAT = 0.2  # s: Heartbeat_GATEWAY again while no filtered sample has come

_VALID, _RETUNING = int(ResultStatus.VALID), int(ResultStatus.RETUNING)
_RETUNING_BIT = STATUS_BITS["retuning"]
_NO_LIMIT = 2**63 - 1  # mgw_link_io.defer_after: no retry due


@dataclass
class ModeLink:
    """Gateway-side state of one mode."""

    estimator: ModeEstimator
    stash: tuple[int, float] | None = None  # active output waiting for its pending partner
    request_id: int | None = None
    request_freq: float = 0.0
    request_index: int = 0  # index of the instant at which the request was (re)sent
    retries: int = 0
    ack_index: int | None = None  # E: first index with pending outputs
    last_index: int | None = None  # index of the last instant fed to the kernel
    offset: int = 0  # added to stream indices for the result times (after a backward resync)
    history: tuple[float, float] | None = None  # the last two active outputs fed, newest first
    last_rx: float | None = None  # monotonic time of the last filtered sample
    stale: bool = False
    carry: int = 0  # node status bits for the next estimate
    early: tuple[int, float] | None = None  # a pending output that came before its active one
    io: object = None  # mgw_link_io of the common path (None: general path only)
    stream: tuple | None = None  # the Decoder's (C checker, unwrapper) of this mode's stream, once made
    estimates: int = 0  # estimates of this mode so far (for publish_every)
    mode: int = 0
    hot: bool = False  # on the common path: io holds last_index, history, counters, estimates
    cstate: object = None  # the estimator's and the checker's C state, while hot
    cchecker: object = None


@dataclass
class GatewayStats:
    frames: int = 0
    common_frames: int = 0  # of which handled by the C common path (mgw_link_filtered)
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
    rejected_frames: int = 0  # frames the decoder did not pass (E2E or frame errors)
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
    """Runs the kernel's per-sample part for every mode on the frames of an accelerator."""

    def __init__(self, bus: can.BusABC, configs: list[TrackerConfig], sink=None, publish: bool = True,
                 ack_timeout: int = 25, max_retries: int = 3, idle_timeout: float = 10.0,
                 max_bridge: int = 64, stale_after: float = 1.0, reopen=None,
                 reconnect_timeout: float = 10.0, fast: bool = True, publish_every: int = 1,
                 keep_rows: bool = True, error_frames: str | None = "socketcan",
                 configure: bool = True, configure_timeout: float | None = None,
                 configure_retry: float = 0.2):
        """``reopen()``, if given, opens the bus again after it failed (an unplugged serial
        adapter, a bus interface gone): the node keeps its estimators and retries for
        ``reconnect_timeout`` seconds before giving up with BusLost.

        ``ack_timeout``, ``publish`` and ``publish_every`` are fixed at construction (the
        common path holds copies of them).

        ``publish_every``: ModalResult frames carry the 1st, (N+1)th, (2N+1)th ... estimate of
        each mode (a stale mark is always sent); the sink and :meth:`rows` get every one.

        ``keep_rows=False``: the node keeps no rows in memory (:meth:`rows` is then an error),
        only the sink and ``latest`` get them: what a gateway that runs for days needs (two
        modes at 125 estimates/s would otherwise keep about 5 GB a day).

        ``error_frames``: how the bus's error frames encode the controller's reports:
        ``"socketcan"`` (linux/can/error.h, what python-can's socketcan backend delivers; see
        ``protocol.controller``) or None (count error frames, decode nothing)."""
        if error_frames not in ("socketcan", None):
            raise ValueError(f"error_frames must be 'socketcan' or None, got {error_frames!r}")
        self.error_frames = error_frames
        if isinstance(publish_every, bool) or not isinstance(publish_every, int) or publish_every < 1:
            raise ValueError(f"publish_every must be an integer >= 1, got {publish_every!r}")
        self.publish_every = publish_every
        self.bus = bus
        self.reopen = reopen
        self.reconnect_timeout = reconnect_timeout
        self.configs = configs
        self.fs = configs[0].fs
        self.sink = sink
        self.publish = publish
        self.ack_timeout = ack_timeout
        self.max_retries = max_retries
        self.idle_timeout = idle_timeout
        self.max_bridge = max_bridge
        self.stale_after = stale_after
        self.configure_at_start = configure
        self.configure_timeout = idle_timeout if configure_timeout is None else configure_timeout
        if not (configure_retry > 0 and self.configure_timeout > 0):
            raise ValueError(f"configure_retry and configure_timeout must be positive, got "
                             f"{configure_retry!r}, {configure_timeout!r}")
        self.configure_retry = configure_retry
        self._startup: _Startup | None = None
        self.links = [ModeLink(ModeEstimator(c), mode=m) for m, c in enumerate(configs)]
        self.encoder = Encoder()
        self.decoder = Decoder()
        self.stats = GatewayStats()
        self._next_request_id = 1
        self._rows: list[tuple] | None = [] if keep_rows else None
        self.latest: dict[int, tuple] = {}  # mode -> (time_s, estimate tuple)
        self._fast_ids: dict[int, int] = {}  # CAN ID of FilteredSample_Mxx -> mode (common path built)
        self._hot: dict[int, ModeLink] = {}  # CAN ID -> link, for the links on the common path
        if fast:
            self._setup_fast()

    def _setup_fast(self) -> None:
        """Give every mode the C common path, if the C codec and the double kernel are built."""
        try:
            from ._mgw_kernel import ffi, lib
        except ImportError:  # pragma: no cover - only without the compiled kernel
            return
        if not hasattr(lib, "mgw_link_filtered"):  # pragma: no cover
            return
        self._link_filtered = lib.mgw_link_filtered
        self._link_buffer = ffi.buffer
        self._link_done, self._link_fed = lib.MGW_LINK_DONE, lib.MGW_LINK_FED
        for mode, link in enumerate(self.links):
            if not self.decoder.has_filtered_stream(mode) or link.estimator.precision != "double":
                continue
            io = ffi.new("mgw_link_io *")
            io.mode = mode
            io.invalid_mask = NODE_INVALID_MASK
            io.retuning_mask = _RETUNING_BIT
            link.io = io
            self._fast_ids[0x200 + mode] = mode
        self._result_ids = self.encoder.modal_result_ids
        self._decoder_clock = self.decoder.clock

    def _heat(self, mode: int) -> None:
        """Put ``mode`` on the common path if nothing is owed to it: its place in the stream,
        history, result counters and estimate count move into its mgw_link_io."""
        link = self.links[mode]
        if link.hot or link.io is None:
            return
        stream = link.stream
        if stream is None:  # the Decoder makes the stream's checker at its first frame
            stream = link.stream = self.decoder.filtered_stream(mode)
            if stream is None:
                return
        checker, unwrap = stream
        if (link.stash is not None or link.early is not None or link.carry or link.history is None
                or link.last_index is None or unwrap.previous is None or link.stale
                or link.ack_index is not None):
            return
        io = link.io
        if link.request_id is None:
            io.allow_pending = 0
            io.defer_after = _NO_LIMIT
        else:  # requested, not acknowledged: fed alone until the retry is due
            d = link.estimator.decimation
            io.allow_pending = 1
            io.defer_after = math.floor(link.request_index + self.ack_timeout * d)  # the retry's test
        io.last_index = link.last_index
        io.unwrap_prev = unwrap.previous
        io.value, io.previous = link.history
        io.counter_a, io.counter_b = self.encoder.result_counters(mode)
        io.estimates = link.estimates
        io.publish_every = self.publish_every if self.publish else 0
        link.cstate = link.estimator.state
        link.cchecker = checker.cdata
        link.hot = True
        self._hot[0x200 + mode] = link

    def _cool(self, mode: int) -> None:
        """Take ``mode`` off the common path: its state back from its mgw_link_io."""
        link = self.links[mode]
        if not link.hot:
            return
        io = link.io
        link.last_index = io.last_index
        link.stream[1].previous = io.unwrap_prev
        link.history = (io.value, io.previous)
        self.encoder.set_result_counters(mode, io.counter_a, io.counter_b)
        link.estimates = io.estimates
        link.hot = False
        link.cstate = link.cchecker = None
        del self._hot[0x200 + mode]

    def sync(self) -> None:
        """Bring every mode's Python-side state up to date (the common path keeps it in C);
        the modes return to the common path at their next frame."""
        for mode in range(len(self.links)):
            self._cool(mode)

    # ------------------------------------------------------------------ main loop
    def run(self, max_seconds: float | None = None, progress=None, stop=None) -> GatewayStats:
        """Serve the bus until the accelerator's end of stream (or the time limit).

        ``progress(node)`` is called about once a second of wall time. ``stop``, if given,
        is polled between frames (at least every 0.2 s): once true, the run ends as at the
        end of stream, with ``stats.stopped`` set (see gateway.stopping).
        """
        try:
            self._serve(max_seconds, progress, stop)
        finally:
            self.sync()  # BusSilent, BusLost, the time limit: the mirrors are up to date
        self.stats.e2e = self.decoder.totals().as_dict()
        self.stats.frame_errors = {k.value if hasattr(k, "value") else str(k): v
                                   for k, v in self.decoder.frame_errors.items()}
        return self.stats

    def _serve(self, max_seconds: float | None, progress, stop) -> None:
        start = last = shown = checked = time.monotonic()
        if self.configure_at_start and not self.stats.configured and self._startup is None:
            self.configure(start)
        while not self.stats.end_of_stream:
            if stop is not None and stop():
                self.stats.stopped = True
                break
            now = time.monotonic()
            if max_seconds is not None and now - start > max_seconds:
                break
            if progress is not None and now - shown >= 1.0:
                progress(self)
                shown = now
            try:
                msg = self.bus.recv(timeout=0.2)
            except (can.CanError, OSError) as exc:
                self._reconnect(exc)
                last = time.monotonic()
                continue
            if msg is None:
                now = time.monotonic()
                self.check_stale(now)
                if self._startup is not None:
                    self._configure_tick(now)
                if now - last > self.idle_timeout:
                    raise BusSilent(f"no frame for {self.idle_timeout:g} s")
                continue
            last = time.monotonic()
            self.handle(msg)
            if last - checked > 0.2:
                self.check_stale(last)
                if self._startup is not None:
                    self._configure_tick(last)
                checked = last

    # ------------------------------------------------------------------ start-up configuration
    def configure(self, now: float | None = None) -> None:
        """Start the start-up handshake: every mode's TuneRequest with RequestId 0 (module doc).

        :meth:`run` calls it (``configure=True``) and completes it as frames arrive; called
        by hand, it only sends the requests, and ``run(...)`` then waits for the answers.
        """
        now = time.monotonic() if now is None else now
        self._startup = _Startup(deadline=now + self.configure_timeout,
                                 next_send=now + self.configure_retry, interval=self.configure_retry)
        for mode in range(len(self.links)):
            self._send_startup_request(mode)

    def _send_startup_request(self, mode: int) -> None:
        cfg = self.configs[mode]
        fw = round(cfg.f0 / TUNE_FREQ_STEP) * TUNE_FREQ_STEP  # as _request rounds a retune
        self.stats.configure_requests += 1
        self._send(self.encoder.tune_request(mode, fw, cfg.cycles, STARTUP_REQUEST_ID))

    def _send_gateway_heartbeat(self) -> None:
        self._send(self.encoder.status("GATEWAY", self.encoder.frames_sent, self.decoder.error_count()))

    def _configure_tick(self, now: float) -> None:
        """The handshake's timers (on the loop's 0.2 s checks): resends, heartbeat, the bound."""
        s = self._startup
        if not s.heartbeat_sent:
            missing = [m for m in range(len(self.links)) if m not in s.acked]
            if now >= s.deadline:
                if s.streaming:  # streams on its own configuration, never answers: track it as is
                    self.stats.configure_unanswered = len(missing)
                    self._startup = None
                    return
                raise ConfigureError(
                    f"the accelerator did not acknowledge the start-up TuneRequest of mode"
                    f"{'s' if len(missing) > 1 else ''} {', '.join(map(str, missing))} within "
                    f"{self.configure_timeout:g} s ({s.sends} sends each) and sent no filtered sample")
            if now >= s.next_send:
                for mode in missing:
                    self.stats.configure_retries += 1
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
        if len(s.acked) == len(self.links):
            self._send_gateway_heartbeat()  # configuration complete: the accelerator may stream
            s.heartbeat_sent = True
            s.next_send = time.monotonic() + _HEARTBEAT_REPEAT
            s.deadline = time.monotonic() + self.configure_timeout
            self._configured()

    def _configured(self) -> None:
        s = self._startup
        if s.heartbeat_sent and s.streaming:
            self.stats.configured = True
            self._startup = None

    def handle(self, msg: can.Message) -> None:
        """Decode one frame and act on it."""
        link = self._hot.get(msg.arbitration_id)
        if (link is not None and not (msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame)
                and self._handle_common(link, msg)):
            return
        # The general path: the frame's mode (known from its ID) leaves the common path
        # while its frame is decoded and handled, and rejoins it if nothing is owed to it.
        mode = self._fast_ids.get(msg.arbitration_id)
        if mode is not None:
            self._cool(mode)
        self._handle_general(msg)
        if mode is not None:
            self._heat(mode)

    def _handle_general(self, msg: can.Message) -> None:
        self.stats.frames += 1
        if msg.is_error_frame:
            self.stats.error_frames += 1
            if self.error_frames == "socketcan":
                self._on_controller_error(controller_error(msg))
        frame = self.decoder.decode(msg)
        if not frame.ok:
            self.stats.rejected_frames += 1
            return
        if frame.name == "FilteredSample":
            mode = frame.mode
            if mode is None or mode >= len(self.links):
                return
            if self._startup is not None:
                self._startup.streaming = True
                self._configured()
            self._cool(mode)  # an FD frame of the mode (another ID)
            pending = bool(frame.signals.get("Pending", 0))
            for index, value in frame.samples:
                self._on_filtered(mode, index, value, pending)
            self._heat(mode)
        elif frame.name == "TuneAck":
            mode = frame.signals.get("Mode")
            if frame.signals.get("RequestId") == STARTUP_REQUEST_ID:  # no retune uses it
                if self._startup is not None and mode is not None and mode < len(self.links):
                    self._on_startup_ack(frame.signals)
                return
            if mode is not None and mode < len(self.links):
                self._cool(mode)
                self._on_ack(frame.signals)
                self._heat(mode)
        elif frame.message == "Heartbeat_ACCEL" and frame.signals.get("EndOfStream"):
            self.sync()
            self._finish_stashes()
            self.stats.end_of_stream = True

    def _handle_common(self, link: ModeLink, msg: can.Message) -> bool:
        """The common path (see the module doc); False if it declined the frame untouched."""
        io = link.io
        now = self._decoder_clock()
        io.now = c_ticks(now)
        data = bytes(msg.data or b"")
        rc = self._link_filtered(link.cstate, link.cchecker, data, len(data), io)
        if rc != self._link_done and rc != self._link_fed:
            return False
        stats = self.stats
        stats.frames += 1
        stats.common_frames += 1
        link.last_rx = now if self._decoder_clock is time.monotonic else time.monotonic()
        e = io.est
        est = (e.freq_hz, e.damping, e.freq_sigma_hz, e.damping_sigma, e.wavelet_freq_hz, e.status)
        mode = link.mode
        if rc == self._link_fed:  # fed, but the estimator asks for an action (or non-finite)
            self._cool(mode)
            self._after_update(mode, link.last_index, io.action, est)
            self._heat(mode)
            return True
        self._store(mode, link, io.index, est)  # the estimate count is mgw_link_filtered's
        if io.published:
            self.encoder.frames_sent += 2  # packed in C with the Encoder's counters
            id_a, id_b = self._result_ids
            buffer = self._link_buffer
            self._send(Frame.classic(id_a, buffer(io.frame_a)))
            self._send(Frame.classic(id_b, buffer(io.frame_b)))
        return True

    # ------------------------------------------------------------------ per mode
    def check_stale(self, now: float) -> None:
        """Flag the modes without a filtered sample for ``stale_after`` s (once per silence)."""
        for mode, link in enumerate(self.links):
            if link.stale or link.last_rx is None or now - link.last_rx <= self.stale_after:
                continue
            self._mark_stale(mode, publish=self.publish)

    def _mark_stale(self, mode: int, publish: bool) -> None:
        """Flag ``mode``'s last estimate stale (and publish it so flagged) until fresh data."""
        link = self.links[mode]
        self._cool(mode)
        link.stale = True
        self.stats.stale_events += 1
        self.decoder.poll()
        if mode in self.latest:
            t, est = self.latest[mode]
            est = (*est[:5], est[5] | STATUS_BITS["stale"])
            self.latest[mode] = (t, est)
            if publish:
                self._publish(mode, link.last_index or 0, est)

    def _on_controller_error(self, err) -> None:
        """Count what the controller reported. Bus-off: the controller receives nothing more
        until it restarts, so every mode's last estimate is stale at once (not published:
        nothing can be sent); fresh samples after the restart clear it as after a silence."""
        counts = self.stats.controller
        for event in err.events():
            counts[event] = counts.get(event, 0) + 1
        if err.bus_off:
            for mode, link in enumerate(self.links):
                if not link.stale and link.last_rx is not None:
                    self._mark_stale(mode, publish=False)

    def _on_filtered(self, mode: int, index: int, value: float, pending: bool) -> None:
        link = self.links[mode]
        link.last_rx = time.monotonic()
        link.stale = False
        if pending:
            if link.stash is not None and link.stash[0] == index:
                _, y = link.stash
                link.stash = None
                self._update(mode, index, y, value)
            else:  # FD frames batch each filter separately: the active output may follow
                link.early = (index, value)
            return
        newest = link.stash[0] if link.stash is not None else link.last_index
        d = link.estimator.decimation
        if newest is not None and newest - self.max_bridge * d <= index <= newest:
            self.stats.late_samples += 1  # repeated, or overtaken by newer ones
            return
        if link.early is not None and link.early[0] < index:
            link.early = None  # a pending output whose active partner is gone: it can never pair
        if link.stash is not None:
            # The pending partner of the stashed instant never came: abandon the transition.
            stashed_index, y = link.stash
            link.stash = None
            link.estimator.cancel_retune()
            self._clear_request(link)
            self.stats.transitions_lost += 1
            self._update(mode, stashed_index, y, None)
        if link.last_index is not None and index != link.last_index + d:
            self._bridge(mode, index)
        if link.estimator.pending_outputs_needed and link.ack_index is not None and index >= link.ack_index:
            if link.early is not None and link.early[0] == index:
                _, y_pending = link.early
                link.early = None
                self._update(mode, index, value, y_pending)
                return
            link.stash = (index, value)
            return
        self._update(mode, index, value, None)

    def _bridge(self, mode: int, index: int) -> None:
        """Bridge the gap before ``index`` with predicted outputs, or resynchronise."""
        link = self.links[mode]
        d = link.estimator.decimation
        step = index - link.last_index
        missing = step // d - 1
        if step > 0 and step % d == 0 and missing <= self.max_bridge and link.history is not None:
            if link.request_id is not None and link.ack_index is not None:
                link.estimator.cancel_retune()  # no pending outputs for the missing instants
                self._clear_request(link)
                self.stats.transitions_lost += 1
            self.stats.gaps += 1
            a1, a2 = self._ar2(mode)
            for _ in range(missing):
                y1, y2 = link.history
                link.carry |= STATUS_BITS["bridged"]
                self.stats.samples_bridged += 1
                self._update(mode, link.last_index + d, a1 * y1 + a2 * y2, None)
            return
        # A jump no gap explains: start the mode afresh on the new stream.
        self.stats.resyncs += 1
        if step < 0:
            link.offset += link.last_index + d - index
        link.estimator = ModeEstimator(link.estimator.config)
        self._clear_request(link)
        link.stash = None
        link.early = None
        link.history = None
        link.last_index = None
        link.carry |= STATUS_BITS["resync"]

    def _ar2(self, mode: int) -> tuple[float, float]:
        """AR(2) coefficients (a1, a2) of the last estimate at the decimated rate."""
        link = self.links[mode]
        f = z = float("nan")
        if mode in self.latest:
            f, z = self.latest[mode][1][:2]
        td = link.estimator.decimation / self.fs
        if not (math.isfinite(f) and 0 < f < 0.5 / td and math.isfinite(z) and 0 <= z < 1):
            f, z = link.estimator.wavelet_freq_hz, 0.02
        return ar2_from_modal(f, z, td)

    def _finish_stashes(self) -> None:
        for mode, link in enumerate(self.links):
            if link.stash is not None:
                index, y = link.stash
                link.stash = None
                link.estimator.cancel_retune()
                self._update(mode, index, y, None)

    def _update(self, mode: int, index: int, y: float, y_pending: float | None) -> None:
        link = self.links[mode]
        action, est = link.estimator.update(y, y_pending)
        link.last_index = index
        link.history = (y, link.history[0] if link.history is not None else 0.0)
        self._after_update(mode, index, action, est)

    def _after_update(self, mode: int, index: int, action: int, est: tuple) -> None:
        """What follows an estimator update: carried flags, the retune handshake, the result."""
        link = self.links[mode]
        if link.carry:
            est = (*est[:5], est[5] | link.carry)
            link.carry = 0
        # The tune request goes out before this instant's result: an accelerator that paces
        # itself on results then applies it at its very next instant, as the offline tracker.
        if action == 1:  # MGW_ACT_START
            self._request(mode, index)
        elif action == 2:  # MGW_ACT_SWAP
            self.stats.retunes += 1
            self._clear_request(link)
        elif link.request_id is not None and link.ack_index is None:
            if index - link.request_index > self.ack_timeout * link.estimator.decimation:
                self._retry(mode, index)
        self._emit(mode, index, est)

    def _request(self, mode: int, index: int) -> None:
        link = self.links[mode]
        wanted = link.estimator.pending_freq_hz
        fw = round(wanted / TUNE_FREQ_STEP) * TUNE_FREQ_STEP
        try:
            link.estimator.retarget(fw)
        except ValueError:
            fw = wanted
        link.request_id = self._next_request_id
        self._next_request_id = self._next_request_id % 255 + 1
        link.request_freq = fw
        link.request_index = index
        link.retries = 0
        link.ack_index = None
        self.stats.tune_requests += 1
        self._send(self.encoder.tune_request(mode, fw, self.configs[mode].cycles, link.request_id))

    def _retry(self, mode: int, index: int) -> None:
        link = self.links[mode]
        if link.retries >= self.max_retries:
            link.estimator.cancel_retune()
            self._clear_request(link)
            self.stats.tunes_abandoned += 1
            return
        link.retries += 1
        link.request_index = index
        self.stats.tune_retries += 1
        self._send(self.encoder.tune_request(mode, link.request_freq, self.configs[mode].cycles,
                                             link.request_id))

    def _on_ack(self, signals) -> None:
        mode = signals.get("Mode")
        if mode is None or mode >= len(self.links):
            return
        link = self.links[mode]
        if link.request_id is None or signals.get("RequestId") != link.request_id or link.ack_index is not None:
            return
        if signals.get("AckStatus") != AckStatus.APPLIED:
            link.estimator.cancel_retune()
            self._clear_request(link)
            self.stats.tunes_abandoned += 1
            return
        link.ack_index = int(signals["EffectiveIndex"])

    @staticmethod
    def _clear_request(link: ModeLink) -> None:
        link.request_id = None
        link.ack_index = None
        link.retries = 0

    # ------------------------------------------------------------------ results
    def _emit(self, mode: int, index: int, est: tuple) -> None:
        isfinite = math.isfinite
        if not (isfinite(est[0]) and isfinite(est[1]) and isfinite(est[2]) and isfinite(est[3])
                and isfinite(est[4])):
            self.stats.nonfinite += 1
            est = (*(v if math.isfinite(v) else 0.0 for v in est[:5]), est[5] | STATUS_BITS["nonfinite"])
        link = self.links[mode]
        publish = self.publish and link.estimates % self.publish_every == 0
        self._record(mode, link, index, est)
        if publish:
            self._publish(mode, index, est)

    def _record(self, mode: int, link: ModeLink, index: int, est: tuple) -> None:
        """One estimate of ``mode`` into the mode's count, the rows, ``latest`` and the sink."""
        link.estimates += 1
        self._store(mode, link, index, est)

    def _store(self, mode: int, link: ModeLink, index: int, est: tuple) -> None:
        """One estimate into the rows, ``latest``, the sink and the node's count."""
        t = (index + link.offset) / self.fs
        self.stats.estimates += 1
        if self._rows is not None:
            self._rows.append((t, mode, *est))
        self.latest[mode] = (t, est)
        if self.sink is not None:
            self.sink.write(t, mode, *est)

    def _publish(self, mode: int, index: int, est: tuple) -> None:
        f, z, sf, sz, fw, status = est
        flags = 0 if status & NODE_INVALID_MASK else _VALID
        if status & _RETUNING_BIT:
            flags |= _RETUNING
        for m in self.encoder.modal_result(mode, f, z, sf, sz, status=flags, index=index):
            self._send(m)

    def _send(self, msg: can.Message) -> None:
        try:
            self.bus.send(msg)
        except (can.CanError, OSError) as exc:
            self.stats.send_failures += 1
            self._reconnect(exc)

    def _reconnect(self, exc: Exception) -> None:
        """The bus failed: mark every mode stale and open it again, or raise BusLost."""
        self.sync()
        if self.reopen is None:
            raise BusLost(f"bus failed: {exc}") from exc
        self.stats.bus_failures += 1
        for link in self.links:
            link.carry |= STATUS_BITS["stale"]
        try:
            self.bus.shutdown()
        except Exception:  # the old bus is gone; nothing more to release
            pass
        deadline = time.monotonic() + self.reconnect_timeout
        while True:
            try:
                self.bus = self.reopen()
                self.stats.reconnects += 1
                return
            except (can.CanError, OSError, ValueError) as again:
                if time.monotonic() >= deadline:
                    raise BusLost(f"bus failed ({exc}) and did not come back within "
                                  f"{self.reconnect_timeout:g} s: {again}") from exc
                time.sleep(0.2)

    def rows(self) -> np.ndarray:
        """All result rows so far (ROW_DTYPE)."""
        if self._rows is None:
            raise RuntimeError("this node keeps no rows (keep_rows=False): they went to its sink")
        return np.array(self._rows, dtype=ROW_DTYPE)
