"""CAN controller error frames: decoded (SocketCAN encoding), counted, bus-off flags stale.

The frames are built as python-can's socketcan backend delivers them (error class bits in
the arbitration ID, details in the data bytes, linux/can/error.h). On a real vcan0 (``make
test-vcan``), a frame sent with the error flag reaches the node through the kernel.
"""

from __future__ import annotations

import os

import can
import numpy as np
import pytest

from firmware_sim import fault_matrix as fm
from gateway.cli.run import error_frames_of
from gateway.config import STATUS_BITS
from gateway.node import GatewayNode
from gateway.protocol.controller import ControllerError, controller_error
from conftest import RecordingBus

STALE = STATUS_BITS["stale"]


def error_frame(ident: int, data: bytes = bytes(8)) -> can.Message:
    return can.Message(arbitration_id=ident, data=data, is_error_frame=True, is_extended_id=False)


def test_decode_classes_states_and_counters():
    err = controller_error(error_frame(0x040 | 0x004 | 0x200, bytes([0, 0x30, 0, 0, 0, 0, 131, 12])))
    assert err == ControllerError(("controller", "bus_off", "error_counters"), ("rx_passive", "tx_passive"),
                                  131, 12)
    assert err.bus_off and err.events() == ("controller", "bus_off", "rx_passive", "tx_passive")
    err = controller_error(error_frame(0x100))
    assert err.classes == ("restarted",) and not err.bus_off and err.tx_errors is None
    err = controller_error(error_frame(0x004, bytes([0, 0x41])))  # overflow, back to active
    assert err.states == ("rx_overflow", "back_to_active")
    assert controller_error(error_frame(0x004 | 0x200, b"")) == ControllerError(("controller", "error_counters"), ())
    every = controller_error(error_frame(0x3FF, bytes([0, 0x7F, 0, 0, 0, 0, 1, 2])))
    assert len(every.classes) == 10 and len(every.states) == 7
    assert controller_error(can.Message(arbitration_id=0x040, data=bytes(8))) is None  # a data frame



@pytest.fixture(scope="module")
def clean_traffic():
    cell = next(c for c in fm.cells() if c.name == "clean")
    live = fm.run_cell(cell)
    assert not live.error, live.error
    _, configs = fm.simulate(0)
    return live.received, configs


def _replay(frames, configs, inject=None, **kwargs):
    """Replay ``frames``; ``inject`` maps a position to error frames handled before it, and
    what the node looked like right after them."""
    bus = RecordingBus()
    node = GatewayNode(bus, configs, idle_timeout=3.0, **kwargs)
    seen = {}
    for k, m in enumerate(frames):
        if k in (inject or {}):
            for e in inject[k]:
                node.handle(e)
            seen[k] = (dict(node.latest), len(bus.sent), node.stats.stale_events)
        node.handle(m)
    bus.shutdown()
    return node, bus.sent, seen


def test_bus_off_flags_every_mode_stale_until_fresh_samples(clean_traffic):
    frames, configs = clean_traffic
    at = len(frames) // 2
    bus_off = error_frame(0x040 | 0x004, bytes([0, 0x20, 0, 0, 0, 0, 0, 0]))
    restarted = error_frame(0x100)
    plain, sent_plain, seen_plain = _replay(frames, configs, inject={at: []})
    node, sent, seen = _replay(frames, configs, inject={at: [bus_off], at + 1: [restarted]})
    latest, n_sent, stale_events = seen[at]
    assert latest and all(est[5] & STALE for _, est in latest.values())  # every mode, at once
    assert stale_events == len(latest) == len(configs)
    assert n_sent == seen_plain[at][1]  # nothing sent for the marks: the controller is off the bus
    assert [bytes(m.data) for m in sent] == [bytes(m.data) for m in sent_plain]
    assert node.stats.controller == {"bus_off": 1, "controller": 1, "tx_passive": 1, "restarted": 1}
    assert node.stats.error_frames == 2 and node.stats.rejected_frames == plain.stats.rejected_frames + 2
    # Fresh samples clear the marks; no estimate changed.
    assert not any(est[5] & STALE for _, est in node.latest.values())
    for col in plain.rows().dtype.names:
        np.testing.assert_array_equal(node.rows()[col], plain.rows()[col], err_msg=col)


def test_error_frames_not_decoded_are_only_counted(clean_traffic):
    frames, configs = clean_traffic
    at = len(frames) // 2
    node, _, seen = _replay(frames, configs, inject={at: [error_frame(0x040)]}, error_frames=None)
    assert node.stats.error_frames == 1 and node.stats.controller == {}
    latest, _, stale_events = seen[at]
    assert stale_events == 0 and not any(est[5] & STALE for _, est in latest.values())


def test_error_frame_encoding_is_checked():
    with pytest.raises(ValueError, match="error_frames"):
        GatewayNode(RecordingBus(), fm.simulate(0)[1], error_frames="pcan")
    assert error_frames_of("socketcan") == "socketcan" and error_frames_of("virtual") == "socketcan"
    assert error_frames_of("pcan") is None and error_frames_of("slcan") is None


@pytest.mark.vcan
@pytest.mark.skipif(not os.path.exists("/sys/class/net/vcan0"),
                    reason="no vcan0 on this kernel; `make test-vcan` runs this test in a VM")
def test_vcan_delivers_controller_errors_to_the_node():
    """An error frame through the kernel's SocketCAN (raw socket -> vcan0 -> raw socket)."""
    from gateway.bus import open_bus

    tx = can.Bus(interface="socketcan", channel="vcan0")
    rx = open_bus("socketcan:vcan0")
    try:
        node = GatewayNode(rx, fm.simulate(0)[1], error_frames=error_frames_of("socketcan"))
        tx.send(error_frame(0x040 | 0x004 | 0x200, bytes([0, 0x30, 0, 0, 0, 0, 140, 7])))
        msg = rx.recv(timeout=2.0)
        assert msg is not None and msg.is_error_frame
        assert controller_error(msg).tx_errors == 140
        node.handle(msg)
        assert node.stats.controller == {"bus_off": 1, "controller": 1, "rx_passive": 1, "tx_passive": 1}
    finally:
        tx.shutdown()
        rx.shutdown()


def test_run_command_decodes_and_prints_controller_errors(monkeypatch, tmp_path, capsys):
    import gateway.node
    from gateway.cli import main
    from gateway.node import GatewayStats

    seen = {}

    class Probe(GatewayNode):
        def __init__(self, *args, **kwargs):
            seen.update(kwargs)
            super().__init__(*args, **kwargs)

        def run(self, *args, **kwargs):  # as if the bus had gone off once and come back
            return GatewayStats(error_frames=2, controller={"restarted": 1, "bus_off": 1}, end_of_stream=True)

    monkeypatch.setattr(gateway.node, "GatewayNode", Probe)
    rc = main(["run", "--bus", "virtual:test-controller-errors", "--mode", "10", "--fs", "1000",
               "--out", str(tmp_path / "out.csv")])
    assert rc == 0 and seen["error_frames"] == "socketcan"
    assert "controller: 2 error frames (bus_off 1, restarted 1)" in capsys.readouterr().out
