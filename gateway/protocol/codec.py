"""Encode and decode the modal-gateway CAN frames through cantools, using the DBC.

The DBC file next to this module is the single source of truth: the messages, the bit
layout, the scaling and ranges, and, as message attributes, the E2E profile, the Data ID,
the counter tolerance, the cycle time, the mode of each per-mode message
(``FilteredSample_Mxx``) and the node of each heartbeat. This module only adds the E2E
counter and CRC on the way out and checks them on the way in.

:class:`Encoder` builds python-can messages, one alive counter per (message, mode).
:class:`Decoder` turns received messages into :class:`DecodedFrame` results. It never
raises on bus data: unknown IDs, wrong lengths, bad CRCs and bad values come back as a
status.
"""

from __future__ import annotations

import enum
import functools
import importlib.resources
import math
import re
import time
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from typing import Callable, Optional, Union

import can
import cantools
from cantools.database.errors import DecodeError, EncodeError

from .frame import Frame
from .e2e import PROFILES, CE2EChecker, E2EChecker, E2ECounters, E2EProfile, E2EStatus

try:  # csrc/mgw_frames.c: the same frames packed in C (tests/test_c_frames.py), for hot paths
    from ._mgw_frames import ffi as _ffi
    from ._mgw_frames import lib as _frames
except ImportError:  # pragma: no cover - only without the compiled codec
    _ffi = _frames = None

#: The DBC file, as an importlib.resources path (use ``importlib.resources.as_file``).
DBC_PATH = importlib.resources.files(__package__) / "modal_gateway.dbc"

#: Frame types whose payload the decoder turns into (unwrapped index, value) pairs.
SAMPLE_FAMILIES = ("RawSample", "FilteredSample")

Number = Union[int, float]
StreamKey = tuple[str, Optional[int]]  # (DBC message name, mode or None)

_SLOT = re.compile(r"Sample(\d\d)$")  # the sample signals of the FD frames
_FLOAT32_MAX = 3.4028234663852886e38


class AckStatus(enum.IntEnum):
    """TuneAck.AckStatus values (the DBC's value table, in CamelCase there)."""

    APPLIED = 0
    REJECTED_OUT_OF_RANGE = 1
    REJECTED_BUSY = 2


class RescanOutcome(enum.IntEnum):
    """RescanResult.Outcome values (the DBC's value table)."""

    MOVED = 0  # the filter is retuned to FreqHz (its history follows, or a parallel transition)
    KEPT = 1  # the filter at its centre sees more power than the scan's peak: nothing changed
    REFUSED = 2  # the accelerator cannot scan now: nothing changed


class ResultStatus(enum.IntFlag):
    """Bits of ModalResultB.Status."""

    VALID = 1  # the estimator has converged for this mode
    RETUNING = 2  # a filter transition is in progress for this mode
    FREQ_CLAMPED = 4  # FreqHz or FreqSigma was outside its field and was clamped
    DAMPING_CLAMPED = 8  # Damping or DampingSigma was outside its field and was clamped


class FrameError(enum.Enum):
    """Why a received frame was not decoded, or not decoded cleanly."""

    UNKNOWN_ID = "unknown_id"
    WRONG_LENGTH = "wrong_length"
    WRONG_CRC = "wrong_crc"
    BAD_VALUE = "bad_value"


def unwrap_index(raw: int, previous: int | None, bits: int) -> int:
    """Unwrap a ``bits``-wide wrapping index into an unbounded int.

    Returns the int that equals ``raw`` modulo ``2**bits`` and lies nearest to
    ``previous`` (within -2**(bits-1) .. 2**(bits-1)-1 of it), or ``raw`` itself when there
    is no previous value. Successive calls give a monotonically increasing sequence as long
    as the index advances by less than half its range between two calls.
    """
    if previous is None:
        return raw
    modulus = 1 << bits
    delta = (raw - previous) % modulus
    if delta >= modulus >> 1:
        delta -= modulus
    return previous + delta


class IndexUnwrapper:
    """Stateful :func:`unwrap_index` for one stream of wrapped indices."""

    def __init__(self, bits: int, previous: int | None = None):
        self.bits = bits
        self.previous = previous

    def __call__(self, raw: int) -> int:
        """Unwrap ``raw`` against the last value and remember the result."""
        self.previous = unwrap_index(raw, self.previous, self.bits)
        return self.previous


@dataclass(frozen=True)
class MessageSpec:
    """One DBC message with the protocol attributes the codec needs."""

    message: cantools.database.can.Message
    family: str  # MgwFamily: the frame type, shared by the classic and FD variants
    mode: int | None  # MgwMode of per-mode messages, else None (mode in the payload)
    node: int | None  # MgwNode of heartbeats, else None
    profile: E2EProfile
    data_id: int
    max_delta_counter: int
    cycle_time: float | None  # seconds; None for event-driven messages

    @property
    def name(self) -> str:
        """The DBC message name."""
        return self.message.name

    @property
    def sample_slots(self) -> int:
        """Number of ``SampleNN`` signals (FD sample frames), else 0."""
        return sum(1 for s in self.message.signals if _SLOT.match(s.name))


@functools.cache
def load_database() -> cantools.database.can.Database:
    """The protocol's cantools database, loaded once."""
    with importlib.resources.as_file(DBC_PATH) as path:
        return cantools.database.load_file(str(path))


@functools.cache
def message_specs() -> dict[str, MessageSpec]:
    """Every DBC message with its protocol attributes, by name; checks the E2E layout."""
    db = load_database()
    specs = {m.name: _spec(db, m) for m in db.messages}
    data_ids = [s.data_id for s in specs.values()]
    if len(set(data_ids)) != len(data_ids):
        raise ValueError("modal_gateway.dbc: E2E Data IDs are not unique")
    return specs


def _spec(db: cantools.database.can.Database, msg: cantools.database.can.Message) -> MessageSpec:
    def attr(name: str):
        if name in msg.dbc.attributes:
            return msg.dbc.attributes[name].value
        return db.dbc.attribute_definitions[name].default_value

    profile = PROFILES[attr("E2EProfile")]
    crc, counter = msg.get_signal_by_name("CRC"), msg.get_signal_by_name("Counter")
    expected = [(0, 8 * profile.crc_bytes), (8 * profile.counter_byte, profile.counter_bits)]
    found = [(crc.start, crc.length), (counter.start, counter.length)]
    if found != expected or any(s.byte_order != "little_endian" for s in (crc, counter)):
        raise ValueError(f"modal_gateway.dbc: {msg.name}: CRC/Counter not placed as {profile.name}")
    if not 1 <= attr("E2EDataID") <= 0xFFFF:
        raise ValueError(f"modal_gateway.dbc: {msg.name}: E2EDataID missing")
    mode, node = attr("MgwMode"), attr("MgwNode")
    return MessageSpec(
        message=msg,
        family=attr("MgwFamily"),
        mode=None if mode < 0 else mode,
        node=node or None,
        profile=profile,
        data_id=attr("E2EDataID"),
        max_delta_counter=attr("E2EMaxDeltaCounter"),
        cycle_time=msg.cycle_time / 1000 if msg.cycle_time else None,
    )


def node_ids() -> dict[str, int]:
    """Node id of each DBC node (the sender of its heartbeat), by node name."""
    return {s.message.senders[0]: s.node for s in message_specs().values() if s.node}


class Encoder:
    """Builds protected frames; one alive counter per (message, mode)."""

    def __init__(self, fast: bool = True) -> None:
        """``fast``: build ModalResult frames with the C codec (same bytes as cantools)."""
        self._db = load_database()
        specs = message_specs().values()
        self._fast = fast and _frames is not None
        self._result_ids = (message_specs()["ModalResultA"].message.frame_id,
                            message_specs()["ModalResultB"].message.frame_id)
        if self._fast:
            self._result = _ffi.new("mgw_modal_result *")
            self._out = (_ffi.new("uint8_t[8]"), _ffi.new("uint8_t[8]"))
        self._filtered = {s.mode: s for s in specs if s.mode is not None}
        self._heartbeats = {s.node: s for s in specs if s.node}
        self._nodes = node_ids()
        self._counters: dict[StreamKey, int] = {}
        self._tags: dict[int, int] = {}
        #: Frames built so far (for the heartbeat's FramesSent).
        self.frames_sent = 0

    def raw_sample(self, index: int, value: float) -> can.Message:
        """RawSample: one raw sample; ``index`` is sent modulo 2**20."""
        return self._build("RawSample", None, {
            "SampleIndex": self._wrap("RawSample", "SampleIndex", index),
            "Value": _float32("value", value),
        })

    def raw_samples_fd(self, first_index: int, values: Iterable[float]) -> can.Message:
        """RawSampleFD: 1..14 consecutive raw samples; ``first_index`` is sent mod 2**32."""
        name = "RawSampleFD"
        signals = self._samples_fd(name, values)
        signals["FirstIndex"] = self._wrap(name, "FirstIndex", first_index)
        return self._build(name, None, signals)

    def filtered_sample(
        self, mode: int, index: int, value: float, tune_id: int, pending: bool = False
    ) -> can.Message:
        """FilteredSample_M<mode>: one filter output for input sample ``index`` (mod 2**16).

        ``tune_id`` is sent modulo 8; ``pending`` marks the output of the new filter while
        it runs in parallel with the old one.
        """
        spec = self._filtered.get(mode)
        if spec is None:
            raise ValueError(f"mode must be one of {sorted(self._filtered)}, got {mode!r}")
        return self._build(spec.name, mode, {
            "TuneId": tune_id % 8,
            "Pending": int(bool(pending)),
            "SampleIndex": self._wrap(spec.name, "SampleIndex", index),
            "Value": _float32("value", value),
        })

    def filtered_samples_fd(
        self,
        mode: int,
        first_index: int,
        values: Iterable[float],
        tune_id: int,
        index_step: int,
        pending: bool = False,
    ) -> can.Message:
        """FilteredSampleFD: 1..13 consecutive outputs of one mode and one filter.

        Output ``k`` corresponds to input sample ``first_index + k * index_step``;
        ``first_index`` is sent modulo 2**32 and ``index_step`` must be 1..255.
        """
        name = "FilteredSampleFD"
        signals = self._samples_fd(name, values)
        signals.update({
            "Mode": mode,
            "TuneId": tune_id % 8,
            "Pending": int(bool(pending)),
            "IndexStep": index_step,
            "FirstIndex": self._wrap(name, "FirstIndex", first_index),
        })
        return self._build(name, mode, signals)

    def tune_request(
        self, mode: int, freq_hz: float, cycles: float, request_id: int
    ) -> can.Message:
        """TuneRequest: retune ``mode`` to ``freq_hz`` (1e-4 Hz steps), ``cycles`` (1e-3).

        ``request_id`` is sent modulo 256.
        """
        return self._build("TuneRequest", mode, {
            "Mode": mode,
            "RequestId": request_id % 256,
            "FreqHz": _finite("freq_hz", freq_hz),
            "Cycles": _finite("cycles", cycles),
        })

    def rescan_request(self, mode: int, freq_hz: float, instants: int, request_id: int) -> can.Message:
        """RescanRequest: re-acquire ``mode``, its guide at ``freq_hz`` (1e-4 Hz steps), the
        power summed over ``instants`` (3..65535) decimated instants; ``request_id`` mod 256."""
        return self._build("RescanRequest", mode, {
            "Mode": mode,
            "RequestId": request_id % 256,
            "FreqHz": _finite("freq_hz", freq_hz),
            "Instants": instants,
        })

    def rescan_result(self, mode: int, request_id: int, outcome: RescanOutcome, freq_hz: float,
                      history: int = 0) -> can.Message:
        """RescanResult: the answer to a RescanRequest; ``freq_hz`` the (new) centre,
        ``history`` the new filter's outputs that follow (0..256)."""
        return self._build("RescanResult", mode, {
            "Mode": mode,
            "RequestId": request_id % 256,
            "FreqHz": _finite("freq_hz", freq_hz),
            "Outcome": int(RescanOutcome(outcome)),
            "History": history,
        })

    def scan_request(self, scan_id: int, lo_hz: float, hi_hz: float, seconds: float) -> can.Message:
        """ScanRequest: scan the first ``seconds`` of raw samples with the bank's filters from
        ``lo_hz`` up to ``hi_hz`` (0.01 Hz and 0.01 s steps); ``scan_id`` is sent modulo 16."""
        return self._build("ScanRequest", None, {
            "ScanId": scan_id % 16,
            "LoHz": _finite("lo_hz", lo_hz),
            "HiHz": _finite("hi_hz", hi_hz),
            "Seconds": _finite("seconds", seconds),
        })

    def scan_bin(self, index: int, power: float, envelope: float, last: bool) -> can.Message:
        """ScanBin: filter ``index`` (0..511) of the scan bank, its mean power (float32) and
        envelope statistic (0..1.023, 0.001 steps: the sender clips it)."""
        return self._build("ScanBin", None, {
            "Bin": index,
            "Last": 1 if last else 0,
            "Envelope": _finite("envelope", envelope),
            "Power": _float32("power", power),
        })

    def tune_ack(
        self,
        mode: int,
        request_id: int,
        effective_index: int,
        status: AckStatus = AckStatus.APPLIED,
    ) -> can.Message:
        """TuneAck: answer to a TuneRequest; ``effective_index`` is sent modulo 2**32."""
        return self._build("TuneAck", mode, {
            "Mode": mode,
            "RequestId": request_id % 256,
            "EffectiveIndex": self._wrap("TuneAck", "EffectiveIndex", effective_index),
            "AckStatus": int(AckStatus(status)),
        })

    def modal_result(
        self,
        mode: int,
        freq: float,
        damping: float,
        freq_sigma: float,
        damping_sigma: float,
        status: int = ResultStatus.VALID,
        index: int | None = None,
    ) -> list[can.Message]:
        """ModalResultA and ModalResultB for one estimate of ``mode``.

        ``damping`` is the damping ratio. Values outside their fields (infinities
        included) are clamped and flagged FREQ_CLAMPED or DAMPING_CLAMPED in ``status``.
        Both frames carry the same IndexTag: the low 8 bits of ``index`` (the sample index
        of the estimate) if given, else a per-mode sequence number.
        """
        if self._fast:
            if not isinstance(status, int) or not 0 <= status <= 0xFF:
                status = int(ResultStatus(status))
            return self._modal_result_c(mode, freq, damping, freq_sigma, damping_sigma,
                                        int(status), index)
        status = ResultStatus(status)
        freq, freq_sigma, freq_clamped = self._clamp(
            "ModalResultA", FreqHz=freq, FreqSigma=freq_sigma)
        damping, damping_sigma, damping_clamped = self._clamp(
            "ModalResultB", Damping=damping, DampingSigma=damping_sigma)
        if freq_clamped:
            status |= ResultStatus.FREQ_CLAMPED
        if damping_clamped:
            status |= ResultStatus.DAMPING_CLAMPED
        if index is None:
            tag = self._tags.get(mode, 0)
            self._tags[mode] = (tag + 1) % 256
        else:
            tag = index % 256
        part_a = {"Mode": mode, "IndexTag": tag, "FreqHz": freq, "FreqSigma": freq_sigma}
        part_b = {"Mode": mode, "IndexTag": tag, "Damping": damping,
                  "DampingSigma": damping_sigma, "Status": int(status)}
        return [self._build("ModalResultA", mode, part_a),
                self._build("ModalResultB", mode, part_b)]

    def flight_condition(self, index: int, airspeed: float) -> can.Message:
        """FlightCondition: the airspeed (m/s, 0 .. 655.35) at raw sample ``index`` (mod 2**32)."""
        return self._build("FlightCondition", None, {
            "Airspeed": _finite("airspeed", airspeed),
            "SampleIndex": self._wrap("FlightCondition", "SampleIndex", index),
        })

    def flutter_report(self, method: int, level: int, margin: float | None, margin_sigma: float | None,
                       speed: float | None, speed_lo: float | None, speed_hi: float | None) -> list[can.Message]:
        """FlutterWarning and FlutterMargin of one flutter monitor update (the policy of
        ``mgw_flutter_report`` in csrc/mgw_frames.h): None, NaN or +inf speeds are sent as
        NotAvailable (a speed_hi of inf: no upper bound), speeds above 655.34 m/s as 655.34;
        a margin of None or NaN as MarginValid 0; MarginSigmaRatio = sigma / |margin|, at most
        65.534, NotAvailable without a margin, a sigma or with a zero margin."""
        if method not in (0, 1) or level not in (0, 1, 2):
            raise ValueError(f"FlutterWarning: Method must be 0 or 1 and Level 0..2, got {method!r}, {level!r}")
        na = "NotAvailable"

        def speed_signal(name, v):
            v = math.nan if v is None else float(v)
            if math.isnan(v) or v == math.inf:
                return na
            if v < 0:
                raise ValueError(f"FlutterWarning.{name} must be >= 0, got {v}")
            return min(v, 655.34)

        margin = math.nan if margin is None else float(margin)
        sigma = math.nan if margin_sigma is None else float(margin_sigma)
        if math.isinf(margin) or abs(margin) > _FLOAT32_MAX:
            raise ValueError(f"FlutterMargin.Margin must be a finite float32, got {margin}")
        if sigma < 0:
            raise ValueError(f"FlutterMargin: the margin's sigma must be >= 0, got {sigma}")
        signals_w = {"Method": method, "Level": level, "FlutterSpeed": speed_signal("FlutterSpeed", speed),
                     "FlutterSpeedLo": speed_signal("FlutterSpeedLo", speed_lo),
                     "FlutterSpeedHi": speed_signal("FlutterSpeedHi", speed_hi)}
        if math.isnan(margin) or math.isnan(sigma) or margin == 0:
            ratio = na
        else:
            ratio = min(sigma / abs(margin), 65.534)
        signals_m = {"Method": method, "MarginValid": int(not math.isnan(margin)),
                     "Margin": 0.0 if math.isnan(margin) else margin, "MarginSigmaRatio": ratio}
        return [self._build("FlutterWarning", None, signals_w), self._build("FlutterMargin", None, signals_m)]

    def status(
        self,
        node: int | str,
        frames_sent: int,
        e2e_errors: int,
        end_of_stream: bool = False,
    ) -> can.Message:
        """Heartbeat of ``node`` (id or DBC node name, see :func:`node_ids`).

        ``frames_sent`` is sent modulo 2**32, ``e2e_errors`` saturates at 65535.
        """
        node_id = self._nodes.get(node.upper(), node) if isinstance(node, str) else node
        spec = self._heartbeats.get(node_id)
        if spec is None:
            raise ValueError(f"node must be one of {self._nodes}, got {node!r}")
        return self._build(spec.name, None, {
            "EndOfStream": int(bool(end_of_stream)),
            "FramesSent": self._wrap(spec.name, "FramesSent", frames_sent),
            "E2EErrors": min(max(int(e2e_errors), 0), 0xFFFF),
        })

    def _build(self, name: str, mode: int | None, signals: dict[str, Number]) -> can.Message:
        """Encode through cantools with the stream's counter, then write the CRC in."""
        spec = message_specs()[name]
        key = (name, mode)
        counter = self._counters.get(key, 0)
        try:
            data = bytearray(
                self._db.encode_message(name, {"CRC": 0, "Counter": counter, **signals}))
        except (EncodeError, OverflowError) as exc:
            raise ValueError(f"{name}: {exc}") from None
        spec.profile.protect(data, spec.data_id)
        self._counters[key] = (counter + 1) % spec.profile.counter_modulus
        self.frames_sent += 1
        return Frame(arbitration_id=spec.message.frame_id, data=data,
                     is_extended_id=False, is_fd=spec.message.is_fd,
                     bitrate_switch=spec.message.is_fd)

    def _modal_result_c(self, mode, freq, damping, freq_sigma, damping_sigma, status, index):
        """modal_result through mgw_pack_modal_result: the same clamping, flags and bytes."""
        if not (isinstance(mode, int) and 0 <= mode <= 15):
            raise ValueError(f"ModalResultA: Mode must be 0..15, got {mode!r}")
        r = self._result
        r.freq_hz, r.freq_sigma = float(freq), float(freq_sigma)
        r.damping, r.damping_sigma = float(damping), float(damping_sigma)
        if index is None:
            tag = self._tags.get(mode, 0)
            self._tags[mode] = (tag + 1) % 256
        else:
            tag = index % 256
        r.mode, r.index_tag, r.status = mode, tag, status
        key_a, key_b = ("ModalResultA", mode), ("ModalResultB", mode)
        count_a, count_b = self._counters.get(key_a, 0), self._counters.get(key_b, 0)
        out_a, out_b = self._out
        if _frames.mgw_pack_modal_result(r, count_a, count_b, out_a, out_b) < 0:
            raise ValueError("ModalResult: values must not be NaN")
        modulus = PROFILES[11].counter_modulus
        self._counters[key_a], self._counters[key_b] = (count_a + 1) % modulus, (count_b + 1) % modulus
        self.frames_sent += 2
        id_a, id_b = self._result_ids
        return [Frame.classic(id_a, _ffi.buffer(out_a)), Frame.classic(id_b, _ffi.buffer(out_b))]

    @property
    def modal_result_ids(self) -> tuple[int, int]:
        """CAN IDs of ModalResultA and ModalResultB."""
        return self._result_ids

    def _wrap(self, name: str, signal: str, value: int) -> int:
        """``value`` modulo the range of the (unsigned, unscaled) DBC signal."""
        if value < 0:
            raise ValueError(f"{name}.{signal} must be >= 0, got {value}")
        length = self._db.get_message_by_name(name).get_signal_by_name(signal).length
        return int(value) % (1 << length)

    def _samples_fd(self, name: str, values: Iterable[float]) -> dict[str, Number]:
        """Count and SampleNN signals for ``values``, zero-padded to all slots."""
        values = [_float32("values", v) for v in values]
        slots = message_specs()[name].sample_slots
        if not 1 <= len(values) <= slots:
            raise ValueError(f"{name} carries 1..{slots} samples, got {len(values)}")
        padded = values + [0.0] * (slots - len(values))
        signals: dict[str, Number] = {f"Sample{k:02d}": v for k, v in enumerate(padded)}
        signals["Count"] = len(values)
        return signals

    def _clamp(self, name: str, **values: float) -> tuple:
        """The values limited to their DBC ranges, then whether any was changed."""
        msg = self._db.get_message_by_name(name)
        out, clamped = [], False
        for signal, value in values.items():
            value = _finite(signal, value, allow_inf=True)
            sig = msg.get_signal_by_name(signal)
            limited = min(max(value, sig.minimum), sig.maximum)
            clamped |= limited != value
            out.append(limited)
        return (*out, clamped)


def _finite(name: str, value: float, allow_inf: bool = False) -> float:
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def _float32(name: str, value: float) -> float:
    """``value`` checked to be finite as an IEEE 754 float32."""
    value = _finite(name, value)
    if abs(value) > _FLOAT32_MAX:
        raise ValueError(f"{name} overflows float32: {value}")
    return value


#: E2E results whose frame carries data to use (DecodedFrame.ok).
_NEW_DATA = (E2EStatus.OK, E2EStatus.OK_SOME_LOST, E2EStatus.WRONG_SEQUENCE)


@dataclass(frozen=True)
class DecodedFrame:
    """What :meth:`Decoder.decode` made of one received frame.

    ``name`` is the frame type (the DBC ``MgwFamily``: RawSample, FilteredSample,
    TuneRequest, TuneAck, ModalResultA, ModalResultB, Heartbeat), ``message`` the DBC
    message name. ``signals`` holds the decoded signals (plus ``Mode`` for per-mode
    messages and ``Node`` for heartbeats); it is empty when the frame was not decoded
    (unknown ID, wrong length, wrong CRC). ``samples`` holds (unwrapped input sample
    index, value) pairs for sample frames. ``e2e`` is None when the frame never reached the
    E2E check; ``lost`` is the number of frames the E2E check found missing before it.
    """

    name: str | None
    message: str | None
    e2e: E2EStatus | None
    error: FrameError | None = None
    detail: str = ""
    signals: Mapping[str, Number] = field(default_factory=dict)
    lost: int = 0
    samples: tuple[tuple[int, float], ...] = ()

    @property
    def ok(self) -> bool:
        """True for new, intact data: no error and E2E OK, OK_SOME_LOST or WRONG_SEQUENCE (an
        intact frame after more lost ones than the counter can tell, or the first of a
        restarted sender: its own index places it; csrc/mgw_e2e.h, mgw_e2e_new_data)."""
        return self.error is None and self.e2e in _NEW_DATA

    @property
    def mode(self) -> int | None:
        """The mode the frame is about, if it is about one."""
        return self.signals.get("Mode")


class Decoder:
    """Decodes received frames and runs one E2E checker per (message, mode) stream.

    A frame that fails its CRC cannot be trusted to name its mode, so the checker of
    (message, None) counts it. Streams with a cycle time in the DBC are supervised: once
    ``timeout_cycles`` cycle times pass without a new frame, :meth:`poll` reports
    NO_NEW_DATA for them. Times come from ``clock`` unless ``now`` is passed in.
    """

    def __init__(self, timeout_cycles: float = 5.0, clock: Callable[[], float] = time.monotonic,
                 fast: bool = True):
        """``fast``: unpack FilteredSample frames with the C codec (same values as cantools)."""
        self._fast = fast and _frames is not None
        if self._fast:
            self._sample = _ffi.new("mgw_filtered_sample *")
            self._counter = _ffi.new("uint8_t *")
        self._db = load_database()
        self._specs = {(s.message.frame_id, s.message.is_extended_frame): s
                       for s in message_specs().values()}
        # Decode hot path: one CRC memo per profile, shared by the CRC check in decode()
        # and the E2E checkers, so an intact frame has its CRC computed once, not twice.
        memos = {id(p): replace(p, compute_crc=_LastCrc(p.compute_crc)) for p in PROFILES.values()}
        self._profiles = {s.name: memos.get(id(s.profile), s.profile) for s in self._specs.values()}
        self._timeout_cycles = timeout_cycles
        self._clock = clock
        self._checkers: dict[StreamKey, E2EChecker] = {}
        self._unwrappers: dict[StreamKey, IndexUnwrapper] = {}
        #: How often each FrameError occurred.
        self.frame_errors: Counter = Counter()

    def decode(self, msg: can.Message, now: float | None = None) -> DecodedFrame:
        """Decode and E2E-check ``msg``, received at ``now`` (default: the clock)."""
        now = self._clock() if now is None else now
        spec = self._specs.get((msg.arbitration_id, bool(msg.is_extended_id)))
        if spec is None or msg.is_error_frame:
            if msg.is_error_frame:
                what = "error frame"
            else:
                what = f"{'extended ' if msg.is_extended_id else ''}CAN ID 0x{msg.arbitration_id:X}"
            return self._fail(None, FrameError.UNKNOWN_ID, f"unknown {what}")
        data = bytes(msg.data or b"")
        if msg.is_remote_frame or len(data) != spec.message.length:
            got = "a remote frame" if msg.is_remote_frame else f"{len(data)} data bytes"
            return self._fail(spec, FrameError.WRONG_LENGTH,
                              f"{spec.name}: {got}, expected {spec.message.length}")
        if self._fast and spec.family == "FilteredSample" and spec.mode is not None:
            return self._decode_filtered_c(spec, data, now)
        if not self._profiles[spec.name].crc_ok(data, spec.data_id):
            self._checker(spec, None).check(data, now)
            return self._fail(spec, FrameError.WRONG_CRC, f"{spec.name}: CRC mismatch",
                              E2EStatus.WRONG_CRC)
        try:
            signals = dict(spec.message.decode(data, decode_choices=False))
        except (DecodeError, ValueError) as exc:  # not expected for a frame of the right length
            return self._fail(spec, FrameError.BAD_VALUE, f"{spec.name}: {exc}")
        if spec.mode is not None:
            signals["Mode"] = spec.mode
        if spec.node is not None:
            signals["Node"] = spec.node
        mode = signals.get("Mode")
        result = self._checker(spec, mode).check(data, now)
        problem = _bad_value(spec, signals)
        if problem:
            self.frame_errors[FrameError.BAD_VALUE] += 1
            return DecodedFrame(spec.family, spec.name, result.status, FrameError.BAD_VALUE,
                                f"{spec.name}: {problem}", signals, result.lost)
        samples = self._samples(spec, mode, signals) if spec.family in SAMPLE_FAMILIES else ()
        return DecodedFrame(spec.family, spec.name, result.status, None, "", signals,
                            result.lost, samples)

    def _decode_filtered_c(self, spec: MessageSpec, data: bytes, now: float) -> DecodedFrame:
        """decode() of a FilteredSample_Mxx frame through mgw_unpack_filtered_sample."""
        fs, counter = self._sample, self._counter
        rc = _frames.mgw_unpack_filtered_sample(data, len(data), spec.mode, fs, counter)
        if rc == _frames.MGW_FRAME_WRONG_CRC:
            self._checker(spec, None).check(data, now)
            return self._fail(spec, FrameError.WRONG_CRC, f"{spec.name}: CRC mismatch",
                              E2EStatus.WRONG_CRC)
        signals = {"CRC": data[0], "Counter": counter[0], "TuneId": fs.tune_id,
                   "Pending": fs.pending, "SampleIndex": fs.sample_index, "Value": fs.value,
                   "Mode": spec.mode}
        result = self._checker(spec, spec.mode).check_counter(counter[0], now)
        problem = _bad_value(spec, signals) if rc == _frames.MGW_FRAME_BAD_VALUE else ""
        if problem:
            self.frame_errors[FrameError.BAD_VALUE] += 1
            return DecodedFrame(spec.family, spec.name, result.status, FrameError.BAD_VALUE,
                                f"{spec.name}: {problem}", signals, result.lost)
        return DecodedFrame(spec.family, spec.name, result.status, None, "", signals,
                            result.lost, self._samples(spec, spec.mode, signals))

    def poll(self, now: float | None = None) -> list[tuple[StreamKey, E2EStatus]]:
        """The streams whose deadline has passed, each with NO_NEW_DATA."""
        now = self._clock() if now is None else now
        return [(key, E2EStatus.NO_NEW_DATA)
                for key, checker in self._checkers.items() if checker.poll(now)]

    def counters(self) -> dict[StreamKey, E2ECounters]:
        """A copy of the E2E counters of every stream seen so far."""
        return {key: E2ECounters(**vars(c.counters)) for key, c in self._checkers.items()}

    def totals(self) -> E2ECounters:
        """The E2E counters of all streams added up."""
        total = E2ECounters()
        for checker in self._checkers.values():
            total.add(checker.counters)
        return total

    def error_count(self) -> int:
        """E2E errors plus frames of known IDs with a wrong length or a bad value."""
        return (self.totals().errors + self.frame_errors[FrameError.WRONG_LENGTH]
                + self.frame_errors[FrameError.BAD_VALUE])

    def _checker(self, spec: MessageSpec, mode: int | None) -> E2EChecker | CE2EChecker:
        """The checker of stream (message, mode). With the C codec, the FilteredSample
        streams' checkers keep their state in C (CE2EChecker)."""
        key = (spec.name, mode)
        checker = self._checkers.get(key)
        if checker is None:
            timeout = spec.cycle_time * self._timeout_cycles if spec.cycle_time else None
            kind = (CE2EChecker if self._fast and spec.family == "FilteredSample"
                    and spec.mode is not None and CE2EChecker.accepts_timeout(timeout) else E2EChecker)
            checker = kind(spec.data_id, self._profiles.get(spec.name, spec.profile),
                           spec.max_delta_counter, timeout, self._clock)
            self._checkers[key] = checker
        return checker

    @property
    def clock(self) -> Callable[[], float]:
        """The clock that times the frames decoded without an explicit ``now``."""
        return self._clock

    def _samples(self, spec: MessageSpec, mode: int | None,
                 signals: Mapping[str, Number]) -> tuple[tuple[int, float], ...]:
        """(unwrapped index, value) pairs of a sample frame."""
        index_signal = "SampleIndex" if "SampleIndex" in signals else "FirstIndex"
        key = (spec.name, mode)
        unwrap = self._unwrappers.get(key)
        if unwrap is None:
            unwrap = IndexUnwrapper(spec.message.get_signal_by_name(index_signal).length)
            self._unwrappers[key] = unwrap
        first = unwrap(int(signals[index_signal]))
        if "Value" in signals:
            return ((first, float(signals["Value"])),)
        step = int(signals.get("IndexStep", 1))
        return tuple((first + k * step, float(signals[f"Sample{k:02d}"]))
                     for k in range(int(signals["Count"])))

    def _fail(self, spec: MessageSpec | None, error: FrameError, detail: str,
              e2e: E2EStatus | None = None) -> DecodedFrame:
        self.frame_errors[error] += 1
        if spec is None:
            return DecodedFrame(None, None, e2e, error, detail)
        return DecodedFrame(spec.family, spec.name, e2e, error, detail)


class _LastCrc:
    """``compute_crc`` of a profile that remembers its last (payload, Data ID) and result.

    The pair is kept in one attribute, replaced at once, so a Decoder shared between
    threads can only miss the memo, never pair a payload with another payload's CRC.
    """

    __slots__ = ("compute", "last")

    def __init__(self, compute: Callable[[bytes, int], int]):
        self.compute = compute
        self.last: tuple[tuple[bytes, int], int] | None = None

    def __call__(self, data: bytes, data_id: int) -> int:
        key = (bytes(data), data_id)
        last = self.last
        if last is not None and last[0] == key:
            return last[1]
        crc = self.compute(key[0], data_id)
        self.last = (key, crc)
        return crc


_VALUE_CHECKS: dict[int, tuple] = {}  # id(cantools message) -> _value_checks()


def _value_checks(spec: MessageSpec) -> tuple[tuple[str, bool, float, float, int | None], ...]:
    """Per signal of ``spec``: (name, is_float, low, high, FD slot number or None), cached.

    ``low`` / ``high`` are the DBC range widened by half a scale step for scaled integers
    (their values carry rounding), and to a named raw value beyond it (NotAvailable);
    -inf / inf when the DBC gives no bound.
    """
    cached = _VALUE_CHECKS.get(id(spec.message))
    if cached is not None and cached[0] is spec.message:
        return cached[1]
    checks = []
    for sig in spec.message.signals:
        slot = _SLOT.match(sig.name)
        slack = 0.0 if sig.is_float else abs(sig.scale) / 2
        low = -math.inf if sig.minimum is None else sig.minimum - slack
        high = math.inf if sig.maximum is None else sig.maximum + slack
        for raw in (sig.choices or {}):  # a named raw value beyond the range (NotAvailable)
            high = max(high, int(raw) * sig.scale + slack)
        checks.append((sig.name, bool(sig.is_float), low, high,
                       int(slot.group(1)) if slot else None))
    _VALUE_CHECKS[id(spec.message)] = (spec.message, tuple(checks))
    return tuple(checks)


def _bad_value(spec: MessageSpec, signals: Mapping[str, Number]) -> str:
    """Why the decoded signals are unusable ('' if they are fine): NaN/inf or out of range.

    FD sample slots after ``Count`` are padding and are not looked at.
    """
    count = signals.get("Count")
    for name, is_float, low, high, slot in _value_checks(spec):
        if slot is not None and isinstance(count, int) and slot >= count:
            continue
        value = signals[name]
        if is_float and not math.isfinite(value):
            return f"{name} is {value}"
        if value < low or value > high:
            sig = spec.message.get_signal_by_name(name)
            return f"{name}={value} outside [{sig.minimum}, {sig.maximum}]"
    return ""
