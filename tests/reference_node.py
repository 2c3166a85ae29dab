"""Test oracle: the gateway's per-mode logic as the Python node had it before the C channel.

An independent implementation (written first, in Python, on the protocol codec and the
kernel's mode estimator) of what csrc/mgw_channel.c does: E2E through the cantools-based
Decoder, index unwrapping, bridging of short gaps, resync, the retune handshake with retries,
paired outputs during a transition, the re-acquisition scan asked of the accelerator
(RescanRequest, RescanResult, the new filter's history; docs/protocol.md), stale marks,
publish_every and the status mapping.
tests/test_channel.py feeds it and the C gateway the same traffic and requires the same rows,
frames, counters. Per frame only: no bus loop, reconnect or start-up handshake (those are the
runner's, tested on the real node).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field

import can
import numpy as np

from gateway.config import NODE_INVALID_MASK, STATUS_BITS, TrackerConfig
from gateway.kernel import ModeEstimator
from gateway.protocol import AckStatus, Decoder, Encoder, RescanOutcome, ResultStatus, message_specs
from gateway.protocol.controller import controller_error
from gateway.reference import ar2_from_modal
from gateway.results import ROW_DTYPE

TUNE_FREQ_STEP = message_specs()["TuneRequest"].message.get_signal_by_name("FreqHz").scale  # the DBC's factor
_VALID, _RETUNING = int(ResultStatus.VALID), int(ResultStatus.RETUNING)
_RETUNING_BIT = STATUS_BITS["retuning"]
#: instants an FD output may wait for its partner: four FilteredSampleFD frames' worth of outputs
WINDOW = 4 * sum(1 for sig in message_specs()["FilteredSampleFD"].message.signals if sig.name.startswith("Sample"))


def _unwrap(raw: int, previous: int, bits: int) -> int:
    """The value congruent to ``raw`` modulo 2**bits nearest ``previous``."""
    modulus = 1 << bits
    delta = (raw - previous) % modulus
    return previous + delta - modulus if delta >= modulus >> 1 else previous + delta


class BusLost(RuntimeError):
    pass


@dataclass
class ModeLink:
    """State of one mode."""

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
    estimates: int = 0  # estimates of this mode so far (for publish_every)
    mode: int = 0
    rescan: int = 0  # the request in flight is a RescanRequest: 1 unanswered, 2 moved (history to come)
    scan_need: int = 0  # history outputs announced by RescanResult
    scan_hist: list = field(default_factory=list)  # ... received, oldest first
    scan_first: int = 0  # index of the first of them
    scan_head: int = 0  # of them lost before the first received (predicted backwards at the swap)
    fed: deque = field(default_factory=lambda: deque(maxlen=4096))  # the finite active outputs fed, oldest first
    # FD frames: {instant: [active output or None, pending output or None]} still to feed
    window: dict = field(default_factory=dict)
    newest_active: int | None = None  # newest active FD output received (fed or waiting)
    newest_pending: int | None = None  # newest pending FD output received
    gap_model: tuple[float, float] | None = None  # bridging model of the gap being fed from the window


@dataclass
class Stats:
    frames: int = 0
    estimates: int = 0
    retunes: int = 0
    tune_requests: int = 0
    tune_retries: int = 0
    tunes_abandoned: int = 0
    transitions_lost: int = 0
    rescan_requests: int = 0
    rescans_kept: int = 0
    rescan_fallbacks: int = 0
    pending_unused: int = 0  # new-filter outputs no instant took
    samples_bridged: int = 0
    gaps: int = 0
    late_samples: int = 0
    resyncs: int = 0
    stale_events: int = 0
    error_frames: int = 0
    controller: dict = field(default_factory=dict)
    rejected_frames: int = 0
    nonfinite: int = 0
    send_failures: int = 0
    bus_failures: int = 0
    end_of_stream: bool = False


class ReferenceNode:
    """The per-frame logic of one gateway; ``handle(msg)`` per received frame."""

    def __init__(self, bus: can.BusABC, configs: list[TrackerConfig], publish: bool = True,
                 ack_timeout: int = 25, max_retries: int = 3, max_bridge: int = 64,
                 stale_after: float = 1.0, publish_every: int = 1, error_frames: str | None = "socketcan",
                 clock=time.monotonic):
        self.bus = bus
        self.clock = clock
        self.reopen = None
        self.configs = configs
        self.fs = configs[0].fs
        self.sink = None
        self.publish = publish
        self.ack_timeout = ack_timeout
        self.max_retries = max_retries
        self.max_bridge = max_bridge
        self.stale_after = stale_after
        self.publish_every = publish_every
        self.error_frames = error_frames
        self.links = [ModeLink(ModeEstimator(c), mode=m) for m, c in enumerate(configs)]
        self.encoder = Encoder(fast=False)  # cantools encoding: independent of the C frames
        self.decoder = Decoder(fast=False, clock=clock)  # cantools decoding, Python E2E checkers
        self.stats = Stats()
        self._next_request_id = 1
        self._rows: list[tuple] = []
        self.latest: dict[int, tuple] = {}

    def handle(self, msg: can.Message) -> None:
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
            pending = bool(frame.signals.get("Pending", 0))
            batched = frame.message == "FilteredSampleFD"  # each filter's outputs in frames of their own
            for index, value in frame.samples:
                self._on_filtered(mode, index, value, pending, batched)
        elif frame.name == "RescanResult":
            mode = frame.signals.get("Mode")
            if mode is not None and mode < len(self.links):
                self._on_rescan_result(mode, frame.signals)
        elif frame.name == "TuneAck":
            mode = frame.signals.get("Mode")
            if frame.signals.get("RequestId") == 0:  # a start-up acknowledge: no retune's
                return
            if mode is not None and mode < len(self.links):
                self._on_ack(frame.signals)
        elif frame.message == "Heartbeat_ACCEL" and frame.signals.get("EndOfStream"):
            self._finish_stashes()
            self.stats.end_of_stream = True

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

    def _on_filtered(self, mode: int, index: int, value: float, pending: bool, batched: bool = False) -> None:
        link = self.links[mode]
        link.last_rx = self.clock()
        link.stale = False
        if pending and link.rescan == 2 and len(link.scan_hist) < link.scan_need:
            self._take_history(link, index, value)
            return
        if batched:
            self._on_filtered_fd(mode, index, value, pending)
            return
        self._flush_window(mode)  # a classic frame after FD ones: what waits is fed first
        if pending:
            if link.stash is not None and link.stash[0] == index:
                _, y = link.stash
                link.stash = None
                self._update(mode, index, y, value)
            else:  # FD frames batch each filter separately: the active output may follow
                self._drop_early(link)
                link.early = (index, value)
            return
        newest = link.stash[0] if link.stash is not None else link.last_index
        d = link.estimator.decimation
        if newest is not None and newest - self.max_bridge * d <= index <= newest:
            self.stats.late_samples += 1  # repeated, or overtaken by newer ones
            return
        self._feed_stash(mode)
        if link.last_index is not None and index != link.last_index + d:
            self._bridge(mode, index)
        if link.early is not None and link.early[0] < index:
            self._drop_early(link)  # a pending output whose active partner is gone: it can never pair
        if link.rescan == 2 and link.scan_need > 0:
            self._at_rescan_swap(link, index)
        if (link.estimator.pending_outputs_needed and link.ack_index is not None and index >= link.ack_index
                and link.rescan == 0):
            if link.early is not None and link.early[0] == index:
                _, y_pending = link.early
                link.early = None
                self._update(mode, index, value, y_pending)
                return
            link.stash = (index, value)
            return
        self._update(mode, index, value, None)

    # FD window: each filter's outputs come in FilteredSampleFD frames of their own, so during
    # a transition an instant's active and pending outputs may come in either order, a frame
    # apart. Each instant after the last fed waits until it has what it takes, or until the
    # stream that should bring the rest has passed it (then that output was lost: predicted).
    def _takes_pending(self, link: ModeLink, at: int) -> bool:
        return bool(link.estimator.pending_outputs_needed and link.ack_index is not None and at >= link.ack_index
                    and link.rescan == 0)

    def _on_filtered_fd(self, mode: int, index: int, value: float, pending: bool) -> None:
        link = self.links[mode]
        d = link.estimator.decimation
        self._feed_stash(mode)  # from a classic frame: its partner will not come in one now
        self._drop_early(link)
        if link.last_index is None:
            if not pending:
                self._update(mode, index, value, None)
            else:
                self.stats.pending_unused += 1  # nothing to pair it with yet
            return
        k, off = divmod(index - (link.last_index + d), d)
        if pending:
            if k < 0 or off or k >= WINDOW:
                self.stats.pending_unused += 1  # nothing left to pair it with, or too far ahead
                return
            slot = link.window.setdefault(index, [None, None])
            if slot[1] is not None:
                self.stats.pending_unused += 1  # a repeat: the newer one is kept
            slot[1] = value
            link.newest_pending = index if link.newest_pending is None else max(link.newest_pending, index)
        else:
            newest = link.last_index
            if link.newest_active is not None and link.newest_active > newest:
                newest = link.newest_active
            if newest - self.max_bridge * d <= index <= newest:
                self.stats.late_samples += 1
                return
            lost, off = divmod(index - (newest + d), d)  # instants lost since the newest active output
            if lost < 0 or off or lost > self.max_bridge:
                self._flush_window(mode)
                self._resync(mode, index)
                self._update(mode, index, value, None)
                return
            while index - (link.last_index + d) >= WINDOW * d:
                self._feed(mode, force=True)
            link.window.setdefault(index, [None, None])[0] = value
            link.newest_active = index
        while self._feed(mode):
            pass

    def _feed(self, mode: int, force: bool = False) -> bool:
        """Feed the next instant from the window if it has what it takes (or ``force``)."""
        link = self.links[mode]
        at = link.last_index + link.estimator.decimation
        y, y_pending = link.window.get(at, [None, None])
        if y is None and not force and not (link.newest_active is not None and link.newest_active > at):
            return False
        if link.rescan == 2 and link.scan_need > 0:
            self._at_rescan_swap(link, at)
        takes = self._takes_pending(link, at)
        if takes and y_pending is None and not force and not (
                link.newest_pending is not None and link.newest_pending > at):
            return False
        if y is None:
            if link.gap_model is None:
                self.stats.gaps += 1
                link.gap_model = self._ar2(mode)
            a1, a2 = link.gap_model
            y1, y2 = link.history
            y = a1 * y1 + a2 * y2
            link.carry |= STATUS_BITS["bridged"]
            self.stats.samples_bridged += 1
            if takes and y_pending is None:
                y_pending = self._bridged_pending(link, a1, a2)
        else:
            link.gap_model = None
            if takes and y_pending is None:
                y_pending = self._bridged_pending(link, *self._ar2(mode))
        link.window.pop(at, None)
        if not takes and y_pending is not None:
            self.stats.pending_unused += 1  # no transition takes it at its instant
        self._update(mode, at, y, y_pending if takes else None)
        return True

    def _flush_window(self, mode: int) -> None:
        link = self.links[mode]
        while link.last_index is not None and link.newest_active is not None and link.newest_active > link.last_index:
            self._feed(mode, force=True)
        self._clear_window(link)

    def _clear_window(self, link: ModeLink) -> None:
        self.stats.pending_unused += sum(1 for _, p in link.window.values() if p is not None)  # never reached
        link.window = {}
        link.newest_active = link.newest_pending = None
        link.gap_model = None

    def _feed_stash(self, mode: int) -> None:
        """The stashed instant, fed with its pending partner predicted (it never came): the
        transition goes on in step with the accelerator's."""
        link = self.links[mode]
        if link.stash is None:
            return
        stashed_index, y = link.stash
        link.stash = None
        a1, a2 = self._ar2(mode)
        self._update(mode, stashed_index, y, self._bridged_pending(link, a1, a2))

    def _bridge(self, mode: int, index: int) -> None:
        """Bridge the gap before ``index`` with predicted outputs, or resynchronise."""
        link = self.links[mode]
        d = link.estimator.decimation
        step = index - link.last_index
        missing = step // d - 1
        if step > 0 and step % d == 0 and missing <= self.max_bridge and link.history is not None:
            self.stats.gaps += 1
            a1, a2 = self._ar2(mode)
            for _ in range(missing):
                at = link.last_index + d
                y1, y2 = link.history
                y = a1 * y1 + a2 * y2
                link.carry |= STATUS_BITS["bridged"]
                self.stats.samples_bridged += 1
                if link.rescan == 2 and link.scan_need > 0:
                    self._at_rescan_swap(link, at)
                if (link.estimator.pending_outputs_needed and link.ack_index is not None and at >= link.ack_index
                        and link.rescan == 0):
                    if link.early is not None and link.early[0] == at:
                        y_pending = link.early[1]
                        link.early = None
                    else:
                        y_pending = self._bridged_pending(link, a1, a2)
                    self._update(mode, at, y, y_pending)
                else:
                    self._update(mode, at, y, None)
            return
        self._resync(mode, index)

    def _resync(self, mode: int, index: int) -> None:
        """A jump no gap explains: start the mode afresh on the new stream."""
        link = self.links[mode]
        d = link.estimator.decimation
        step = index - link.last_index
        self.stats.resyncs += 1
        if step < 0:
            link.offset += link.last_index + d - index
        link.estimator = ModeEstimator(link.estimator.config)
        self._clear_request(link)
        link.stash = None
        self._drop_early(link)
        link.history = None
        link.last_index = None
        link.fed.clear()
        self._clear_window(link)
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
            if link.newest_active is not None and link.last_index is not None and link.newest_active > link.last_index:
                link.estimator.cancel_retune()  # the partners still awaited will not come
            self._flush_window(mode)
            self._drop_early(link)

    def _drop_early(self, link: ModeLink) -> None:
        """A pending output waiting for its active partner is given up (counted)."""
        if link.early is not None:
            link.early = None
            self.stats.pending_unused += 1

    def _update(self, mode: int, index: int, y: float, y_pending: float | None) -> None:
        link = self.links[mode]
        action, est = link.estimator.update(y, y_pending)
        if math.isfinite(y):  # as the estimator keeps them
            link.fed.append(y)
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
        elif link.request_id is not None and ((link.ack_index is None and link.rescan != 2) or link.rescan == 1):
            # unanswered; a scan is answered by its RescanResult (a TuneAck alone: resent)
            if index - link.request_index > self.ack_timeout * link.estimator.decimation:
                self._retry(mode, index)
        self._emit(mode, index, est)

    def _new_request(self, link: ModeLink, index: int, freq: float) -> None:
        link.request_id = self._next_request_id
        self._next_request_id = self._next_request_id % 255 + 1
        link.request_freq = freq
        link.request_index = index
        link.retries = 0
        link.ack_index = None

    def _request(self, mode: int, index: int) -> None:
        """A retune the estimator asked for: a re-acquisition asks the accelerator's scan."""
        link = self.links[mode]
        if not (link.estimator.reacquiring and self.configs[mode].rescan):
            self._request_tune(mode, index)
            return
        self._new_request(link, index, round(link.estimator.pending_freq_hz / TUNE_FREQ_STEP) * TUNE_FREQ_STEP)
        link.rescan = 1
        self.stats.rescan_requests += 1
        self._send_rescan_request(mode)

    def _send_rescan_request(self, mode: int) -> None:
        link = self.links[mode]
        td = link.estimator.decimation / self.fs
        instants = min(max(math.ceil(0.5 * self.configs[mode].memory / td), 3), 65535)
        self._send(self.encoder.rescan_request(mode, link.request_freq, instants, link.request_id))

    def _request_tune(self, mode: int, index: int) -> None:
        link = self.links[mode]
        wanted = link.estimator.pending_freq_hz
        fw = round(wanted / TUNE_FREQ_STEP) * TUNE_FREQ_STEP
        try:
            link.estimator.retarget(fw)
        except ValueError:
            fw = wanted
        self._new_request(link, index, fw)
        self.stats.tune_requests += 1
        self._send(self.encoder.tune_request(mode, fw, self.configs[mode].cycles, link.request_id))

    def _rescan_fallback(self, mode: int, index: int) -> None:
        """The scan refused or unanswered: the ordinary retune to the guide's frequency."""
        self._clear_request(self.links[mode])
        self.stats.rescan_fallbacks += 1
        self._request_tune(mode, index)

    def _lose(self, link: ModeLink) -> None:
        link.estimator.cancel_retune()
        self._clear_request(link)
        self.stats.transitions_lost += 1

    def _on_rescan_result(self, mode: int, signals) -> None:
        link = self.links[mode]
        if link.rescan != 1 or signals.get("RequestId") != link.request_id:
            return
        outcome = signals.get("Outcome")
        if outcome == RescanOutcome.KEPT:
            link.estimator.reject_reacquisition()
            self._clear_request(link)
            self.stats.rescans_kept += 1
            return
        if outcome != RescanOutcome.MOVED:
            self._rescan_fallback(mode, link.last_index if link.last_index is not None else link.request_index)
            return
        try:
            link.estimator.retarget(float(signals["FreqHz"]))
        except ValueError:
            self._lose(link)
            return
        history = int(signals["History"])
        if history and history != link.estimator.pending_outputs_needed:
            self._lose(link)
            return
        link.request_freq = float(signals["FreqHz"])
        link.rescan = 2 if history else 0
        link.scan_need, link.scan_hist = history, []

    @staticmethod
    def _predicted(h: list, a1: float, a2: float) -> float:
        """The next of the outputs ``h`` by the bridging model (0 before any)."""
        y1 = h[-1] if len(h) >= 1 else 0.0
        y2 = h[-2] if len(h) >= 2 else 0.0
        return a1 * y1 + a2 * y2

    def _bridged_pending(self, link: ModeLink, a1: float, a2: float) -> float:
        """A lost output of the new filter during a transition, predicted from its outputs so far."""
        link.carry |= STATUS_BITS["bridged"]
        self.stats.samples_bridged += 1
        return self._predicted(link.estimator.pending_history, a1, a2)

    def _predict_history(self, link: ModeLink, count: int) -> None:
        a1, a2 = self._ar2(link.mode)
        for _ in range(count):
            link.scan_hist.append(self._predicted(link.scan_hist, a1, a2))
            link.carry |= STATUS_BITS["bridged"]
            self.stats.samples_bridged += 1

    def _history_head(self, link: ModeLink) -> None:
        """The history's lost first outputs, predicted backwards (a stationary AR(2) reversed in
        time has the same coefficients), from the ones received after them."""
        if not link.scan_head:
            return
        a1, a2 = self._ar2(link.mode)
        h, n = link.scan_hist, len(link.scan_hist)
        for k in range(link.scan_head, 0, -1):
            h[k - 1] = a1 * (h[k] if k < n else 0.0) + a2 * (h[k + 1] if k + 1 < n else 0.0)
            link.carry |= STATUS_BITS["bridged"]
            self.stats.samples_bridged += 1
        link.scan_head = 0

    def _late_swap(self, link: ModeLink, index: int, swap: int) -> None:
        """No history by the swap instant: once as many active outputs as it holds came from
        the new filter (from the swap on), they are its history."""
        if (index - swap) // link.estimator.decimation < link.scan_need:
            return
        try:
            link.estimator.retune_now(list(link.fed)[-link.scan_need:])
        except ValueError:
            self._lose(link)
            return
        self.stats.retunes += 1
        self._clear_request(link)

    def _take_history(self, link: ModeLink, index: int, value: float) -> None:
        """The new filter's outputs before its first active one: in order, one instant apart
        (lost ones predicted)."""
        d = link.estimator.decimation
        if not link.scan_hist:
            link.scan_first = index
            if link.ack_index is not None:
                first = link.ack_index - link.scan_need * d
                head, off = divmod(index - first, d)
                if index > first and not off and head < link.scan_need:
                    # the first ones lost: where the TuneAck puts them, predicted backwards at the swap
                    link.scan_first, link.scan_head, link.scan_hist = first, head, [0.0] * head
        gap = index - (link.scan_first + len(link.scan_hist) * d)
        slot = (index - link.scan_first) // d
        if gap < 0 and gap % d == 0 and slot >= link.scan_head:
            link.scan_hist[slot] = value  # a reordered frame's output, already placed: its value stands
            return
        if gap < 0 or gap % d != 0 or gap // d >= link.scan_need - len(link.scan_hist):
            self._lose(link)  # before the history's place, or beyond the history announced
            return
        self._predict_history(link, gap // d)
        link.scan_hist.append(value)

    def _at_rescan_swap(self, link: ModeLink, index: int) -> None:
        """At the new filter's first active output (the history's next instant, where the
        TuneAck says): the swap with the history; lost if that does not hold."""
        d = link.estimator.decimation
        if link.scan_hist:
            swap = link.scan_first + link.scan_need * d
            if link.ack_index is not None and link.ack_index != swap:
                self._lose(link)
                return
        elif link.ack_index is not None:
            swap = link.ack_index
        else:
            if index - link.request_index > self.ack_timeout * d:
                self._lose(link)  # neither the acknowledge nor the history came
            return
        if index < swap:
            return
        if not link.scan_hist:
            self._late_swap(link, index, swap)
            return
        if index == swap:
            self._history_head(link)
        if index == swap and 0 < len(link.scan_hist) < link.scan_need:
            self._predict_history(link, link.scan_need - len(link.scan_hist))  # the last ones lost
        if index > swap or len(link.scan_hist) < link.scan_need:
            self._lose(link)
            return
        try:
            link.estimator.retune_now(link.scan_hist)
        except ValueError:
            self._lose(link)
            return
        self.stats.retunes += 1
        self._clear_request(link)

    def _retry(self, mode: int, index: int) -> None:
        link = self.links[mode]
        if link.rescan == 1 and link.retries >= self.max_retries:
            self._rescan_fallback(mode, index)
            return
        if link.retries >= self.max_retries:
            link.estimator.cancel_retune()
            self._clear_request(link)
            self.stats.tunes_abandoned += 1
            return
        link.retries += 1
        link.request_index = index
        self.stats.tune_retries += 1
        if link.rescan == 1:
            self._send_rescan_request(mode)
        else:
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
        link.ack_index = _unwrap(int(signals["EffectiveIndex"]), link.request_index, 32)  # the nearest the request

    @staticmethod
    def _clear_request(link: ModeLink) -> None:
        link.request_id = None
        link.ack_index = None
        link.retries = 0
        link.rescan = 0
        link.scan_need, link.scan_hist = 0, []
        link.scan_head = 0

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

    def rows(self) -> np.ndarray:
        """All result rows so far (ROW_DTYPE)."""
        if self._rows is None:
            raise RuntimeError("this node keeps no rows (keep_rows=False): they went to its sink")
        return np.array(self._rows, dtype=ROW_DTYPE)
