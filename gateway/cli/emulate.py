"""``modal-gateway emulate``: the FPGA wavelet accelerator as a CAN node.

Raw samples come from a simulated structure (``--scenario``), a file (``--input`` with
``--fs``), or RawSample frames of a DAQ on the bus (``--from-bus``). The node filters them at
the commanded centre frequencies, serves tune requests and ends with an end-of-stream
heartbeat. ``--serve-slcan`` puts it behind an emulated SLCAN adapter on a pseudo-terminal
(printed as ``PORT <path>``) for a gateway in another process: ``run --bus slcan:<path>``.
"""

from __future__ import annotations

import sys

from firmware_sim import scenarios

from ..errors import UsageError


def register(sub) -> None:
    p = sub.add_parser("emulate", help="the FPGA wavelet accelerator node", description=__doc__)
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--bus", metavar="SPEC", help="INTERFACE:CHANNEL, e.g. socketcan:vcan0")
    where.add_argument("--serve-slcan", action="store_true",
                       help="present the node as an SLCAN adapter on a new pseudo-terminal")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--scenario", choices=sorted(scenarios.SCENARIOS), help="simulated structure")
    src.add_argument("--input", metavar="FILE", help="raw signal: one-column CSV or .npy (needs --fs)")
    src.add_argument("--from-bus", action="store_true", help="filter the DAQ's RawSample frames")
    p.add_argument("--fs", type=float, help="sampling rate of --input / --from-bus, Hz")
    p.add_argument("--mode", type=float, action="append", metavar="F0",
                   help="start-up centre frequency of a mode (default: the scenario's modes)")
    p.add_argument("--cycles", type=float, default=None,
                   help="wavelet cycles (default: the scenario's, else 3)")
    p.add_argument("--samples-per-period", type=float, default=8.0)
    p.add_argument("--estimator", choices=("riv", "ls"), default="riv",
                   help="the gateway's estimator (sets how long old and new filters run together)")
    p.add_argument("--duration", type=float, help="scenario length, s")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--realtime", action="store_true", help="pace the input at fs")
    p.add_argument("--fd", action="store_true", help="CAN FD frames, several samples each")
    p.add_argument("--max-ahead", type=int, metavar="N",
                   help="flow control: stay at most N decimated instants ahead of the gateway's results "
                        "(against run --publish-every M, use N >= M)")
    p.add_argument("--open-timeout", type=float, default=60.0,
                   help="--serve-slcan: seconds to wait for the gateway to open the port")
    p.set_defaults(func=run)


def _signal(args):
    if args.scenario:
        sc, sim, f0s = scenarios.simulate(args.scenario, duration=args.duration, seed=args.seed)
        if args.cycles is None:
            args.cycles = sc.cycles
        return sim.signal, sim.fs, f0s
    if not args.fs or args.fs <= 0:
        raise UsageError("--input and --from-bus need --fs HZ")
    if not args.mode:
        raise UsageError("--input and --from-bus need at least one --mode F0")
    if args.from_bus:
        return None, args.fs, args.mode
    from ..signal_io import read_signal

    return read_signal(args.input), args.fs, args.mode


def run(args) -> int:
    import can

    from firmware_sim.accelerator import Accelerator, AcceleratorNode, signal_blocks

    from ..bus import open_bus

    signal, fs, f0s = _signal(args)
    if args.cycles is None:
        args.cycles = 3.0
    if args.mode:
        f0s = args.mode
    accel = Accelerator(fs, f0s, cycles=args.cycles, samples_per_period=args.samples_per_period,
                        estimator=args.estimator)
    block = min(accel.decimation(k) for k in range(len(f0s)))
    source = None if signal is None else signal_blocks(signal, block)

    def node(bus):
        return AcceleratorNode(bus, accel, source, realtime=args.realtime, fd=args.fd,
                               max_ahead=args.max_ahead)

    if args.serve_slcan:
        from firmware_sim.slcan_device import SlcanDevice

        channel = f"accelerator-slcan-{id(accel)}"  # private to this process
        with can.Bus(interface="virtual", channel=channel) as adapter_side, \
                can.Bus(interface="virtual", channel=channel) as node_side, \
                SlcanDevice(adapter_side) as device:
            print(f"PORT {device.port_name}", flush=True)
            if not device.wait_opened(args.open_timeout):
                print("modal-gateway emulate: error: nobody opened the SLCAN port", file=sys.stderr)
                return 1
            stats = node(node_side).run()
            device.wait_closed(args.open_timeout)  # until the gateway has read everything
    else:
        bus = open_bus(args.bus, fd=args.fd)
        try:
            stats = node(bus).run()
        finally:
            bus.shutdown()
    print(f"accelerator: {stats.samples} samples, {stats.outputs} filtered outputs, "
          f"{stats.tunes_applied} tunes applied, {stats.tunes_rejected} rejected", file=sys.stderr)
    return 0
