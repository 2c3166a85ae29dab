"""The gateway node: frames from the bus -> the C gateway node -> results.

Data flow, one way: bus -> ``mgw_gateway`` (csrc/mgw_gateway.c: one C call per frame, which
routes it to the ``mgw_channel`` of its mode, csrc/mgw_channel.c, bound in gateway.channel)
-> result rows -> sinks (CSV, ModalResult frames on the bus). The only things sent back
upstream are the C node's own decisions: a TuneRequest when a mode has drifted from its
filter, the start-up configuration, and (``acquire``) a ScanRequest before it.
Python keeps no per-mode state: the C node routes frames (FilteredSample_Mxx by its ID,
FilteredSampleFD and TuneAck by the mode they carry, after their CRC), runs the start-up
handshake and Heartbeat_GATEWAY, and marks stale modes on the loop's ticks. What is left
here is what only a host does: the receive loop, reconnecting a bus, decoding controller
error frames, sinks. Frames that are no channel's (heartbeats, a DAQ's raw samples, unknown
IDs) go through the protocol Decoder, for the end of stream and the counters. The same C
node runs in the Cortex-M4 image (firmware/run_channel.c).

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

Start-up configuration (docs/protocol.md, "Start-up configuration"), in the C node. ``run``
first sends, for every mode, a TuneRequest with RequestId 0 (retunes use 1 .. 255), the mode's
f0 rounded to the request's 1e-4 Hz step as a retune rounds it, and its cycles; the kernel
keeps its exact f0, so an accelerator already running that filter changes nothing and the
results are those of ``track``. The handshake completes inside the receive loop, so frames
that arrive meanwhile (an accelerator that streams on its own configuration) are served as
usual: a request without its TuneAck is sent again after ``configure_retry`` s (the interval
doubling up to 2 s) until ``configure_timeout`` s (at most 2000 s, the C clock's range) have
passed, except to a mode that streams on a retune the node has asked (a resend would set its
filter back to the start). Once every mode is acknowledged the node sends Heartbeat_GATEWAY, which starts an
accelerator that waits for its configuration, and repeats it every 0.2 s until the first
filtered sample. An accelerator that rejects a mode, or stays silent for
``configure_timeout`` s, raises :class:`ConfigureError`; one that streams without ever
acknowledging (a source that does not implement the handshake) is tracked as it streams,
and counted in ``stats.configure_unanswered``. ``configure=False`` skips it all (a node fed
by frames that no accelerator sends, as in ``bench-gateway``). tests/test_gateway_node.py
holds the timers to a hand-written schedule.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import can
import numpy as np

from .channel import MAX_MODES, Channel, channel_config, e2e_counters, ffi, lib
from .config import TrackerConfig
from .protocol import AckStatus, Decoder
from .protocol.controller import controller_error
from .protocol.e2e import C_MAX_INTERVAL_S, E2ECounters, c_ticks
from .protocol.frame import Frame
from .results import ROW_DTYPE
from .runner import reopen_bus, serve

#: RequestId of the start-up TuneRequests; the retune path uses 1 .. 255.
STARTUP_REQUEST_ID = 0
_MAX_CONFIGURE_INTERVAL = 2.0  # s: the longest wait between two sends of a start-up request
_HEARTBEAT_REPEAT = 0.2  # s: Heartbeat_GATEWAY again while no filtered sample has come
#: GatewayStats fields that are the channels' counters added up.
_CHANNEL_SUMS = ("estimates", "retunes", "tune_requests", "tune_retries", "tunes_abandoned", "transitions_lost",
                 "samples_bridged", "gaps", "late_samples", "resyncs", "stale_events", "nonfinite",
                 "rescan_requests", "rescans_kept", "rescan_fallbacks", "pending_unused")
#: GatewayStats fields that are the C node's own counters.
_NODE_FIELDS = ("configure_requests", "configure_retries", "configure_unanswered")


def _pair_channel_configs(fs: float, freqs) -> list[TrackerConfig]:
    """The pair's two channels' settings: they take its estimates only (their own estimator is
    not used), at these frequencies."""
    return [TrackerConfig(fs=fs, f0=f, memory=20.0) for f in freqs]


@dataclass
class GatewayStats:
    frames: int = 0
    estimates: int = 0
    retunes: int = 0
    tune_requests: int = 0
    tune_retries: int = 0
    tunes_abandoned: int = 0
    transitions_lost: int = 0
    rescan_requests: int = 0  # re-acquisitions asked of the accelerator's scan
    rescans_kept: int = 0  # ... answered Kept (the mode had not left)
    rescan_fallbacks: int = 0  # ... refused or unanswered: the ordinary retune to the guide
    samples_bridged: int = 0  # lost instants predicted
    gaps: int = 0  # gaps bridged
    late_samples: int = 0  # repeated or out-of-order instants dropped
    pending_unused: int = 0  # new-filter outputs no instant took (no transition wanted them, or too late)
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


class GatewayNode:
    """The C gateway node (csrc/mgw_gateway.c): one channel per mode behind a bus (module doc)."""

    def __init__(self, bus: can.BusABC, configs: list[TrackerConfig], sink=None, publish: bool = True,
                 ack_timeout: int = 25, max_retries: int = 3, idle_timeout: float = 10.0,
                 max_bridge: int = 64, stale_after: float = 1.0, reopen=None,
                 reconnect_timeout: float = 10.0, publish_every: int = 1,
                 keep_rows: bool = True, error_frames: str | None = "socketcan",
                 configure: bool = True, configure_timeout: float | None = None,
                 configure_retry: float = 0.2, clock=time.monotonic, flutter=None, on_flutter=None,
                 pair=None, acquire=None, on_scan=None):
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

        ``clock``: seconds, for the frames' times (E2E supervision, stale marks, the start-up
        handshake's timers).

        ``flutter`` (a :class:`gateway.flutter.FlutterSettings`): the C node runs the flutter
        monitor on that pair of modes and the bus's FlightCondition frames, publishes
        FlutterWarning and FlutterMargin after each test point, and hands each update to
        ``on_flutter`` and to :attr:`flutter_updates`.

        ``pair`` (a :class:`gateway.pair.PairConfig`): the C node also runs the pair estimator
        on the RawSample / RawSampleFD frames it overhears (the DAQ's to the accelerator); its
        two modes are len(configs) and len(configs) + 1, after the accelerator's (with
        ``acquire``: after the modes the scan gives). With ``acquire``, a
        :class:`gateway.pair.PairFromScan` makes the scan's two strongest modes the pair;
        :attr:`pair` is the pair's configuration (with PairFromScan once the scan is in). A
        ``flutter.pair`` of gateway.flutter.ON_PAIR runs the monitor on the pair's two modes.

        ``acquire`` (a :class:`gateway.scan.ScanPlan`): the C node first asks the accelerator
        for that scan and tracks the modes it finds (csrc/mgw_gateway.h, cfg.acquire), each
        as ``configs[0]`` (the template, its f0 a stand-in) at its own frequency and cycles;
        :attr:`configs` and :attr:`channels` are theirs once the scan is complete, when
        ``on_scan(report, configs)`` is called (a gateway.acquire.AcquisitionReport of the
        scan and the configurations). While the scan runs, the idle timeout is the scan's
        own bound (:attr:`waiting`)."""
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
        from .flutter import ON_PAIR
        from .pair import PairFromScan

        if acquire is not None and (len(configs) != 1 or not configure):
            raise ValueError("acquire takes one template configuration and configure=True")
        from_scan = isinstance(pair, PairFromScan)
        if from_scan and acquire is None:
            raise ValueError("a pair from the scan needs acquire")
        if flutter is not None and flutter.pair == ON_PAIR and pair is None:
            raise ValueError("the flutter monitor on the pair's modes needs a pair")
        self.acquire, self.on_scan, self.scanner = acquire, on_scan, None
        self.pair = None if from_scan else pair
        #: (with PairFromScan, once the scan is in) the scan's modes the pair took (indices of
        #: the report's modes and of the wavelet channels: the pair tracks them too)
        self.pair_scan_modes = None
        n = len(configs) if acquire is None else (acquire.max_modes or MAX_MODES - (2 if pair is not None else 0))
        gcfg = ffi.new("mgw_gateway_config *")
        lib.mgw_gateway_config_default(gcfg, n)
        if acquire is not None:
            gcfg.acquire = 1
            gcfg.separate = 1 if acquire.separate else 0
        gcfg.configure = 1 if configure else 0
        retry = min(configure_retry, C_MAX_INTERVAL_S)
        gcfg.configure_retry = max(1, round(retry * 1e6))
        gcfg.configure_retry_max = max(gcfg.configure_retry, round(_MAX_CONFIGURE_INTERVAL * 1e6))
        gcfg.configure_timeout = max(1, round(min(self.configure_timeout, C_MAX_INTERVAL_S) * 1e6))
        gcfg.heartbeat_repeat = round(_HEARTBEAT_REPEAT * 1e6)
        n_all = n + (2 if pair is not None else 0)
        self._pair_from_scan = pair if from_scan else None
        if pair is not None:
            # a pair from the scan stands in as a valid pair until the scan is in (its other
            # settings are checked now)
            given = pair.with_frequencies(pair.fs / 10.0, pair.fs / 5.0) if from_scan else pair
            gcfg.pair = 1
            gcfg.pair_from_scan = 1 if from_scan else 0
            given.fill(lib, ffi.addressof(gcfg, "pair_cfg"))
        if flutter is not None:
            if flutter.pair == ON_PAIR:
                gcfg.flutter_on_pair = 1
            else:  # by index: with acquire, two of the scan's modes (ON_PAIR: the pair's)
                a, b = flutter.pair
                limit = n if acquire is not None else n_all
                if not (0 <= a < limit and 0 <= b < limit and a != b):
                    raise ValueError(f"the flutter pair {a},{b} must be two different modes of the {limit} "
                                     f"{'the scan may give' if acquire is not None else 'tracked'}")
                gcfg.flutter_pair = [a, b]
            gcfg.flutter = 1
            flutter.fill(gcfg.flutter_cfg)
        # from the scan, the pair's channels stand at the template's frequency until it is in
        self.pair_configs = [] if pair is None else _pair_channel_configs(
            pair.fs, (configs[0].f0,) * 2 if from_scan else (pair.f_lo, pair.f_hi))
        ccfgs = ffi.new("mgw_channel_config[]", n_all)
        for m, c in enumerate([*configs, *self.pair_configs]):  # with acquire: the template only
            channel_config(c, m, publish=publish, publish_every=publish_every, ack_timeout=ack_timeout,
                           max_retries=max_retries, max_bridge=max_bridge, stale_after=stale_after,
                           cfg=ccfgs + m)
        n_rows = lib.mgw_gateway_rows_per_call(max_bridge, n)
        n_frames = lib.mgw_gateway_frames_per_call(max_bridge, n)
        self._c_channels = ffi.new("mgw_channel[]", n_all)
        self._rows_buf = ffi.new("mgw_channel_row[]", n_rows)
        self._frames_buf = ffi.new("mgw_channel_frame[]", n_frames)
        self.gw = ffi.new("mgw_gateway *")
        rc = lib.mgw_gateway_init(self.gw, gcfg, self._c_channels, ccfgs, self._rows_buf, n_rows,
                                  self._frames_buf, n_frames)
        if rc != lib.MGW_CHANNEL_OK:
            raise ValueError(f"the gateway node refused its configuration (code {rc}): "
                             f"{n} modes, max_bridge {max_bridge}")
        if acquire is None:
            self.channels = [Channel.of(self._c_channels + m, c, m, self)
                             for m, c in enumerate([*configs, *self.pair_configs])]
        else:
            from .scan import CScanner

            self.template, self.configs, self.channels = configs[0], [], []
            self.scanner = CScanner(acquire.request, acquire.scan_id, acquire.retry, acquire.timeout)
            lib.mgw_gateway_init_scan(self.gw, self.scanner.c)
        self.decoder = Decoder(clock=clock)  # the frames that are no channel's
        self._stats = GatewayStats()
        self._node_rejected = 0  # frames the decoder did not pass as new intact data
        self._started = False  # the start-up handshake was begun (configure())
        self._rows: list[tuple] | None = [] if keep_rows else None
        self.on_flutter = on_flutter
        self.flutter_updates: list = []  # the flutter monitor's updates (few: one per test point and method)
        self._receive = lib.mgw_gateway_receive
        self._buffer = ffi.buffer

    @property
    def stats(self) -> GatewayStats:
        """The node's counters with the C node's and the channels' (read them)."""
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
        g = self.gw.stats
        for name in _NODE_FIELDS:
            setattr(st, name, int(getattr(g, name)))
        st.configured = bool(g.configured)
        st.rejected_frames = self._node_rejected + int(rejected) + int(g.rejected_frames)
        return st

    @property
    def latest(self) -> dict[int, tuple]:
        """mode -> (time_s, (f, zeta, f_sigma, zeta_sigma, f_wavelet, status)) of each mode's
        last estimate, as its channel holds it (a stale mark included)."""
        out = {}
        for ch in self.channels:
            c = ch.c
            if c.have_latest:
                e = c.latest
                out[ch.mode] = (c.latest_time_index / self.fs,
                                (e.freq_hz, e.damping, e.freq_sigma_hz, e.damping_sigma, e.wavelet_freq_hz,
                                 e.status))
        return out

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
            if self.configure_at_start and not self._started:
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

    @property
    def waiting(self) -> bool:
        """The scan is in progress: the C scanner's bound, not the idle timeout, applies."""
        return bool(self.gw.acquiring)

    def frame(self, msg: can.Message) -> bool:
        self.handle(msg)
        return True  # any frame is activity

    def tick(self, now: float) -> None:
        """The loop's 0.2 s check: stale marks and the start-up handshake's timers (in C)."""
        gw = self.gw
        if gw.starting:
            gw.host_errors = self.decoder.error_count() & 0xFFFFFFFF
        self._after(lib.mgw_gateway_tick(gw, c_ticks(now)), now)

    def bus_failed(self, exc: Exception) -> None:
        """The bus raised: every mode's next estimate is flagged stale (it is reopened next)."""
        if self.reopen is None:
            return
        self._stats.bus_failures += 1
        lib.mgw_gateway_bus_failed(self.gw)

    def drained(self) -> None:
        pass

    # ------------------------------------------------------------------ start-up configuration
    def configure(self, now: float | None = None) -> None:
        """Start the start-up handshake: every mode's TuneRequest with RequestId 0 (module doc).

        :meth:`run` calls it (``configure=True``) and completes it as frames arrive; called
        by hand, it only sends the requests, and ``run(...)`` then waits for the answers.
        """
        now = self.clock() if now is None else now
        self._started = True
        self.gw.cfg.configure = 1
        self._after(lib.mgw_gateway_start(self.gw, c_ticks(now)), now)

    def _acquired(self) -> None:
        """The C node configured the scan's modes: their configurations and channels here."""
        from dataclasses import replace

        gw = self.gw
        configs = []
        n = gw.cfg.n_modes
        for m in range(n):
            mc = self._c_channels[m].cfg.mode_cfg
            configs.append(replace(self.template, f0=float(mc.f0), cycles=float(mc.cycles)))
        self.configs = configs
        self.channels = [Channel.of(self._c_channels + m, c, m, self) for m, c in enumerate(configs)]
        if self._pair_from_scan is not None:
            pc = gw.cfg.pair_cfg
            self.pair = self._pair_from_scan.with_frequencies(float(pc.f_lo), float(pc.f_hi))
            peaks = [int(gw.mode_peak[m]) for m in range(n)]
            self.pair_scan_modes = tuple(peaks.index(int(gw.pair_peak[j])) for j in range(2))
        if self.pair is not None:
            self.pair_configs = _pair_channel_configs(self.pair.fs, (self.pair.f_lo, self.pair.f_hi))
            self.channels += [Channel.of(self._c_channels + n + j, c, n + j, self)
                              for j, c in enumerate(self.pair_configs)]
        if self.on_scan is not None:
            self.on_scan(self.scanner.report(self.fs), configs)

    def _failure(self, rc: int) -> "ConfigureError":
        """The start-up failure the C node reported, said for the user."""
        gw = self.gw
        if rc == lib.MGW_GATEWAY_ERR_NO_SCAN:
            return ConfigureError(self.scanner.failure())
        if rc in (lib.MGW_GATEWAY_ERR_NO_MODES, lib.MGW_GATEWAY_ERR_FEW_MODES, lib.MGW_GATEWAY_ERR_MODE,
                  lib.MGW_GATEWAY_ERR_PAIR):
            from .scan import scan_lines

            report = self.scanner.report(self.fs)
            found = "; ".join(x.strip() for x in scan_lines(report, self.scanner.n_bins))
            if rc == lib.MGW_GATEWAY_ERR_NO_MODES:
                return ConfigureError(f"the accelerator's scan found no mode: {found}")
            if rc == lib.MGW_GATEWAY_ERR_FEW_MODES and self._pair_from_scan is not None and len(report.modes) < 2:
                return ConfigureError(f"the pair needs the scan's two strongest modes, the accelerator's scan found "
                                      f"{len(report.modes)}: {found} (a heavily damped mode stands out of the scan's "
                                      f"spectrum too little to be found there: give the pair as --pair F_LO,F_HI, for "
                                      f"example from `track --pair auto` on a recording)")
            if rc == lib.MGW_GATEWAY_ERR_PAIR:
                pc = gw.cfg.pair_cfg
                return ConfigureError(f"the pair {pc.f_lo:.4f} Hz + {pc.f_hi:.4f} Hz from the scan: the pair "
                                      f"estimator's settings do not fit there (code {gw.fail_code}): {found}")
            if rc == lib.MGW_GATEWAY_ERR_MODE and gw.fail_mode >= len(report.modes):  # not reached: init checked them
                return ConfigureError(f"the pair's channel {gw.fail_mode}: its settings do not fit (code "
                                      f"{gw.fail_code}): {found}")
            if rc == lib.MGW_GATEWAY_ERR_FEW_MODES:
                a, b = gw.cfg.flutter_pair
                return ConfigureError(f"the flutter pair {a},{b} needs {max(a, b) + 1} modes, the accelerator's "
                                      f"scan found {len(report.modes)}: {found}")
            return ConfigureError(f"mode {gw.fail_mode} of the scan, at {report.modes[gw.fail_mode].freq_hz:.4f} Hz: "
                                  f"the tracker's settings do not fit there (code {gw.fail_code}): {found}")
        if rc == lib.MGW_GATEWAY_ERR_REQUEST:
            cfg = self.configs[gw.fail_mode]
            return ConfigureError(f"mode {gw.fail_mode}: {cfg.f0:g} Hz, {cfg.cycles:g} cycles do not fit a "
                                  f"TuneRequest")
        if rc == lib.MGW_GATEWAY_ERR_REJECTED:
            cfg = self.configs[gw.fail_mode]
            status = gw.fail_status
            name = AckStatus(status).name if status in AckStatus._value2member_map_ else str(status)
            return ConfigureError(f"the accelerator rejected the start-up configuration of mode {gw.fail_mode} "
                                  f"({cfg.f0:g} Hz, {cfg.cycles:g} cycles): {name} (it has fewer modes, "
                                  f"or cannot build that filter)")
        if rc == lib.MGW_GATEWAY_ERR_SILENT:
            missing = [m for m in range(len(self.channels)) if (gw.unacked >> m) & 1]
            return ConfigureError(
                f"the accelerator did not acknowledge the start-up TuneRequest of mode"
                f"{'s' if len(missing) > 1 else ''} {', '.join(map(str, missing))} within "
                f"{self.configure_timeout:g} s ({gw.sends} sends each) and sent no filtered sample")
        if rc == lib.MGW_GATEWAY_ERR_NO_STREAM:
            return ConfigureError(f"the accelerator acknowledged every mode's start-up TuneRequest "
                                  f"but sent no filtered sample within {self.configure_timeout:g} s")
        return ConfigureError(f"the gateway node failed (code {rc})")

    # ------------------------------------------------------------------ frames
    def handle(self, msg: can.Message) -> None:
        """One received frame: to the C node (one call), what it returns sent and stored;
        the frames that are no channel's to the Decoder."""
        self._stats.frames += 1
        if not (msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame):
            data = bytes(msg.data or b"")
            gw = self.gw
            if gw.starting:
                gw.host_errors = self.decoder.error_count() & 0xFFFFFFFF
            rc = self._receive(gw, msg.arbitration_id, data, len(data), c_ticks(self.clock()))
            if rc != lib.MGW_GATEWAY_NOT_ROUTED:
                self._after(rc, None)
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
            self.finish()

    def finish(self) -> None:
        """The accelerator's end of stream: every channel finishes (a waiting output is fed)."""
        self._after(lib.mgw_gateway_finish(self.gw), None)
        self._stats.end_of_stream = True

    def _after(self, rc: int, now: float | None) -> None:
        """The rows and frames of the C node's last call: to the rows, the sink, the bus; the
        decoder's supervision polled after a stale mark; a start-up failure raised."""
        out = self.gw.out
        if self.scanner is not None and not self.channels and self.gw.stats.acquired:
            self._acquired()
        n = out.n_rows
        if n:
            rows, fs, sink, keep = out.rows, self.fs, self.sink, self._rows
            for k in range(n):
                r = rows[k]
                e = r.est
                row = (r.time_index / fs, r.mode, e.freq_hz, e.damping, e.freq_sigma_hz, e.damping_sigma,
                       e.wavelet_freq_hz, e.status)  # each field read from C once
                if keep is not None:
                    keep.append(row)
                if sink is not None:
                    sink.write(*row)
        n = out.n_frames
        if n:
            frames, buffer = out.frames, self._buffer
            for k in range(n):
                f = frames[k]
                self._send(Frame.classic(f.can_id, buffer(f.data, f.len)))
        if out.n_flutter:
            from .flutter import update_of

            for k in range(out.n_flutter):
                u = update_of(out.flutter[k])
                self.flutter_updates.append(u)
                if self.on_flutter is not None:
                    self.on_flutter(u)
        if out.n_marked:
            self.decoder.poll(self.clock() if now is None else now)
        if rc < 0:
            raise self._failure(rc)

    # ------------------------------------------------------------------ per mode
    def check_stale(self, now: float) -> None:
        """Flag the modes without a filtered sample for ``stale_after`` s (once per silence);
        the start-up timers run too (this is the loop's tick)."""
        self.tick(now)

    def _on_controller_error(self, err) -> None:
        """Count what the controller reported. Bus-off: the controller receives nothing more
        until it restarts, so every mode's last estimate is stale at once (not published:
        nothing can be sent); fresh samples after the restart clear it as after a silence."""
        counts = self._stats.controller
        for event in err.events():
            counts[event] = counts.get(event, 0) + 1
        if err.bus_off:
            self.bus_off()

    def bus_off(self) -> None:
        """The controller is bus-off: every mode with samples, not yet stale, is marked stale."""
        now = self.clock()
        self._after(lib.mgw_gateway_bus_off(self.gw, c_ticks(now)), now)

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
        """The E2E counters of every received stream added up (the C node's and the rest)."""
        total = self.decoder.totals()
        c = ffi.new("mgw_e2e_counters *")
        lib.mgw_gateway_e2e_totals(self.gw, c)
        total.add(e2e_counters(c))
        return total

    def error_count(self) -> int:
        """E2E errors plus frames of known IDs with a wrong length or a bad value."""
        return self.e2e_totals().errors + self.decoder.error_count() - self.decoder.totals().errors

    def rows(self) -> np.ndarray:
        """All result rows so far (ROW_DTYPE)."""
        if self._rows is None:
            raise RuntimeError("this node keeps no rows (keep_rows=False): they went to its sink")
        return np.array(self._rows, dtype=ROW_DTYPE)
