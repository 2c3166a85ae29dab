"""A DAQ's signal on CAN, decoded with the user's DBC and tracked by the C kernel.

Shared by ``modal-gateway daq`` (a live bus) and ``modal-gateway replay`` (a python-can
log file). The pieces, in data-flow order:

* :func:`load_dbc` and :func:`resolve_signal`: the user's database (any format cantools
  reads) and the one signal to track, with its message and an optional counter signal.
* :class:`SignalTracker`: python-can messages in, result rows (``results.ROW_DTYPE``) out,
  through one C channel per mode fed the raw samples (``mgw_channel_samples``: the filter in
  software, then the gateway node's own output path, the same C code as behind an
  accelerator). One frame of the message is one sample (frames of other messages are skipped). With a
  counter signal, a jump of the counter by k > 1 inserts k - 1 NaN samples (the kernel
  replaces them by zeros and flags the next estimate ``bad_input``), and a repeated counter
  drops the frame as a duplicate. Frames that do not decode are counted, never raised.
  Samples are buffered and given to the kernel in blocks; the kernel works sample by
  sample, so the blocking does not change the results.
* :class:`ResultPublisher`: sends the ModalResultA/B frames the channels packed for the rows
  (flagged as the gateway node flags them) and counts what could not be sent.
* :func:`acquire` (live bus loop) and :func:`read_log` (log file messages).

Multiplexed signals (a simple multiplexer, one level) are supported: a frame whose
multiplexer selects another group does not carry the signal and is skipped. Nested
(extended) multiplexing and container messages are rejected.
"""

from __future__ import annotations

import difflib
import logging
import math
import os
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

import can
import numpy as np

from .config import INVALID_MASK, TrackerConfig
from .errors import UsageError
from .kernel import Tracker
from .results import ROW_DTYPE, merge_order

#: Samples buffered before they go through the kernel (replay); a live bus flushes sooner.
BLOCK = 4096
#: ModalResult frames carry the mode in 4 bits.
MAX_PUBLISHED_MODES = 16


# ----------------------------------------------------------------------------- database
def _one_line(exc: BaseException, limit: int = 300) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def load_dbc(path: str):
    """The cantools database in ``path`` (DBC, or any CAN format cantools reads)."""
    import cantools

    if not os.path.isfile(path):
        raise UsageError(f"DBC file not found: {path}")
    # cantools logs what it notices (a duplicate frame ID, ...): checked below, not leaked.
    quiet = logging.getLogger("cantools")
    level = quiet.level
    quiet.setLevel(logging.ERROR)
    try:
        db = cantools.database.load_file(path)
    except Exception as exc:  # cantools raises many types for a bad file
        raise UsageError(f"cannot read DBC {path}: {_one_line(exc)}") from None
    finally:
        quiet.setLevel(level)
    if not isinstance(db, cantools.database.can.Database):
        raise UsageError(f"{path} is not a CAN database")
    if not db.messages:
        raise UsageError(f"DBC {path} defines no message")
    seen: dict[tuple[int, bool], str] = {}
    for msg in db.messages:
        key = (msg.frame_id, bool(msg.is_extended_frame))
        if key in seen:
            raise UsageError(f"DBC {path}: messages {seen[key]} and {msg.name} have the same frame ID "
                             f"0x{msg.frame_id:X}: a frame could not be told apart")
        seen[key] = msg.name
    return db


@dataclass(frozen=True)
class SignalSource:
    """The tracked signal, its message and the optional sample counter."""

    message: object  # cantools.database.can.Message
    signal: object  # cantools.database.can.Signal
    counter: object | None = None
    counter_modulus: int = 0

    @property
    def name(self) -> str:
        return f"{self.message.name}.{self.signal.name}"

    @property
    def key(self) -> tuple[int, bool]:
        """(CAN ID, extended) of the message."""
        return self.message.frame_id, bool(self.message.is_extended_frame)

    @property
    def is_multiplexed(self) -> bool:
        return self.signal.multiplexer_ids is not None


def _names(items, limit: int = 12) -> str:
    items = list(items)
    shown = ", ".join(items[:limit])
    return shown + (f", ... ({len(items)} in all)" if len(items) > limit else "")


def _counter_modulus(sig) -> int:
    """Number of distinct raw counter values: the DBC range 0..max if given, else 2**length."""
    full = 1 << sig.length
    if sig.maximum is None or sig.scale == 0:
        return full
    raw_max = round((sig.maximum - sig.offset) / sig.scale)
    raw_min = 0 if sig.minimum is None else round((sig.minimum - sig.offset) / sig.scale)
    if raw_min == 0 and 0 < raw_max < full - 1:
        return int(raw_max) + 1
    return full


def resolve_signal(db, signal: str, message: str | None = None, counter: str | None = None,
                   dbc_name: str = "the DBC") -> SignalSource:
    """Find ``signal`` (in ``message`` if given) and the ``counter`` signal of that message.

    A signal name found in several messages needs ``message``. Raises UsageError with the
    reason otherwise (unknown names, container messages, nested multiplexing, a counter
    that cannot count the tracked signal's frames).
    """
    if message is not None:
        try:
            msg = db.get_message_by_name(message)
        except KeyError:
            close = difflib.get_close_matches(message, [m.name for m in db.messages], n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else \
                f"; messages: {_names(m.name for m in db.messages)}"
            raise UsageError(f"no message {message!r} in {dbc_name}{hint}") from None
        if not any(s.name == signal for s in msg.signals):
            raise UsageError(f"message {message} has no signal {signal!r}; its signals: "
                             f"{_names(s.name for s in msg.signals)}")
    else:
        owners = [m for m in db.messages if any(s.name == signal for s in m.signals)]
        if not owners:
            every = sorted({s.name for m in db.messages for s in m.signals})
            close = difflib.get_close_matches(signal, every, n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise UsageError(f"no signal {signal!r} in {dbc_name}{hint}")
        if len(owners) > 1:
            raise UsageError(f"signal {signal!r} is in several messages ({_names(m.name for m in owners)}); "
                             f"choose one with --message")
        msg = owners[0]
    if getattr(msg, "is_container", False):
        raise UsageError(f"message {msg.name} is a container message, which is not supported")
    sig = msg.get_signal_by_name(signal)
    _check_multiplexing(msg, sig)
    if counter is None:
        return SignalSource(msg, sig)
    if counter == signal:
        raise UsageError("--counter must name another signal than --signal")
    try:
        csig = msg.get_signal_by_name(counter)
    except KeyError:
        raise UsageError(f"message {msg.name} has no counter signal {counter!r}; its signals: "
                         f"{_names(s.name for s in msg.signals)}") from None
    if csig.is_float or csig.is_signed:
        raise UsageError(f"counter {msg.name}.{counter} must be an unsigned integer signal")
    if csig.length < 2:
        raise UsageError(f"counter {msg.name}.{counter} has {csig.length} bit; it cannot count")
    _check_multiplexing(msg, csig)
    same_group = (csig.multiplexer_ids == sig.multiplexer_ids
                  and csig.multiplexer_signal == sig.multiplexer_signal)
    if not same_group:
        raise UsageError(f"counter {counter} and signal {signal} are not in the same multiplexed "
                         f"group of {msg.name}, so the counter does not count the signal's frames")
    return SignalSource(msg, sig, csig, _counter_modulus(csig))


def _check_multiplexing(msg, sig) -> None:
    if sig.multiplexer_ids is None:
        return
    try:
        selector = msg.get_signal_by_name(sig.multiplexer_signal)
    except KeyError:  # pragma: no cover - cantools checks this when loading
        raise UsageError(f"{msg.name}.{sig.name}: multiplexer {sig.multiplexer_signal} not found") from None
    if selector.multiplexer_ids is not None:
        raise UsageError(f"{msg.name}.{sig.name} is behind nested (extended) multiplexing, "
                         f"which is not supported")


# ----------------------------------------------------------------------------- tracking
@dataclass
class TrackStats:
    """What a :class:`SignalTracker` has seen."""

    frames: int = 0  # every message pushed
    message_frames: int = 0  # frames with the message's ID (and channel)
    samples: int = 0  # samples given to the kernel, inserted NaNs included
    lost: int = 0  # NaN samples inserted for counter gaps
    gaps: int = 0  # counter jumps > 1
    duplicates: int = 0  # frames dropped because the counter repeated
    bad_counter: int = 0  # counter outside its DBC range (no gap check for that frame)
    non_finite: int = 0  # decoded values NaN / inf (given to the kernel, which flags them)
    out_of_range: int = 0  # decoded values outside the DBC range (used as they are)
    other_group: int = 0  # multiplexed: frames of the message selecting another group
    other_channel: int = 0  # frames of the message on another channel
    channels: set = field(default_factory=set)  # (some of) those other channels
    errors: Counter = field(default_factory=Counter)  # frames of the message that failed
    first_time: float | None = None  # timestamp of the first and last frame with a sample
    last_time: float | None = None
    rows: int = 0

    @property
    def bad_frames(self) -> int:
        return sum(self.errors.values())

    def frame_rate(self) -> float | None:
        """Frames per second of the signal from the frame timestamps (None if unknown)."""
        frames = self.samples - self.lost
        if self.first_time is None or self.last_time is None or frames < 3:
            return None
        span = self.last_time - self.first_time
        return (frames - 1) / span if span > 0 else None


class SignalTracker:
    """python-can messages -> per mode, the C tracker (the filter in software) feeding the
    mode's C channel (gateway.channel: the gateway node's own output path, the non-finite
    check, the status mapping and, with ``publish``, the ModalResult A/B frames) -> result
    rows, and the frames to send (:meth:`take_frames`).

    ``channel``: only frames whose ``msg.channel`` (as text) equals it are used. Without
    it, the first channel the message is seen on is used; a frame of the message on
    another channel raises UsageError when ``strict_channel`` (a log with the same ID on
    two channels), else it is counted and skipped (a live bus).
    """

    def __init__(self, source: SignalSource, configs: list[TrackerConfig] | None, block: int = BLOCK,
                 channel: str | None = None, strict_channel: bool = True, publish: bool = False,
                 find_modes: Callable[[np.ndarray], list[TrackerConfig]] | None = None,
                 find_samples: int = 0, fs: float | None = None, pairs=()):
        """``find_modes`` (with ``configs`` None, ``--mode auto``): the modes' configurations
        from the first ``find_samples`` samples (or all of them, if the stream ends sooner),
        which are then tracked from the start; no row before that (with ``--pair auto`` it
        returns them and the pair's configurations, a tuple). ``pairs``
        (gateway.pair.PairConfig, ``--pair``): each pair estimator's two modes come first,
        modes 0 and 1 (lower frequency first), as in ``track``."""
        self.source = source
        self._publish = publish
        self.pair_configs = list(pairs)
        if self.pair_configs and find_modes is not None:
            raise UsageError("--pair goes with given modes (--mode F0 ...) or alone, not with --mode auto")
        self._find = find_modes
        self._find_samples = find_samples
        self.configs: list[TrackerConfig] | None = None
        self.trackers: list = []
        self.channels: list = []
        self.pair_trackers: list = []
        self.pair_channels: list = []
        self._decimations: list[int] = []
        self.fs = configs[0].fs if configs else (self.pair_configs[0].fs if self.pair_configs else fs)
        if find_modes is None:
            self._start(configs)
        self._frames: list = []
        self.block = block
        self.channel = channel
        self.strict_channel = strict_channel
        self.stats = TrackStats()
        self._given = 0  # samples given to the kernel so far
        self._key = source.key
        self._seen_channel: str | None = None
        self._buf: list[float] = []
        self._last_counter: int | None = None
        sig, csig = source.signal, source.counter
        self._signal = sig.name
        slack = 0.0 if sig.is_float else abs(sig.scale) / 2  # scaled values carry rounding
        ranged = sig.minimum is not None and sig.maximum is not None and sig.minimum != sig.maximum
        self._min = sig.minimum - slack if ranged else -math.inf  # [0|0] in a DBC: no range
        self._max = sig.maximum + slack if ranged else math.inf
        self._length = source.message.length
        self._counter = csig.name if csig is not None else None
        if csig is not None:
            self._c_scale, self._c_offset = csig.scale, csig.offset
        self._modulus = source.counter_modulus

    def _start(self, configs: list[TrackerConfig] | None) -> None:
        from .channel import Channel
        from .pair import PairTracker

        configs = list(configs or [])
        pairs = self.pair_configs
        if not configs and not pairs:
            raise UsageError("at least one --mode is needed")
        first = 2 * len(pairs)  # the pairs' modes come first
        if first + len(configs) > MAX_PUBLISHED_MODES:
            raise UsageError(f"at most {MAX_PUBLISHED_MODES} modes (the DBC's Mode signal), got "
                             f"{first + len(configs)}")
        self.configs = configs
        self.fs = configs[0].fs if configs else pairs[0].fs
        self.pair_trackers = [PairTracker(c) for c in pairs]
        # a pair mode's channel takes its estimates only (its own estimator is not used)
        self.pair_channels = [Channel(TrackerConfig(fs=c.fs, f0=f, memory=20.0), 2 * k + j, publish=self._publish)
                              for k, c in enumerate(pairs) for j, f in enumerate((c.f_lo, c.f_hi))]
        self.trackers = [Tracker(c) for c in configs]
        self.channels = [Channel(c, first + m, publish=self._publish) for m, c in enumerate(configs)]
        self._decimations = [t.decimation for t in self.trackers] + [t.decimation for t in self.pair_trackers]
        self._next_due = min(self._decimations)  # sample count that completes the next estimate

    @property
    def n_modes(self) -> int:
        """Modes tracked: each pair's two, then one per configuration."""
        return 2 * len(self.pair_configs) + len(self.configs or ())

    @property
    def started(self) -> bool:
        """The modes are known (given, or found in the first samples)."""
        return self.configs is not None

    # -- input
    def push(self, msg: can.Message) -> bool:
        """Take one frame; True if it added samples (a buffered block may need :meth:`flush`)."""
        st = self.stats
        st.frames += 1
        if msg.is_error_frame or (msg.arbitration_id, bool(msg.is_extended_id)) != self._key:
            return False
        if not self._channel_ok(msg):
            return False
        st.message_frames += 1
        if msg.is_remote_frame:
            st.errors["remote_frame"] += 1
            return False
        data = bytes(msg.data or b"")
        if len(data) < self._length:
            st.errors["wrong_length"] += 1
            return False
        try:
            values = self.source.message.decode(data, decode_choices=False)
        except Exception:  # cantools: DecodeError, unknown multiplexer id, ...
            st.errors["decode_error"] += 1
            return False
        if self._signal not in values:
            st.other_group += 1
            return False
        try:
            value = float(values[self._signal])
        except (TypeError, ValueError):
            st.errors["decode_error"] += 1
            return False
        before = len(self._buf)
        if self._counter is not None and not self._count(values):
            return False
        if not math.isfinite(value):
            st.non_finite += 1
        elif not self._min <= value <= self._max:
            st.out_of_range += 1
        self._buf.append(value)
        st.samples += len(self._buf) - before
        if msg.timestamp:
            if st.first_time is None:
                st.first_time = msg.timestamp
            st.last_time = msg.timestamp
        return True

    def _channel_ok(self, msg: can.Message) -> bool:
        channel = None if msg.channel is None else str(msg.channel)
        if self.channel is not None:
            if channel == self.channel:
                return True
            self.stats.other_channel += 1
            if len(self.stats.channels) < 16:
                self.stats.channels.add(channel)
            return False
        if self._seen_channel is None:
            self._seen_channel = channel
            return True
        if channel == self._seen_channel:
            return True
        if self.strict_channel:
            raise UsageError(f"message {self.source.message.name} (0x{self._key[0]:X}) comes on channels "
                             f"{self._seen_channel} and {channel}; choose one with --channel")
        self.stats.other_channel += 1
        return False

    def _count(self, values) -> bool:
        """Counter check of one frame; inserts NaNs for lost frames. False for a duplicate."""
        st = self.stats
        try:
            raw = int(round((float(values[self._counter]) - self._c_offset) / self._c_scale))
        except (KeyError, TypeError, ValueError, OverflowError):
            raw = -1
        if not 0 <= raw < self._modulus:
            st.bad_counter += 1
            self._last_counter = None  # resynchronise on the next good counter
            return True
        last, self._last_counter = self._last_counter, raw
        if last is None:
            return True
        delta = (raw - last) % self._modulus
        if delta == 0:
            st.duplicates += 1
            return False
        if delta > 1:
            st.gaps += 1
            st.lost += delta - 1
            self._buf.extend([math.nan] * (delta - 1))
        return True

    # -- output
    @property
    def buffered(self) -> int:
        return len(self._buf)

    @property
    def due(self) -> bool:
        """True when the buffered samples complete a decimated instant of some mode.

        The decimation of each mode is fixed, so until then :meth:`flush` would return no
        row: a live loop flushes only when due, one kernel call per estimate at most.
        """
        if not self.started:
            return len(self._buf) >= self._find_samples
        return self._given + len(self._buf) >= self._next_due

    def flush(self, final: bool = False) -> np.ndarray:
        """Run the buffered samples through the kernel; their result rows (time order).
        Before the modes are found, nothing, until ``find_samples`` are buffered or ``final``."""
        if not self._buf:
            return np.zeros(0, dtype=ROW_DTYPE)
        if not self.started:
            if len(self._buf) < self._find_samples and not final:
                return np.zeros(0, dtype=ROW_DTYPE)
            found = self._find(np.array(self._buf[: self._find_samples or None], dtype=np.float64))
            if isinstance(found, tuple):  # --pair auto: the pair found too, its modes first
                found, self.pair_configs = found[0], list(found[1])
            self._start(found)
        x = np.array(self._buf, dtype=np.float64)
        self._buf = []
        self._given += len(x)
        self._next_due = min((self._given // d + 1) * d for d in self._decimations)
        per_mode, per_row = [], []
        for k, pt in enumerate(self.pair_trackers):
            for e, ch in zip(pt.process(x), self.pair_channels[2 * k:2 * k + 2]):
                rows, frames = ch.estimates(e)
                per_mode.append(rows)
                per_row.extend(frames)
        for tracker, ch in zip(self.trackers, self.channels):
            rows, frames = ch.samples(tracker, x)
            per_mode.append(rows)
            per_row.extend(frames)
        rows = np.concatenate(per_mode)
        order = merge_order(rows)
        for k in order:
            self._frames.extend(per_row[k])
        rows = rows[order]
        self.stats.rows += len(rows)
        return rows

    def take_frames(self) -> list:
        """The ModalResult frames of the rows flushed so far (publishing), in order; once."""
        frames, self._frames = self._frames, []
        return frames

    def feed(self, messages: Iterable[can.Message]) -> Iterator[np.ndarray]:
        """Rows of ``messages``, a block at a time (as fast as possible), then the rest."""
        for msg in messages:
            if self.push(msg) and len(self._buf) >= self.block:
                yield self.flush()
        rows = self.flush(final=True)
        if len(rows):
            yield rows


# ----------------------------------------------------------------------------- publishing
class ResultPublisher:
    """Sends the ModalResult frames that the tracker's channels made for the rows it flushed
    (SignalTracker(publish=True)) onto ``bus``; counts what could not be sent."""

    def __init__(self, bus: can.BusABC, tracker: SignalTracker):
        self.bus = bus
        self.tracker = tracker
        self.frames = 0
        self.send_errors = 0
        self.last_error = ""

    def publish(self, rows: np.ndarray) -> np.ndarray:
        """Send the frames of the rows flushed so far; the rows unchanged."""
        for m in self.tracker.take_frames():
            try:
                self.bus.send(m)
                self.frames += 1
            except can.CanError as exc:
                self.send_errors += 1
                self.last_error = _one_line(exc)
        return rows


#: The frames a DAQ tracker publishes (the families of the shipped DBC).
PUBLISHED_FAMILIES = ("ModalResultA", "ModalResultB", "FlutterWarning", "FlutterMargin")


def check_publish_ids(source: SignalSource) -> None:
    """The DAQ message must not use a published frame's ID when results go on the same bus."""
    from .protocol import message_specs

    for spec in message_specs().values():
        if spec.family in PUBLISHED_FAMILIES and \
                (spec.message.frame_id, False) == source.key:
            raise UsageError(f"message {source.message.name} uses CAN ID 0x{source.key[0]:X} of "
                             f"{spec.name}; publish elsewhere (--publish-bus) or not at all (--no-publish)")


class LiveFlutter:
    """The flutter monitor beside a DAQ's trackers: the rows of the pair's modes and the
    airspeed signal of the user's DBC into the C monitor (gateway.flutter.Monitor), each
    update to ``on_update`` and, with a bus, as FlutterWarning and FlutterMargin frames.

    An airspeed frame is stamped with the newest sample of the tracked signal received
    before it (the DAQ's one time base): the airspeed leads the estimates of that time, as
    the monitor expects. Frames of the airspeed's message that do not decode, or carry a value
    that is not finite and >= 0, are counted in ``bad_airspeed`` and left out. While the
    tracker has not started (``--mode auto``, ``--pair auto``: its modes are found in the first
    samples) the airspeeds wait, and go to the monitor between the rows of that time once those
    come, so that the test points flown during the acquisition count as the later ones do."""

    def __init__(self, settings, airspeed: SignalSource, tracker: SignalTracker, on_update=None,
                 bus: can.BusABC | None = None):
        from .flutter import Monitor
        from .protocol import Encoder

        self.settings, self.airspeed, self.tracker = settings, airspeed, tracker
        self.monitor = Monitor(settings.dwell_s, settings.density, settings.methods)
        self.on_update, self.bus = on_update, bus
        self._encoder = Encoder()
        self._key = airspeed.key
        self.airspeeds = self.bad_airspeed = self.frames = self.send_errors = 0
        self._last_time = None
        self._waiting: list = []  # (time, airspeed) received before the tracker started
        self._sent = 0  # updates handed on
        self.t_end = 0.0  # the newest row's time

    def frame(self, msg: can.Message) -> None:
        """A received frame: its airspeed to the monitor if it is the airspeed's message."""
        if msg.is_error_frame or msg.is_remote_frame or (msg.arbitration_id, bool(msg.is_extended_id)) != self._key:
            return
        try:
            value = float(self.airspeed.message.decode(bytes(msg.data or b""), decode_choices=False)
                          [self.airspeed.signal.name])
        except Exception:  # cantools: DecodeError, a frame of another multiplexed group, ...
            self.bad_airspeed += 1
            return
        if not (math.isfinite(value) and value >= 0):
            self.bad_airspeed += 1
            return
        t = max(self.tracker.stats.samples - 1, 0) / self.tracker.fs
        if self._last_time is not None and not t > self._last_time:
            return  # no new signal sample since the last airspeed: the same instant
        self._last_time = t
        self.airspeeds += 1
        if not self.tracker.started or self._waiting:
            self._waiting.append((t, value))
            return
        self.monitor.airspeed(t, value)
        self._emit()

    def _release(self, until: float) -> None:
        """The waiting airspeeds up to ``until`` (s) to the monitor, in order."""
        k = 0
        while k < len(self._waiting) and self._waiting[k][0] <= until:
            self.monitor.airspeed(*self._waiting[k])
            k += 1
        if k:
            del self._waiting[:k]
            self._emit()

    def rows(self, rows: np.ndarray) -> None:
        from .config import INVALID_MASK
        from .flutter import ModeEstimate

        pair = self.settings.pair
        if len(rows):
            self.t_end = max(self.t_end, float(rows["time_s"].max()))
        for r in rows[np.isin(rows["mode"], pair)]:
            if self._waiting:
                self._release(float(r["time_s"]))
            valid = (int(r["status"]) & INVALID_MASK) == 0
            self.monitor.estimate(pair.index(int(r["mode"])), float(r["time_s"]),
                                  ModeEstimate(float(r["freq_hz"]), float(r["damping"]), float(r["freq_sigma_hz"]),
                                               float(r["damping_sigma"])) if valid else None)
            self._emit()

    def finish(self) -> None:
        """The end of the stream, at the newest row."""
        self._release(math.inf)
        self.monitor.finish(self.t_end)
        self._emit()

    @property
    def updates(self) -> list:
        return self.monitor.updates

    def _emit(self) -> None:
        new = self.monitor.updates[self._sent:]
        self._sent = len(self.monitor.updates)
        for u in new:
            if self.on_update is not None:
                self.on_update(u)
            if self.bus is not None:
                from .flutter import LEVELS, METHODS

                for m in self._encoder.flutter_report(METHODS.index(u.method), LEVELS.index(u.level), u.margin,
                                                      u.margin_sigma, u.speed, u.speed_lo, u.speed_hi):
                    try:
                        self.bus.send(m)
                        self.frames += 1
                    except can.CanError:
                        self.send_errors += 1


# ----------------------------------------------------------------------------- inputs
#: Log formats python-can reads that are text, one frame per line.
TEXT_LOGS = (".asc", ".log", ".csv", ".trc")


def _check_complete(path: str) -> None:
    """Refuse a log that was cut short (a copy that stopped, a logger that was killed), by
    the same rule for every format: a text log must end with a whole line (and an ASC log
    that opens a trigger block must close it); a BLF log must be as long as its header says.
    A compressed log (``.gz``) is checked by gzip's own end-of-stream marker while read."""
    suffix = os.path.splitext(path)[1].lower()
    size = os.path.getsize(path)
    if size == 0:
        raise UsageError(f"log {path} is empty")
    if suffix == ".blf":
        try:
            with can.BLFReader(path) as reader:
                declared = reader.file_size  # 0 in a log whose writer never closed it
        except Exception:  # not a BLF file at all: reported when it is read
            return
        if declared and size < declared:
            raise UsageError(f"log {path} is truncated: {size} bytes of the {declared} its header declares")
        return
    with open(path, "rb") as fh:
        if suffix not in TEXT_LOGS:
            return
        fh.seek(max(0, size - 4096))
        tail = fh.read()
        if not tail.endswith(b"\n"):
            raise UsageError(f"log {path} is truncated: its last line is incomplete")
        if suffix == ".asc":
            fh.seek(0)
            head = fh.read(4096)
            if b"Begin TriggerBlock" in head and b"End TriggerBlock" not in tail:
                raise UsageError(f"log {path} is truncated: its trigger block is not closed (no 'End TriggerBlock')")


class _ReaderComplaints(logging.Handler):
    """python-can's readers log a line they skip (e.g. TRCReader's 'Failed to parse message')
    instead of raising: collected here so that a skipped frame is an error, not a silent loss."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.first: str | None = None

    def emit(self, record):
        if self.first is None:
            self.first = record.getMessage()


def read_log(path: str) -> Iterator[can.Message]:
    """The messages of a python-can log file (format by suffix); UsageError if unreadable,
    truncated, or if the reader skips any line."""
    if not os.path.isfile(path):
        raise UsageError(f"log file not found: {path}")
    _check_complete(path)
    try:
        reader = can.LogReader(path)
    except Exception as exc:  # unknown suffix, bad header, missing optional package
        raise UsageError(f"cannot read log {path}: {_one_line(exc)}") from None
    count = 0
    complaints = _ReaderComplaints()
    logger = logging.getLogger("can")
    logger.addHandler(complaints)
    try:
        it = iter(reader)
        while True:
            try:
                msg = next(it)
            except StopIteration:
                return
            except Exception as exc:  # each reader raises its own types on a damaged file
                raise UsageError(f"cannot read log {path} after {count} frames: "
                                 f"{type(exc).__name__}: {_one_line(exc)}") from None
            if complaints.first is not None:
                raise UsageError(f"cannot read log {path} after {count} frames: {_one_line(complaints.first)}")
            count += 1
            yield msg
    finally:
        logger.removeHandler(complaints)
        stop = getattr(reader, "stop", None)
        if stop is not None:
            stop()


@dataclass
class AcquireResult:
    reason: str  # "max_seconds", "idle", "interrupted", "bus_error"
    seconds: float
    detail: str = ""


class _Acquisition:
    """The receive loop's handler (gateway.runner) for a DAQ's signal: frames into the
    tracker; what the waiting frames brought through the kernel in one go."""

    done = False

    def __init__(self, bus, tracker: SignalTracker, on_rows, tick, on_reopen, on_frame=None):
        self._bus, self.tracker, self.on_rows, self._tick = bus, tracker, on_rows, tick
        self._on_reopen = on_reopen
        self._on_frame = on_frame
        self.failure = ""

    @property
    def bus(self) -> can.BusABC:
        return self._bus

    @bus.setter
    def bus(self, bus: can.BusABC) -> None:  # the runner reopened it
        self._bus = bus
        if self._on_reopen is not None:
            self._on_reopen(bus)

    def frame(self, msg: can.Message) -> bool:
        if self._on_frame is not None:
            self._on_frame(msg)
        return self.tracker.push(msg)  # activity: a frame that carried the signal

    def drained(self) -> None:
        if self.tracker.due:
            rows = self.tracker.flush()
            if len(rows):
                self.on_rows(rows)

    def tick(self, now: float) -> None:
        if self._tick is not None:
            self._tick()

    def bus_failed(self, exc: Exception) -> None:
        self.failure = _one_line(exc)


#: gateway.runner's reasons, as acquire() reports them.
_REASONS = {"stopped": "interrupted", "max_seconds": "max_seconds", "idle": "idle", "bus_lost": "bus_error",
            "end_of_stream": "max_seconds"}


def acquire(bus: can.BusABC, tracker: SignalTracker, on_rows: Callable[[np.ndarray], None],
            idle_timeout: float, max_seconds: float | None = None, poll: float = 0.1,
            burst: int = 512, clock: Callable[[], float] = time.monotonic,
            stop: Callable[[], bool] | None = None,
            tick: Callable[[], None] | None = None, reopen: Callable[[], can.BusABC] | None = None,
            reconnect_timeout: float = 10.0,
            on_reopen: Callable[[can.BusABC], None] | None = None,
            on_frame: Callable[[can.Message], None] | None = None) -> AcquireResult:
    """Serve ``bus`` through the live commands' one receive loop (gateway.runner) until
    ``max_seconds``, ``idle_timeout`` s without a frame carrying the signal, a stop request
    (``stop()`` true: SIGINT/SIGTERM, see gateway.stopping), Ctrl-C or a bus error that
    ``reopen()`` (if given) cannot mend within ``reconnect_timeout`` s. ``tick()``, if given,
    is called about every ``poll`` s; ``on_reopen(bus)`` with the bus once it was reopened;
    ``on_frame(msg)`` with every frame before the tracker takes it.

    Frames are read in bursts of up to ``burst``; after each burst the new samples go
    through the kernel and their rows to ``on_rows``. Returns why it stopped; the samples
    received until then are processed.
    """
    from .runner import serve

    start = clock()
    handler = _Acquisition(bus, tracker, on_rows, tick, on_reopen, on_frame)
    detail = ""
    try:
        served = serve(handler, idle_timeout, max_seconds=max_seconds, stop=stop, reopen=reopen,
                       reconnect_timeout=reconnect_timeout, tick_every=poll, poll=poll, burst=burst,
                       clock=clock)
        reason = _REASONS[served.reason]
        if reason == "bus_error":
            detail = handler.failure if reopen is None else served.detail
    except KeyboardInterrupt:
        reason = "interrupted"
    rows = tracker.flush(final=True)
    if len(rows):
        on_rows(rows)
    return AcquireResult(reason, clock() - start, detail)


# ----------------------------------------------------------------------------- reporting
def summary(tracker: SignalTracker) -> list[str]:
    """Lines about what was decoded, lost and rejected, and the last estimate of each mode."""
    st = tracker.stats
    src = tracker.source
    lines = [f"{src.name}: {st.message_frames} frames of {st.frames}, {st.samples} samples"
             + ((f" ({st.lost} lost in {st.gaps} counter gaps, NaN inserted)" if st.gaps else " (no counter gap)")
                if src.counter is not None else "")
             + f", {st.rows} result rows"]
    notes = []
    if st.bad_frames:
        notes.append("frames not decoded: " + ", ".join(f"{k} {v}" for k, v in sorted(st.errors.items())))
    for what, n in (("duplicates dropped", st.duplicates), ("bad counter values", st.bad_counter),
                    ("non-finite values", st.non_finite), ("values outside the DBC range", st.out_of_range),
                    ("frames of other multiplexed groups", st.other_group),
                    ("frames on other channels", st.other_channel)):
        if n:
            notes.append(f"{what} {n}")
    if notes:
        lines.append("; ".join(notes))
    rate = st.frame_rate()
    if rate is not None and abs(rate / tracker.fs - 1.0) > 0.05:
        lines.append(f"note: the frame timestamps give about {rate:.6g} samples/s, --fs is {tracker.fs:g} Hz")
    return lines


def last_estimates(rows_by_mode: dict[int, np.void]) -> list[str]:
    out = []
    for mode in sorted(rows_by_mode):
        r = rows_by_mode[mode]
        out.append(f"mode {mode}: f = {r['freq_hz']:.4f} Hz +- {3 * r['freq_sigma_hz']:.4f} (3 sigma), "
                   f"damping = {100 * r['damping']:.3f} % +- {300 * r['damping_sigma']:.3f}"
                   + ("" if not int(r["status"]) & INVALID_MASK else " (not valid)"))
    return out


class RowSink:
    """Rows to a CsvSink, remembering the last row of each mode (for the summary)."""

    def __init__(self, sink, publisher: ResultPublisher | None = None, flutter: LiveFlutter | None = None):
        self.sink = sink
        self.publisher = publisher
        self.flutter = flutter
        self.last: dict[int, np.void] = {}
        self.rows = 0

    def __call__(self, rows: np.ndarray) -> None:
        if self.publisher is not None:
            rows = self.publisher.publish(rows)
        self.sink.write_rows(rows)
        self.rows += len(rows)
        if self.flutter is not None:
            self.flutter.rows(rows)
        for mode in np.unique(rows["mode"]):
            self.last[int(mode)] = rows[rows["mode"] == mode][-1].copy()


# ----------------------------------------------------------------------------- command line
def add_source_options(p) -> None:
    """Options of ``daq`` and ``replay`` that say where the signal is."""
    p.add_argument("--dbc", required=True, metavar="FILE", help="your DBC (or any database cantools reads)")
    p.add_argument("--signal", required=True, metavar="NAME", help="signal to track")
    p.add_argument("--message", metavar="NAME", help="message of the signal (needed if several have it)")
    p.add_argument("--counter", metavar="NAME",
                   help="counter signal of the same message: gaps become NaN samples (flagged bad_input)")
    p.add_argument("--channel", metavar="CH",
                   help="use only frames of this channel (as python-can reports msg.channel)")
    p.add_argument("--fs", type=float, required=True, metavar="HZ", help="sampling rate of the signal")


def check_rate(args) -> None:
    if not (args.fs > 0 and math.isfinite(args.fs)):
        raise UsageError(f"--fs must be a positive finite rate, got {args.fs:g}")


def tracker_from_args(args, configs, strict_channel: bool, publish: bool = False, pairs=()) -> SignalTracker:
    """The SignalTracker that the source options and the estimator configurations describe
    (``configs`` a function of the first samples and their count: ``--mode auto``; ``pairs``
    the --pair estimators')."""
    db = load_dbc(args.dbc)
    source = resolve_signal(db, args.signal, args.message, args.counter,
                            dbc_name=os.path.basename(args.dbc))
    if callable(configs):
        return SignalTracker(source, None, channel=args.channel, strict_channel=strict_channel, publish=publish,
                             find_modes=configs, find_samples=configs.samples, fs=args.fs, pairs=pairs)
    return SignalTracker(source, configs, channel=args.channel, strict_channel=strict_channel, publish=publish,
                         pairs=pairs)


def replay_log(path: str, tracker: SignalTracker, on_rows: Callable[[np.ndarray], None],
               channel: str | None = None, counter: str | None = None) -> None:
    """``modal-gateway replay``'s work on one log: every block of result rows to ``on_rows``,
    then the checks that make a log unusable an error (UsageError): no frame of the message
    (on ``channel``), none that decoded, fewer samples than the modes need (``counter``: the
    --counter signal's name, for the hint)."""
    from .pipeline import min_samples

    for block in tracker.feed(read_log(path)):
        on_rows(block)
    st = tracker.stats
    if st.message_frames == 0:
        where = ""
        if channel is not None:
            seen = ", ".join(sorted(str(c) for c in st.channels)) or "none"
            where = f" on channel {channel} (channels it is on: {seen})"
        raise UsageError(f"no frame of {tracker.source.message.name} (0x{tracker.source.key[0]:X}){where} "
                         f"among the {st.frames} frames of {path}")
    if st.samples == 0 and st.bad_frames:
        raise UsageError(f"none of the {st.message_frames} frames of {tracker.source.message.name} in "
                         f"{path} decoded: " + ", ".join(f"{k} {v}" for k, v in sorted(st.errors.items())))
    from .pipeline import pair_min_samples

    need = max([min_samples(c) for c in tracker.configs] + [pair_min_samples(c) for c in tracker.pair_configs]) \
        if tracker.started else 0
    if st.samples < need:
        hint = ""
        if st.duplicates:
            hint = (f"; {st.duplicates} frames were dropped as repeats of --counter {counter}: "
                    f"does it count the frames?")
        raise UsageError(f"signal too short: {st.samples} samples in {path}, need at least {need} "
                         f"for these modes at fs={tracker.fs:g} Hz{hint}")
