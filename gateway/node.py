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
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import can
import numpy as np

from .config import INVALID_MASK, STATUS_BITS, TrackerConfig
from .kernel import ModeEstimator
from .protocol import AckStatus, Decoder, Encoder, ResultStatus
from .results import ROW_DTYPE

#: Resolution of TuneRequest.FreqHz (the DBC's factor).
TUNE_FREQ_STEP = 1e-4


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


@dataclass
class GatewayStats:
    frames: int = 0
    estimates: int = 0
    retunes: int = 0
    tune_requests: int = 0
    tune_retries: int = 0
    tunes_abandoned: int = 0
    transitions_lost: int = 0
    end_of_stream: bool = False
    e2e: dict = field(default_factory=dict)
    frame_errors: dict = field(default_factory=dict)


class BusSilent(RuntimeError):
    """No frame arrived within the idle timeout."""


class GatewayNode:
    """Runs the kernel's per-sample part for every mode on the frames of an accelerator."""

    def __init__(self, bus: can.BusABC, configs: list[TrackerConfig], sink=None, publish: bool = True,
                 ack_timeout: int = 25, max_retries: int = 3, idle_timeout: float = 10.0):
        self.bus = bus
        self.configs = configs
        self.fs = configs[0].fs
        self.sink = sink
        self.publish = publish
        self.ack_timeout = ack_timeout
        self.max_retries = max_retries
        self.idle_timeout = idle_timeout
        self.links = [ModeLink(ModeEstimator(c)) for c in configs]
        self.encoder = Encoder()
        self.decoder = Decoder()
        self.stats = GatewayStats()
        self._next_request_id = 1
        self._rows: list[tuple] = []
        self.latest: dict[int, tuple] = {}  # mode -> (time_s, estimate tuple)

    # ------------------------------------------------------------------ main loop
    def run(self, max_seconds: float | None = None, progress=None) -> GatewayStats:
        """Serve the bus until the accelerator's end of stream (or the time limit).

        ``progress(node)`` is called about once a second of wall time.
        """
        start = last = shown = time.monotonic()
        while not self.stats.end_of_stream:
            now = time.monotonic()
            if max_seconds is not None and now - start > max_seconds:
                break
            if progress is not None and now - shown >= 1.0:
                progress(self)
                shown = now
            msg = self.bus.recv(timeout=0.2)
            if msg is None:
                if time.monotonic() - last > self.idle_timeout:
                    raise BusSilent(f"no frame for {self.idle_timeout:g} s")
                continue
            last = time.monotonic()
            self.handle(msg)
        self.stats.e2e = self.decoder.totals().as_dict()
        self.stats.frame_errors = {k.value if hasattr(k, "value") else str(k): v
                                   for k, v in self.decoder.frame_errors.items()}
        return self.stats

    def handle(self, msg: can.Message) -> None:
        """Decode one frame and act on it."""
        self.stats.frames += 1
        frame = self.decoder.decode(msg)
        if not frame.ok:
            return
        if frame.name == "FilteredSample":
            mode = frame.mode
            if mode is None or mode >= len(self.links):
                return
            pending = bool(frame.signals.get("Pending", 0))
            for index, value in frame.samples:
                self._on_filtered(mode, index, value, pending)
        elif frame.name == "TuneAck":
            self._on_ack(frame.signals)
        elif frame.message == "Heartbeat_ACCEL" and frame.signals.get("EndOfStream"):
            self._finish_stashes()
            self.stats.end_of_stream = True

    # ------------------------------------------------------------------ per mode
    def _on_filtered(self, mode: int, index: int, value: float, pending: bool) -> None:
        link = self.links[mode]
        if pending:
            if link.stash is not None and link.stash[0] == index:
                _, y = link.stash
                link.stash = None
                self._update(mode, index, y, value)
            return
        if link.stash is not None:
            # The pending partner of the stashed instant never came: abandon the transition.
            stashed_index, y = link.stash
            link.stash = None
            link.estimator.cancel_retune()
            self._clear_request(link)
            self.stats.transitions_lost += 1
            self._update(mode, stashed_index, y, None)
        if link.estimator.pending_outputs_needed and link.ack_index is not None and index >= link.ack_index:
            link.stash = (index, value)
            return
        self._update(mode, index, value, None)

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
        f, z, sf, sz, fw, status = est
        self.stats.estimates += 1
        self._rows.append((index / self.fs, mode, f, z, sf, sz, fw, status))
        self.latest[mode] = (index / self.fs, est)
        if self.sink is not None:
            self.sink.write(index / self.fs, mode, f, z, sf, sz, fw, status)
        if self.publish:
            flags = ResultStatus(0)
            if not status & INVALID_MASK:
                flags |= ResultStatus.VALID
            if status & STATUS_BITS["retuning"]:
                flags |= ResultStatus.RETUNING
            for m in self.encoder.modal_result(mode, f, z, sf, sz, status=flags, index=index):
                self._send(m)

    def _send(self, msg: can.Message) -> None:
        self.bus.send(msg)

    def rows(self) -> np.ndarray:
        """All result rows so far (ROW_DTYPE)."""
        return np.array(self._rows, dtype=ROW_DTYPE)
