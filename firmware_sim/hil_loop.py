"""The whole HIL loop in one process: the accelerator emulator (a thread) and the gateway node
on one python-can bus (``demo``, the HIL tests, the fault matrix's clean reference)."""

from __future__ import annotations

import threading

from gateway.affinity import one_cpu
from gateway.bus import open_bus
from gateway.config import TrackerConfig
from gateway.errors import UsageError
from gateway.node import GatewayNode

from .accelerator import Accelerator, AcceleratorNode, signal_blocks


def run_loop(spec: str, signal, fs: float, configs: list[TrackerConfig], sink=None, progress=None,
             listener=None, fd: bool = False, max_ahead: int = 0, publish_every: int = 1,
             max_seconds: float | None = None, pin: bool = True, configured_by_gateway: bool = False,
             configure_timeout: float = 10.0, airspeed=None, flutter=None, pair=None):
    """Accelerator (thread) and gateway on the bus ``spec``; returns (node, accelerator node).

    The gateway starts with its start-up handshake (docs/protocol.md). By default the
    accelerator is built with the gateway's f0s, so it streams at once and the handshake
    changes nothing (the results are ``track``'s); ``configured_by_gateway`` builds it without
    modes, so that it waits (up to ``configure_timeout`` s) for the gateway's start-up
    TuneRequests, and its filters are then at the f0s on the request's 1e-4 Hz grid.

    ``listener``, if given, is called with every frame the gateway receives (for tests that
    replay the traffic). ``fd``: the accelerator sends FilteredSampleFD frames. The
    accelerator stays at most ``max_ahead`` instants ahead of the gateway's results (0:
    lockstep, so retunes apply where the offline tracker applies them); the gateway publishes
    every ``publish_every``-th estimate (lockstep needs every one). ``max_seconds`` bounds
    the gateway's run (wall time). ``pin``: both threads run on one CPU meanwhile (they share
    the GIL; see gateway/affinity.py). ``airspeed`` (m/s per input sample): the accelerator
    node also sends it as FlightCondition frames; ``flutter`` (a FlutterSettings): the
    gateway runs its flutter monitor on them (``node.flutter_updates``). ``pair`` (a
    gateway.pair.PairConfig): the accelerator node also puts the raw samples on the bus (as the
    DAQ would) and the gateway runs the pair estimator on them (its modes after ``configs``').
    """
    bus_accel, bus_gateway = open_bus(spec), open_bus(spec)
    accel = Accelerator(fs, None if configured_by_gateway else [c.f0 for c in configs],
                        cycles=configs[0].cycles, samples_per_period=configs[0].samples_per_period,
                        estimator=configs[0].estimator)
    block = min(c.decimation for c in configs)
    accel_node = AcceleratorNode(bus_accel, accel, source=signal_blocks(signal, block),
                                 max_ahead=max_ahead, ahead_timeout=2.0, fd=fd,
                                 configure_timeout=configure_timeout, airspeed=airspeed,
                                 raw_out=pair is not None)
    failure: list[BaseException] = []

    def accel_thread():
        try:
            accel_node.run()
        except BaseException as exc:  # reported by the caller's thread
            failure.append(exc)

    thread = threading.Thread(target=accel_thread, name="accelerator", daemon=True)
    try:
        node = GatewayNode(bus_gateway, configs, sink=sink, publish_every=publish_every, flutter=flutter,
                           pair=pair)
        if listener is not None:
            handle = node.handle

            def handle_and_listen(msg):
                listener(msg)
                handle(msg)

            node.handle = handle_and_listen
        with one_cpu(pin):
            thread.start()
            node.run(progress=progress, max_seconds=max_seconds)
            thread.join(timeout=10.0)
    finally:
        accel_node.stop()
        bus_accel.shutdown()
        bus_gateway.shutdown()
    if failure:
        raise UsageError(f"accelerator node failed: {failure[0]}")
    return node, accel_node
