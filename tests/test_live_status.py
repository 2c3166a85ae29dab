"""The gateway's live status line (``run --progress``, ``demo`` on a terminal)."""

from __future__ import annotations

import io

import can

from gateway.status_line import LiveStatus, status_line
from gateway.cli.bench_gateway import make_frames
from gateway.config import TrackerConfig
from gateway.node import GatewayNode


class DropBus(can.BusABC):
    def __init__(self):
        super().__init__(channel="drop")

    def send(self, msg, timeout=None):
        pass

    def _recv_internal(self, timeout):
        return None, False


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True


def _node():
    frames, _ = make_frames(1000.0, [10.0, 20.0], 20.0, seed=4)
    bus = DropBus()
    node = GatewayNode(bus, [TrackerConfig(fs=1000.0, f0=f) for f in (10.0, 20.0)])
    for m in frames:
        node.handle(m)
    bus.shutdown()
    return node


def test_status_line_gives_every_mode_with_its_bounds():
    node = _node()
    line = status_line(node)
    assert line.startswith("t = ") and f"frames {node.stats.frames} " in line and "lost 0" in line
    for mode in (0, 1):
        _, (f, z, sf, sz, _, _) = node.latest[mode]
        assert f"m{mode} {f:.3f}±{3 * sf:.3f} Hz {100 * z:.2f}±{300 * sz:.2f} %" in line
    assert "stale" not in line
    node.check_stale(node.clock() + 10.0)  # a silent accelerator
    assert status_line(node).count("* stale") == 2


def test_live_status_redraws_on_a_terminal_and_appends_in_a_log():
    node = _node()
    log = io.StringIO()
    live = LiveStatus(log)
    live(node)
    live(node)
    live.close()
    assert log.getvalue().count("\n") == 2 and "\r" not in log.getvalue()
    term = FakeTerminal()
    live = LiveStatus(term)
    live(node)
    live(node)
    live.close()
    text = term.getvalue()
    assert text.count("\r") == 2 and text.endswith("\n") and text.count("\n") == 1
