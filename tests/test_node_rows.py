"""``GatewayNode(keep_rows=False)``: every row still reaches the sink, none stays in memory.

``modal-gateway run`` uses it: a gateway that watches a structure for days would otherwise
hold every estimate it ever made (about 260 bytes each, measured below).
"""

from __future__ import annotations

import tracemalloc

import can
import numpy as np
import pytest

from gateway.cli.bench_gateway import make_frames
from gateway.config import TrackerConfig
from gateway.node import BusSilent, GatewayNode
from gateway.results import ROW_DTYPE


class DropBus(can.BusABC):
    def __init__(self):
        super().__init__(channel="drop")

    def send(self, msg, timeout=None):
        pass

    def _recv_internal(self, timeout):
        return None, False


class ListSink:
    def __init__(self):
        self.rows = []

    def write(self, *row):
        self.rows.append(row)


class CountSink:
    """Counts rows and keeps none (so that only the node's own memory is measured)."""

    def __init__(self):
        self.rows = 0

    def write(self, *row):
        self.rows += 1


CONFIGS = [TrackerConfig(fs=1000.0, f0=f) for f in (10.0, 20.0)]


@pytest.fixture(scope="module")
def frames():
    return make_frames(1000.0, [10.0, 20.0], 20.0, seed=3)


def _feed(frames, keep_rows, sink_type=ListSink):
    bus, sink = DropBus(), sink_type()
    node = GatewayNode(bus, CONFIGS, sink=sink, keep_rows=keep_rows, configure=False)
    msgs, end = frames
    warm = 500
    for m in msgs[:warm]:
        node.handle(m)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for m in msgs[warm:]:
        node.handle(m)
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    node.handle(end)
    bus.shutdown()
    return node, sink, grown / (len(msgs) - warm)


def test_rows_go_to_the_sink_and_nowhere_else(frames):
    kept, kept_sink, _ = _feed(frames, keep_rows=True)
    lean, lean_sink, _ = _feed(frames, keep_rows=False)
    rows = kept.rows()
    assert len(rows) == len(frames[0]) > 1000
    got = np.array(lean_sink.rows, dtype=ROW_DTYPE)
    for col in ROW_DTYPE.names:  # the same rows, bit for bit
        np.testing.assert_array_equal(got[col], rows[col], err_msg=col)
    assert lean_sink.rows == kept_sink.rows
    assert lean.latest == kept.latest and lean.stats.estimates == kept.stats.estimates
    with pytest.raises(RuntimeError, match="keeps no rows"):
        lean.rows()
    # Memory: rows kept cost about 260 B an estimate; without them the node does not grow.
    _, counted, per_frame_kept = _feed(frames, keep_rows=True, sink_type=CountSink)
    _, counted_lean, per_frame_lean = _feed(frames, keep_rows=False, sink_type=CountSink)
    assert counted.rows == counted_lean.rows == len(rows)
    assert per_frame_kept > 150
    assert per_frame_lean < 8


def test_run_command_keeps_no_rows(monkeypatch, tmp_path):
    """``modal-gateway run`` builds its node with keep_rows=False (its rows are in the CSV)."""
    import gateway.node
    from gateway.cli import main

    seen = {}

    class Probe(GatewayNode):
        def __init__(self, *args, **kwargs):
            seen.update(kwargs)
            super().__init__(*args, **kwargs)

        def run(self, *args, **kwargs):
            raise BusSilent("probe: stop at once")

    monkeypatch.setattr(gateway.node, "GatewayNode", Probe)
    rc = main(["run", "--bus", "virtual:test-node-rows", "--mode", "10", "--fs", "1000",
               "--out", str(tmp_path / "out.csv")])
    assert rc != 0 and seen.get("keep_rows") is False
