"""Generate the gateway-channel test vectors: received frame sequences with their arrival ticks.

Writes two files into ``--out`` (default ``build``):

``channel_data.c``      what the channel driver (run_channel.c) replays, compiled into the
                        firmware image and the host builds (interface: ``channel_vectors.h``):
                        per sequence the modes' tracker settings and a list of events;
``channel_vectors.npz`` every frame the gateway received, in order, with its arrival tick and
                        the stale checks, for the Python node's replay (compare_channel.py),
                        and the FNV-1a checksum of each sequence's C events.

Events (``fw_ch_event.kind``), as the Python node (gateway/node.py) applies them:

``FRAME``   a received standard data frame whose ID the node routes to a channel
            (FilteredSample_Mxx, FilteredSampleFD, TuneAck, RescanResult); the driver routes it
            as ``GatewayNode.handle``/``_routed`` do (unpack FD, TuneAck and RescanResult, mode from the
            payload, a wrong CRC counted at node level);
``CHECK``   the receive loop's stale check (``GatewayNode.check_stale``) at that tick: before a
            frame that arrives more than 0.2 s after the last check, and every 0.2 s of a
            longer silence (the loop's receive timeout);
``FINISH``  a Heartbeat_ACCEL with EndOfStream that the node's Decoder accepted:
            ``mgw_gateway_finish``;
``BUSOFF``  a controller error frame reporting bus-off: ``mgw_gateway_bus_off``.

The frames no channel sees (heartbeats, error frames, other IDs) are not in the C data; FINISH
and BUSOFF are found by replaying the sequence into a ``GatewayNode`` here and watching which
node-wide calls it makes.

Sequences:

* ``fault:<cell>`` every cell of ``firmware_sim.fault_matrix`` (``fm.cells()``): what the
  gateway received in the live loop (``fm.run_cell(cell).received``), rig scenario, one mode,
  34 s of signal (about 2 960 frames a cell), not trimmed. Ticks: the frames' receive time
  stamps (microseconds from the first frame; error frames, whose stamps come from another
  clock, take the previous frame's tick). ``fault:clean`` is the clean stream.
* ``retune``: ``rig-ramp`` (stiffness ramp), two modes (10 and 25 Hz, 6 s memory), classic
  frames from the accelerator emulator, whose TuneRequests a live ``GatewayNode`` sent and
  the emulator answered with TuneAck, and its RescanRequests with its scan (RescanResult,
  TuneAck, the new filter's history; recorded as received). Trimmed to ``RETUNE_SECONDS``
  = 16 s of signal (about 4 500 frames: the 25 Hz mode's re-acquisition, moved by the scan
  with its history; the 60 s of tests/test_channel.py would be 17 000 frames).
* ``retune-fd``: the same with FilteredSampleFD frames (each filter's outputs in frames of
  their own, up to 13 each), 60 s (about 2 500 frames): during a transition the node pairs an
  instant's active and pending outputs across frames (its FD window), nine retunes.
* ``retune-fd-lost-active``: ``retune-fd`` with the first FD frame of active outputs sent
  during a transition dropped: its instants are bridged while their pending partners wait.
* ``bus-off``: the first 3 000 frames of ``retune`` with a bus-off error frame and the
  controller's restart after frame 2 000, then the end of stream.
* ``retune-lost-pending``: ``retune`` with the third pending (new filter) output dropped,
  here one of the re-acquisition's history: predicted (bridged), the swap goes on.
* ``retune-lost-history``: ``retune`` with the re-acquisition's whole history dropped: the node
  swaps late, on the new filter's active outputs.
Ticks of the recorded ``retune*`` sequences: the stream time of the end of the input block
after which the frame was sent, in microseconds, plus one tick per frame of the block.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, os.pardir))  # the project root: firmware_sim, gateway
sys.path.insert(0, HERE)

from make_vectors import c_real  # noqa: E402

FRAME, CHECK, FINISH, BUSOFF = 0, 1, 2, 3
KIND_NAMES = {FRAME: "FW_CH_FRAME", CHECK: "FW_CH_CHECK", FINISH: "FW_CH_FINISH", BUSOFF: "FW_CH_BUSOFF"}
FILTERED_BASE, FILTERED_FD, TUNE_ACK, RESCAN_RESULT = 0x200, 0x210, 0x081, 0x085
CHECK_INTERVAL = 200_000  # ticks (us): the node's receive timeout and stale-check period
TICKS = 1_000_000  # per second (gateway.protocol.e2e.C_TICKS_PER_SECOND)
RETUNE_SECONDS = 16.0  # classic: two retunes, both within the first 12 s
FD_SECONDS = 60.0  # FD: nine retunes of the two modes
RETUNE_BLOCK = 130  # input samples per accelerator block
BUS_OFF_AT, BUS_OFF_LENGTH = 2000, 3000  # frames of ``retune`` before the bus-off, in all

#: Message flags in the npz (``flags`` column).
F_EXT, F_ERR, F_RTR, F_FD = 1, 2, 4, 8

#: Node settings (gateway/node.py defaults, as the channel driver configures them).
NODE = dict(publish=True, publish_every=1, ack_timeout=25, max_retries=3, max_bridge=64, stale_after=1.0)


# ----------------------------------------------------------------------------- recording
class _RecordingBus:
    """A python-can bus stand-in that keeps every frame sent and delivers none."""

    def __init__(self):
        import can

        class Bus(can.BusABC):
            def __init__(self):
                super().__init__(channel="recording")
                self.sent = []

            def send(self, msg, timeout=None):
                self.sent.append(msg)

            def _recv_internal(self, timeout):
                return None, False

        self.bus = Bus()


def recording_bus():
    return _RecordingBus().bus


def fault_sequences():
    """(name, configs, [(tick, msg)]) of every fault-matrix cell."""
    from firmware_sim import fault_matrix as fm

    _, configs = fm.simulate(0)
    out = []
    for cell in fm.cells():
        live = fm.run_cell(cell)
        if live.error:
            raise RuntimeError(f"fault cell {cell.name!r}: {live.error}")
        timed, base, tick = [], None, 0
        for m in live.received:
            if not m.is_error_frame and m.timestamp:
                if base is None:
                    base = m.timestamp
                tick = max(tick, int(round((m.timestamp - base) * TICKS)))
            timed.append((tick, m))
        out.append((f"fault:{cell.name}", configs, timed))
    return out


def retune_sequence(fd=False, drop_pending=0, seconds=RETUNE_SECONDS, drop_active=0, drop_history=False):
    """Accelerator emulator on rig-ramp with a live node's TuneRequests answered
    (firmware_sim.answered_stream, as tests/test_channel.py records it), the gateway node as
    the live node; each frame's tick: the end of its input block, plus one per frame."""
    from firmware_sim.answered_stream import answered_stream
    from firmware_sim.plants import simulate
    from gateway.config import TrackerConfig
    from gateway.node import GatewayNode

    fs = 1000.0
    sim = simulate("rig-ramp", fs=fs, duration=seconds, seed=2)
    f0s = [10.0, 25.0]
    configs = [TrackerConfig(fs=fs, f0=f, memory=6.0) for f in f0s]
    bus = recording_bus()
    now = [0.0]
    node = GatewayNode(bus, configs, configure=False, clock=lambda: now[0], **NODE)
    timed = []
    place = {"at": None, "next": 0}

    def on_frame(at, msg):
        if at != place["at"]:
            place["at"], place["next"] = at, int(round(at / fs * TICKS))
        tick = place["next"]
        place["next"] += 1
        timed.append((tick, msg))
        now[0] = tick / TICKS

    answered_stream(node, fs, f0s, sim.signal, RETUNE_BLOCK, fd=fd, drop_pending=drop_pending,
                    drop_active=drop_active, drop_history=drop_history, on_frame=on_frame)
    name = "retune" + ("-fd" if fd else "") + ("-lost-pending" if drop_pending else "") + \
        ("-lost-active" if drop_active else "") + ("-lost-history" if drop_history else "")
    bus.shutdown()
    return name, configs, timed, node.stats


def controller_bus_off():
    """SocketCAN error frames (linux/can/error.h): bus-off with the controller's passive
    state, then the controller restarted (as tests/test_channel.py sends them)."""
    import can

    return (can.Message(arbitration_id=0x040 | 0x004, is_error_frame=True, data=bytes([0, 0x20, 0, 0, 0, 0, 0, 0])),
            can.Message(arbitration_id=0x100, is_error_frame=True, data=bytes(8)))


# ----------------------------------------------------------------------------- node inputs
def node_inputs(timed):
    """[(kind, tick, msg or None)]: the frames with the receive loop's stale checks."""
    out, last_check = [], None
    for tick, msg in timed:
        if last_check is None:
            last_check = tick
        while tick - last_check > CHECK_INTERVAL:
            # a silence: a check every interval (receive timeouts), the last one at the frame
            last_check = last_check + CHECK_INTERVAL if tick - last_check > 2 * CHECK_INTERVAL else tick
            out.append((CHECK, last_check, None))
        out.append((FRAME, tick, msg))
    return out


def replay(configs, inputs, watch=None):
    """The Python gateway node fed ``inputs`` (configure=False, the tick clock, a recording
    bus). ``watch(k, calls)``: after input k, the node-wide calls it made in handle() (finish,
    bus_off), for the C events. Returns (node, frames sent)."""
    from gateway.node import GatewayNode

    bus = recording_bus()
    now = [0.0]
    node = GatewayNode(bus, configs, configure=False, clock=lambda: now[0], **NODE)
    calls = []
    if watch is not None:
        for meth in ("finish", "bus_off"):
            def wrapped(*args, _f=getattr(node, meth), _m=meth):
                calls.append(_m)
                return _f(*args)
            setattr(node, meth, wrapped)
    for k, (kind, tick, msg) in enumerate(inputs):
        now[0] = tick / TICKS
        calls.clear()
        if kind == CHECK:
            node.check_stale(now[0])
        else:
            node.handle(msg)
        if watch is not None:
            watch(k, list(calls))
    bus.shutdown()
    return node, bus.sent


def routed_to_channel(msg, n_modes):
    """Whether the node hands this frame to a channel (or unpacks it for one)."""
    if msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
        return False
    mid = msg.arbitration_id
    return FILTERED_BASE <= mid < FILTERED_BASE + n_modes or mid in (FILTERED_FD, TUNE_ACK, RESCAN_RESULT)


def c_events(configs, inputs):
    """The C events of one sequence: [(kind, tick, can_id, data bytes)]."""
    node_events = {}

    def watch(k, calls):
        kind, _, msg = inputs[k]
        if kind != FRAME or msg is None or routed_to_channel(msg, len(configs)):
            return
        if "finish" in calls:
            node_events[k] = FINISH
        elif "bus_off" in calls:
            if not msg.is_error_frame:
                raise RuntimeError("a bus-off outside an error frame")
            node_events[k] = BUSOFF

    replay(configs, inputs, watch)
    events = []
    for k, (kind, tick, msg) in enumerate(inputs):
        if kind == CHECK:
            events.append((CHECK, tick, 0, b""))
        elif routed_to_channel(msg, len(configs)):
            events.append((FRAME, tick, msg.arbitration_id, bytes(msg.data or b"")))
        elif k in node_events:
            events.append((node_events[k], tick, 0, b""))
    return events


def checksum(events) -> int:
    """FNV-1a 32 over tick (4 bytes LE), ID (2 LE), kind, length and data of every event
    (as run_channel.c computes it)."""
    h = 2166136261
    for kind, tick, can_id, data in events:
        blob = int(tick).to_bytes(4, "little") + int(can_id).to_bytes(2, "little") + bytes([kind, len(data)]) + data
        for byte in blob:
            h = ((h ^ byte) * 16777619) & 0xFFFFFFFF
    return h


# ----------------------------------------------------------------------------- output
C_MODE_FIELDS = (("f0", "f0"), ("cycles", "cycles"), ("memory", "memory_s"), ("tolerance", "tolerance"),
                 ("retune_interval", "min_retune_s"), ("samples_per_period", "samples_per_period"))


def c_ident(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name)


def c_name(name: str) -> str:
    """The sequence's name in the output: no spaces (one word of a line)."""
    return name.replace(" ", "_")


def render_c(seqs) -> str:
    lines = ["/* Generated by firmware/make_channel_vectors.py -- do not edit. */",
             '#include "channel_vectors.h"', ""]
    pool, pool_lines = 0, []
    for name, configs, events in seqs:
        ident = c_ident(name)
        lines.append(f"static const fw_ch_mode modes_{ident}[] = {{")
        for cfg in configs:
            members = [f".{m} = {c_real(getattr(cfg, f))}" for f, m in C_MODE_FIELDS]
            members += [f".estimator = {'MGW_EST_LS' if cfg.estimator == 'ls' else 'MGW_EST_RIV'}",
                        f".adapt = {1 if cfg.adapt else 0}"]
            lines.append("    {" + ", ".join(members) + "},")
        lines.append("};")
        lines.append(f"static const fw_ch_event events_{ident}[] = {{")
        for kind, tick, can_id, data in events:
            lines.append(f"    {{{tick}u, {pool}u, 0x{can_id:03x}u, {KIND_NAMES[kind]}, {len(data)}u}},")
            if data:
                pool_lines.append("    " + ",".join(f"0x{b:02x}" for b in data) + ",")
                pool += len(data)
        lines.append("};")
    lines += ["", "const fw_ch_seq fw_ch_seqs[] = {"]
    for name, configs, events in seqs:
        ident = c_ident(name)
        lines.append(f'    {{"{c_name(name)}", {c_real(configs[0].fs)}, {len(configs)}u, modes_{ident}, '
                     f"{len(events)}u, events_{ident}}},")
    lines += ["};", f"const uint32_t fw_ch_seq_count = {len(seqs)}u;", "",
              f"const uint8_t fw_ch_bytes[{max(pool, 1)}] = {{"]
    lines += pool_lines or ["    0,"]
    lines += ["};", ""]
    return "\n".join(lines)


def pack_inputs(inputs):
    """The node inputs as arrays (npz): kind, tick, id, flags, length, data (64 bytes)."""
    n = len(inputs)
    kind = np.zeros(n, np.uint8)
    tick = np.zeros(n, np.uint32)
    ids = np.zeros(n, np.uint32)
    flags = np.zeros(n, np.uint8)
    length = np.zeros(n, np.uint8)
    data = np.zeros((n, 64), np.uint8)
    for k, (kd, tk, msg) in enumerate(inputs):
        kind[k], tick[k] = kd, tk
        if msg is None:
            continue
        ids[k] = msg.arbitration_id
        flags[k] = ((F_EXT if msg.is_extended_id else 0) | (F_ERR if msg.is_error_frame else 0)
                    | (F_RTR if msg.is_remote_frame else 0) | (F_FD if msg.is_fd else 0))
        raw = bytes(msg.data or b"")
        if not msg.is_remote_frame and msg.dlc != len(raw):
            raise ValueError(f"frame {k}: DLC {msg.dlc} with {len(raw)} data bytes")
        length[k] = len(raw)
        data[k, :len(raw)] = np.frombuffer(raw, np.uint8)
    return dict(kind=kind, tick=tick, id=ids, flags=flags, length=length, data=data)


def unpack_inputs(arrays):
    """Inverse of pack_inputs: [(kind, tick, can.Message or None)]."""
    import can

    out = []
    for kd, tk, mid, fl, ln, data in zip(arrays["kind"], arrays["tick"], arrays["id"], arrays["flags"],
                                        arrays["length"], arrays["data"]):
        if kd == CHECK:
            out.append((CHECK, int(tk), None))
            continue
        msg = can.Message(arbitration_id=int(mid), is_extended_id=bool(fl & F_EXT),
                          is_error_frame=bool(fl & F_ERR), is_remote_frame=bool(fl & F_RTR),
                          is_fd=bool(fl & F_FD), data=bytes(data[:ln]), check=False)
        out.append((FRAME, int(tk), msg))
    return out


def config_dict(cfg) -> dict:
    return {f: getattr(cfg, f) for f in cfg.__dataclass_fields__}


def write(out_dir: str) -> None:
    os.makedirs(out_dir, exist_ok=True)
    recorded = []
    for kw, want in ((dict(), "retunes"), (dict(fd=True, seconds=FD_SECONDS), "retunes"),
                     (dict(fd=True, seconds=FD_SECONDS, drop_active=1), "samples_bridged"),
                     (dict(drop_pending=3), "samples_bridged"), (dict(drop_history=True), "retunes")):
        name, configs, timed, stats = retune_sequence(**kw)
        if getattr(stats, want) < 1:
            raise RuntimeError(f"{name}: no {want} in the recorded run")
        recorded.append((name, configs, timed))
        if not kw:  # the same traffic with a bus-off and the controller's restart in it
            bus_off, restarted = controller_bus_off()
            cut = timed[:BUS_OFF_AT] + [(timed[BUS_OFF_AT][0], bus_off), (timed[BUS_OFF_AT][0], restarted)] \
                + timed[BUS_OFF_AT:BUS_OFF_LENGTH] + [(timed[BUS_OFF_LENGTH][0], timed[-1][1])]
            recorded.append(("bus-off", configs, cut))
    recorded += fault_sequences()
    seqs, arrays, meta = [], {}, []
    for k, (name, configs, timed) in enumerate(recorded):
        inputs = node_inputs(timed)
        events = c_events(configs, inputs)
        seqs.append((name, configs, events))
        for key, value in pack_inputs(inputs).items():
            arrays[f"s{k}_{key}"] = value
        meta.append(dict(name=c_name(name), configs=[config_dict(c) for c in configs], events=len(events),
                         frames=sum(1 for e in events if e[0] == FRAME), received=len(timed),
                         checksum=checksum(events)))
    with open(os.path.join(out_dir, "channel_data.c"), "w") as f:
        f.write(render_c(seqs))
    np.savez(os.path.join(out_dir, "channel_vectors.npz"), meta=np.array(json.dumps(meta)),
             node=np.array(json.dumps(NODE)), **arrays)


def load(path: str):
    """[(meta dict, [TrackerConfig], node inputs)] from channel_vectors.npz."""
    from gateway.config import TrackerConfig

    data = np.load(path)
    meta = json.loads(str(data["meta"]))
    out = []
    for k, m in enumerate(meta):
        arrays = {key: data[f"s{k}_{key}"] for key in ("kind", "tick", "id", "flags", "length", "data")}
        out.append((m, [TrackerConfig(**c) for c in m["configs"]], unpack_inputs(arrays)))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="build", help="output directory (default: build)")
    args = parser.parse_args(argv)
    write(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
