"""``modal-gateway emulate``: the FPGA wavelet accelerator as a CAN node.

Raw samples come from a simulated structure (``--scenario``), a file (``--input`` with
``--fs``), or RawSample frames of a DAQ on the bus (``--from-bus``). The node filters them,
serves tune requests and ends with an end-of-stream heartbeat.

Which modes it filters: with ``--mode`` (or a scenario's modes) the accelerator is
stand-alone and streams at once; a gateway's start-up TuneRequests are then answered without
a change when they ask for the filter already running (otherwise they are ordinary retunes).
Without ``--mode``, ``--input`` and ``--from-bus`` wait, up to ``--configure-timeout``
seconds, for the gateway (``modal-gateway run --mode F0 ...``) to configure every mode with
its start-up TuneRequests and its heartbeat, as a real accelerator is configured
(docs/protocol.md, "Start-up configuration"). ``--serve-slcan`` puts the node behind an
emulated SLCAN adapter on a pseudo-terminal (printed as ``PORT <path>``) for a gateway in
another process: ``run --bus slcan:<path>``.

The node also plays the air data system where there is an airspeed: a scenario's own (the
flutter wing's) or ``--airspeed AIRSPEED.csv`` beside ``--input`` (``time_s`` and
``airspeed_m_s`` or ``dynamic_pressure_pa``, linearly interpolated to the samples). It sends
it as FlightCondition frames, 10 per second of input, for a gateway's flutter monitor
(``run --flutter-pair I,J``).
"""

from __future__ import annotations

import sys

from firmware_sim import scenarios

from ..config import SPP_MAX, SPP_MIN
from ..errors import UsageError
from . import _checks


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
    p.add_argument("--airspeed", metavar="AIRSPEED.csv",
                   help="with --input: the airspeed to send as FlightCondition frames")
    p.add_argument("--raw-out", action="store_true",
                   help="also put the raw samples on the bus (RawSample, RawSampleFD with --fd), as the DAQ "
                        "would: for a gateway's --pair")
    p.add_argument("--mode", type=float, action="append", metavar="F0",
                   help="start-up centre frequency of a mode, for a stand-alone accelerator that "
                        "streams at once (default: the scenario's modes; with --input / --from-bus, "
                        "none: the gateway configures the modes at start-up)")
    p.add_argument("--cycles", type=float, default=None,
                   help="wavelet cycles of the --mode / scenario filters (default: the scenario's, "
                        "else 3); a gateway-configured accelerator takes the gateway's")
    p.add_argument("--samples-per-period", type=float, default=8.0, metavar="N",
                   help="sets each mode's decimation from its start-up frequency, as the gateway "
                        "does: give both the same value (default 8, the gateway's default)")
    p.add_argument("--estimator", choices=("riv", "ls"), default="riv",
                   help="the gateway's estimator (sets how long old and new filters run together)")
    p.add_argument("--configure-timeout", type=float, default=60.0, metavar="SECONDS",
                   help="without --mode: how long to wait for the gateway's start-up configuration "
                        "(default 60 s)")
    p.add_argument("--duration", type=float, help="scenario length, s")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--realtime", action="store_true", help="pace the input at fs")
    p.add_argument("--fd", action="store_true", help="CAN FD frames, several samples each")
    p.add_argument("--max-ahead", type=int, metavar="N",
                   help="flow control: stay at most N decimated instants ahead of the gateway's results "
                        "(against run --publish-every M, use N >= M)")
    p.add_argument("--ahead-timeout", type=float, default=1.0, metavar="S",
                   help="with --max-ahead: seconds to wait for the gateway before counting a flow stall and "
                        "going on (default 1; a test that compares the loop with offline results wants more)")
    p.add_argument("--open-timeout", type=float, default=60.0,
                   help="--serve-slcan: seconds to wait for the gateway to open the port")
    p.set_defaults(func=run)


def _airspeed(args, n: int, fs: float):
    """--airspeed at the n samples of --input (m/s), or None."""
    if args.airspeed is None:
        return None
    import numpy as np

    from ..flutter import read_airspeed

    t, v = read_airspeed(args.airspeed)
    times = np.arange(n) / fs
    if n and (t[0] > times[0] or t[-1] < times[-1]):
        raise UsageError(f"--airspeed covers {t[0]:g} .. {t[-1]:g} s, the input 0 .. {times[-1]:g} s")
    return np.interp(times, t, v)


def _signal(args):
    """(signal or None for --from-bus, fs, start-up f0s or None: configured by the gateway,
    airspeed per sample or None)."""
    if args.airspeed is not None and not args.input:
        raise UsageError("--airspeed goes with --input (a scenario sends its own airspeed)")
    if args.scenario:
        sc, sim, f0s = scenarios.simulate(args.scenario, duration=args.duration, seed=args.seed)
        if args.cycles is None:
            args.cycles = sc.cycles
        return sim.signal, sim.fs, args.mode or f0s, sim.extra.get("airspeed_m_s")
    if not args.fs or args.fs <= 0:
        raise UsageError("--input and --from-bus need --fs HZ")
    if not args.mode and args.cycles is not None:
        raise UsageError("--cycles needs --mode: without it the gateway's start-up requests set the filters")
    if args.from_bus:
        return None, args.fs, args.mode, None
    from ..signal_io import read_signal

    signal = read_signal(args.input)
    return signal, args.fs, args.mode, _airspeed(args, len(signal), args.fs)


def run(args) -> int:
    import can

    from firmware_sim.accelerator import Accelerator, AcceleratorNode, signal_blocks

    from ..bus import open_bus

    _checks.positive(args.configure_timeout, "--configure-timeout")
    _checks.positive(args.open_timeout, "--open-timeout")
    _checks.positive(args.fs, "--fs")
    _checks.positive(args.cycles, "--cycles")
    _checks.positive(args.duration, "--duration")
    _checks.at_least(args.max_ahead, "--max-ahead", 0)
    _checks.positive(args.ahead_timeout, "--ahead-timeout")
    for f0 in args.mode or ():
        _checks.positive(f0, "--mode")
        if args.fs is not None and not f0 < args.fs / 2:
            raise UsageError(f"--mode {f0:g} Hz is not below the Nyquist frequency {args.fs / 2:g} Hz")
    if not SPP_MIN <= args.samples_per_period <= SPP_MAX:
        raise UsageError(f"--samples-per-period must be in [{SPP_MIN:g}, {SPP_MAX:g}], "
                         f"got {_checks.plain(args.samples_per_period)}")
    if args.raw_out and args.from_bus:
        raise UsageError("--raw-out: with --from-bus the DAQ's raw samples are on the bus already")
    signal, fs, f0s, airspeed = _signal(args)
    if args.cycles is None:
        args.cycles = 3.0
    accel = Accelerator(fs, f0s, cycles=args.cycles, samples_per_period=args.samples_per_period,
                        estimator=args.estimator)

    def blocks():
        # Served between blocks of the shortest decimation: read once the modes are known
        # (after the gateway's configuration, when it configures them).
        yield from signal_blocks(signal, min(c.decimation for c in accel.channels))

    source = None if signal is None else blocks()

    def node(bus):
        return AcceleratorNode(bus, accel, source, realtime=args.realtime, fd=args.fd,
                               max_ahead=args.max_ahead, ahead_timeout=args.ahead_timeout,
                               configure_timeout=args.configure_timeout,
                               airspeed=airspeed, raw_out=args.raw_out, record=signal)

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
    n = stats.configured_modes
    configured = (f"{n} mode{'' if n == 1 else 's'} configured by the gateway, "
                  if stats.configured_modes else "")
    print(f"accelerator: {configured}{stats.samples} samples, {stats.outputs} filtered outputs, "
          f"{stats.tunes_applied} tunes applied, {stats.tunes_repeated} repeated, {stats.tunes_rejected} rejected, "
          f"{stats.rescans_moved + stats.rescans_kept + stats.rescans_refused} re-acquisition scans "
          f"({stats.rescans_moved} moved, {stats.rescans_kept} kept, {stats.rescans_refused} refused), "
          f"{stats.flow_stalls} flow stalls", file=sys.stderr)
    return 0
