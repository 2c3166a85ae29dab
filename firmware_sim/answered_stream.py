"""What a gateway receives from the accelerator emulator when its tune requests are answered.

The accelerator filters a signal block by block and sends its outputs (FilteredSample, or
FilteredSampleFD batches of up to 13 outputs per mode and filter); a live node takes them, and
every TuneRequest it sends (read from its recording bus) is answered with a TuneAck, and every
RescanRequest with the accelerator's scan (RescanResult, then for a move its TuneAck and the
new filter's history), as a real accelerator would. The frames the node received, in order, are the recording: replayed into
another implementation (tests/test_channel.py) or into the firmware image
(firmware/make_channel_vectors.py).
"""

from __future__ import annotations

from typing import Callable

from gateway.protocol import AckStatus, Encoder, RescanOutcome
from gateway.protocol.codec import load_database

from .accelerator import Accelerator, TuneRejected

FD_OUTPUTS = 13  # FilteredSampleFD samples per frame


def answered_stream(node, fs: float, f0s: list[float], signal, block: int, fd: bool = False,
                    drop_pending: int = 0, drop_active: int = 0, drop_history: bool = False,
                    on_frame: Callable | None = None) -> list:
    """The frames ``node`` (``handle(msg)``, ``bus.sent``) received, ending with the
    accelerator's end-of-stream heartbeat (not handed to the node). ``drop_pending``: the
    n-th pending output (1-based; a re-acquisition's history counts), with ``fd`` the n-th
    FilteredSampleFD frame of pending outputs, is lost on the way; ``drop_active`` (``fd``
    only): the n-th FD frame of active outputs sent during a transition (its block also
    carries the mode's pending outputs); ``drop_history``: every re-acquisition's history is lost
    (its RescanResult and TuneAck come). ``on_frame(at, msg)``
    is called before each frame is handled, ``at`` the number of input samples filtered by
    then."""
    db = load_database()
    tune_request = db.get_message_by_name("TuneRequest").frame_id
    rescan_request = db.get_message_by_name("RescanRequest").frame_id
    accel = Accelerator(fs, f0s)
    enc = Encoder()
    received, seen, pending, active = [], 0, 0, 0
    if drop_active and not fd:
        raise ValueError("drop_active counts FD frames: use it with fd=True")

    def deliver(at: int, msg, handle: bool = True) -> None:
        received.append(msg)
        if on_frame is not None:
            on_frame(at, msg)
        if handle:
            node.handle(msg)

    for start in range(0, len(signal), block):
        chunk = signal[start:start + block]
        at = start + len(chunk)
        outs = accel.push(chunk)
        if fd:
            for mode in range(len(f0s)):
                in_transition = any(e.mode == mode and e.pending for e in outs)
                for pend in (False, True):
                    part = [e for e in outs if e.mode == mode and bool(e.pending) == pend]
                    for k in range(0, len(part), FD_OUTPUTS):
                        batch = part[k:k + FD_OUTPUTS]
                        if pend:
                            pending += 1
                            if pending == drop_pending:
                                continue
                        elif in_transition:
                            active += 1
                            if active == drop_active:
                                continue
                        deliver(at, enc.filtered_samples_fd(mode, batch[0].index, [e.value for e in batch],
                                                            batch[0].tune_id, accel.decimation(mode),
                                                            pending=pend))
        else:
            for e in outs:
                if e.pending:
                    pending += 1
                    if pending == drop_pending:
                        continue
                deliver(at, enc.filtered_sample(e.mode, e.index % 65536, e.value, e.tune_id, e.pending))
        for m in node.bus.sent[seen:]:
            if m.arbitration_id == tune_request:
                sig = db.decode_message(m.arbitration_id, bytes(m.data))
                mode, rid = int(sig["Mode"]), int(sig["RequestId"])
                try:
                    eff, status = accel.tune(mode, float(sig["FreqHz"]), float(sig["Cycles"]), rid), \
                        AckStatus.APPLIED
                except TuneRejected:
                    eff, status = accel.next_instant(mode), AckStatus.REJECTED_BUSY
                deliver(at, enc.tune_ack(mode, rid, eff, status))
            elif m.arbitration_id == rescan_request:
                sig = db.decode_message(m.arbitration_id, bytes(m.data))
                mode, rid = int(sig["Mode"]), int(sig["RequestId"])
                answer = accel.rescan(mode, round(float(sig["FreqHz"]) * 1e4) / 1e4, int(sig["Instants"]), rid)
                deliver(at, enc.rescan_result(mode, rid, answer.outcome, answer.freq_hz, len(answer.history)))
                if answer.outcome != RescanOutcome.MOVED:
                    continue
                deliver(at, enc.tune_ack(mode, rid, answer.effective))
                if drop_history:
                    continue
                for k in range(0, len(answer.history) if fd else 0, FD_OUTPUTS):
                    h = answer.history[k:k + FD_OUTPUTS]
                    pending += 1
                    if pending == drop_pending:
                        continue
                    deliver(at, enc.filtered_samples_fd(mode, h[0].index, [e.value for e in h], h[0].tune_id,
                                                        accel.decimation(mode), pending=True))
                for e in ([] if fd else answer.history):
                    pending += 1
                    if pending == drop_pending:
                        continue
                    deliver(at, enc.filtered_sample(e.mode, e.index % 65536, e.value, e.tune_id, True))
        seen = len(node.bus.sent)
    deliver(len(signal), enc.status("ACCEL", enc.frames_sent, 0, end_of_stream=True), handle=False)
    return received
