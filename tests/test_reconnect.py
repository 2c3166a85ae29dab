"""The serial adapter unplugged under a running gateway: the node reopens it and carries on.

The accelerator sits behind an emulated SLCAN adapter on a pseudo-terminal; the gateway
opens it with python-can's slcan interface. Mid-stream the gateway's serial port is closed
underneath it (as when the USB adapter is pulled): python-can raises on the next read, the
node marks its modes stale, reopens the port (the adapter accepts the new open) and goes on
with the estimators it had. Frames sent while the port was closed are lost, which E2E counts
and the node bridges or resynchronises.
"""

from __future__ import annotations

import threading

import can
import numpy as np
import pytest

from firmware_sim.accelerator import Accelerator, AcceleratorNode, signal_blocks
from firmware_sim.plants import simulate
from firmware_sim.slcan_device import SlcanDevice
from gateway.config import NODE_INVALID_MASK, STATUS_BITS, TrackerConfig
from gateway.node import BusLost, GatewayNode


def open_slcan(port):
    return can.Bus(interface="slcan", channel=port, bitrate=500000, sleep_after_open=0)


@pytest.mark.slcan
def test_gateway_reopens_an_unplugged_serial_adapter():
    sim = simulate("rig", duration=40.0, seed=2)
    cfg = TrackerConfig(fs=sim.fs, f0=10.0, memory=5.0)
    channel = f"reconnect-{id(sim)}"
    with can.Bus(interface="virtual", channel=channel) as adapter_side, \
            can.Bus(interface="virtual", channel=channel) as node_side, \
            SlcanDevice(adapter_side) as device:
        accel = AcceleratorNode(node_side, Accelerator(sim.fs, [10.0]),
                                source=signal_blocks(sim.signal, cfg.decimation),
                                max_ahead=8, ahead_timeout=0.05)
        node = GatewayNode(open_slcan(device.port_name), [cfg],
                           reopen=lambda: open_slcan(device.port_name), reconnect_timeout=10.0)
        handle = node.handle
        seen = [0]

        def handle_and_unplug(msg):
            seen[0] += 1
            if seen[0] == 1200:  # about 15 s into the stream: pull the adapter
                node.bus.serialPortOrig.close()
            handle(msg)

        node.handle = handle_and_unplug
        thread = threading.Thread(target=accel.run, daemon=True)
        thread.start()
        try:
            stats = node.run(max_seconds=120.0)
        finally:
            accel.stop()
            thread.join(timeout=10.0)
            node.bus.shutdown()
    assert stats.end_of_stream
    assert stats.bus_failures == 1 and stats.reconnects == 1
    rows = node.rows()
    for name in ("freq_hz", "damping", "freq_sigma_hz", "damping_sigma"):
        assert np.all(np.isfinite(rows[name]))
    # The estimate right after the outage is flagged; the stream is then back to fresh estimates
    # near the truth (10 Hz, 2 %).
    assert np.any(rows["status"] & STATUS_BITS["stale"])
    late = rows[rows["time_s"] > rows["time_s"][-1] - 5.0]
    fresh = late[(late["status"] & NODE_INVALID_MASK) == 0]
    assert len(fresh) > 0.8 * len(late)
    assert abs(np.median(fresh["freq_hz"]) - 10.0) < 0.2


def test_without_reopen_a_failed_bus_is_bus_lost():
    class Broken(can.BusABC):
        def __init__(self):
            super().__init__(channel="broken")

        def _recv_internal(self, timeout):
            raise can.CanOperationError("adapter gone")

        def send(self, msg, timeout=None):
            raise can.CanOperationError("adapter gone")

    node = GatewayNode(Broken(), [TrackerConfig(fs=1000.0, f0=10.0)])
    with pytest.raises(BusLost, match="adapter gone"):
        node.run(max_seconds=5.0)
