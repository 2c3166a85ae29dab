"""``modal-gateway demo``: the whole HIL loop on a simulated structure, in one process.

Plant -> FPGA accelerator emulator (numpy/PyWavelets) -> CAN bus -> gateway node (C kernel)
-> results CSV, ModalResult frames and a plot. The accelerator runs in a thread and paces
itself on the gateway's results (one result per decimated instant), so nothing queues up
and every retune applies at the instant the kernel asked for it.

On a flight-test scenario (the default, ``flutter-steps``: constant-airspeed test points, then
into flutter) the demo then runs the flutter monitor as a flight-test engineer would: the
flap and pitch modes from the raw response (the pair estimator, csrc/mgw_pair.c), a test point
at the end of each dwell, and after each one the predicted flutter speed of both methods
against the truth, the level, and a plot of frequency, damping and the margin against airspeed.
"""

from __future__ import annotations

import os
import sys
import time


from firmware_sim import scenarios
from firmware_sim.hil_loop import run_loop

from .. import output
from ..config import INVALID_MASK, TrackerConfig, why_no_valid_estimate
from ..errors import NO_VALID_ESTIMATE, UsageError
from ..sinks import CsvSink
from ..status_line import LiveStatus
from . import _checks


def register(sub) -> None:
    p = sub.add_parser("demo", help="the full HIL loop on a simulated structure (no hardware)",
                       description=__doc__)
    p.add_argument("--scenario", default="flutter-steps", choices=sorted(scenarios.SCENARIOS),
                   help="simulated structure (default flutter-steps)")
    p.add_argument("--bus", default=None, metavar="SPEC",
                   help="bus for both nodes (default virtual:<private name>); e.g. socketcan:vcan0")
    p.add_argument("--out", default="out/demo", metavar="DIR", help="results.csv and plot.png go here")
    p.add_argument("--duration", type=float, default=None, help="seconds of simulated signal")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=run)


def _out_dir(spec: str) -> tuple[str, bool]:
    """The demo's output directory, checked (and made) before any work: (path, made here)."""
    if spec == "":
        raise UsageError("--out is empty: give a directory")
    if os.path.exists(spec) and not os.path.isdir(spec):
        raise UsageError(f"--out {spec} exists and is not a directory")
    if os.path.isdir(spec):
        return spec, False
    try:
        os.makedirs(spec)
    except OSError as exc:
        raise UsageError(f"--out {spec}: cannot make the directory ({exc.strerror or exc})") from None
    return spec, True


def run(args) -> int:
    from ..plot import plot_target, render_plot
    from ..truth import Truth

    _checks.positive(args.duration, "--duration")
    sc, sim, f0s = scenarios.simulate(args.scenario, duration=args.duration, seed=args.seed)
    configs = [TrackerConfig(fs=sim.fs, f0=f0, memory=sc.memory, cycles=sc.cycles) for f0 in f0s]
    out_dir, made = _out_dir(args.out)
    try:
        results = output.resolve(os.path.join(out_dir, "results.csv"), "--out")
        plot = plot_target(os.path.join(out_dir, "plot.png"), "--out")
        flight_test = "airspeed_m_s" in sim.extra and "test_points_m_s" in sim.meta
        if flight_test:
            monitor_csv = output.resolve(os.path.join(out_dir, "flutter.csv"), "--out")
            monitor_plot = plot_target(os.path.join(out_dir, "flutter.png"), "--out")
        spec = args.bus or f"virtual:modal-demo-{os.getpid()}"
        print(f"demo: {sc.about}; {len(sim.signal)} samples at {sim.fs:g} Hz; modes "
              + ", ".join(f"{f:.3f} Hz" for f in f0s) + f"; bus {spec}")
        started = time.monotonic()
        live = LiveStatus(sys.stderr)
        pair = flutter = None
        if flight_test:  # the flap and pitch modes from the raw samples too, monitored live
            from ..flutter import FlutterSettings
            from ..pair import PairConfig

            pair = PairConfig(sim.fs, float(sim.truth_freq[0, 0]), float(sim.truth_freq[0, 1]), memory_s=sc.memory)
            flutter = FlutterSettings((len(configs), len(configs) + 1), dwell_s=0.5 * float(sim.meta["dwell_s"]))
        with CsvSink(results) as sink:
            node, accel_node = run_loop(spec, sim.signal, sim.fs, configs, sink=sink,
                                        progress=live if live.tty else None, airspeed=sim.extra.get("airspeed_m_s"),
                                        pair=pair, flutter=flutter)
            live.close()
            rows = node.rows()
            truth = Truth(sim.time(), sim.truth_freq, sim.truth_damping)
            render_plot(rows[rows["mode"] < len(configs)], plot, truth=truth, modes_f0=f0s,
                        title=f"HIL demo: {sc.about}, memory {sc.memory:g} s, {sc.cycles:g} cycles").commit()
    except BaseException:
        if made and not os.listdir(out_dir):
            os.rmdir(out_dir)  # nothing was written: leave no empty directory behind
        raise
    elapsed = time.monotonic() - started
    stats = node.stats
    e2e = ", ".join(f"{k} {v}" for k, v in stats.e2e.items())
    print(f"frames received by the gateway: {stats.frames}; E2E: {e2e}")
    print(f"accelerator: {accel_node.stats.outputs} filtered outputs, {accel_node.stats.tunes_applied} tunes "
          f"applied; gateway: {stats.estimates} estimates, {stats.tune_requests} tune requests, "
          f"{stats.retunes} retunes, {stats.tune_retries} retries; {elapsed:.1f} s")
    n = len(sim.signal) - 1
    all_valid = True
    tracked = list(enumerate(sc.modes))
    if flight_test:  # the pair estimator's modes after the accelerator's: flap (0) and pitch (1)
        tracked += [(len(configs), 0), (len(configs) + 1, 1)]
    for mode, k in tracked:
        r = rows[rows["mode"] == mode]
        ok = (r["status"] & INVALID_MASK) == 0
        truth_text = (f"(truth {sim.truth_freq[n, k]:.4f} Hz, damping {100 * sim.truth_damping[n, k]:.3f} %)")
        if not ok.any():
            all_valid = False
            print(f"mode {mode}: no valid estimate ({why_no_valid_estimate(r['status'])}) {truth_text}")
            continue
        last = r[ok][-1]
        print(f"mode {mode}: f = {last['freq_hz']:.4f} Hz +- {3 * last['freq_sigma_hz']:.4f}  "
              f"(truth {sim.truth_freq[n, k]:.4f}),  damping = {100 * last['damping']:.3f} % "
              f"+- {300 * last['damping_sigma']:.3f}  (truth {100 * sim.truth_damping[n, k]:.3f} %)")
    print(f"wrote {results} ({len(rows)} rows) and {plot}")
    if flight_test:
        _flutter_monitor(sim, node, monitor_csv, monitor_plot)
    return 0 if all_valid else NO_VALID_ESTIMATE


def _flutter_monitor(sim, node, csv_target, plot_target_) -> None:
    """The gateway node's live flutter monitor over the run: its pair estimator's flap and
    pitch modes (from the raw samples on the bus), the test points, both methods' predictions
    after each point against the truth, the first warning, the plot."""
    from ..flutter import DEFAULT_DENSITY, margin_text, prediction_text, ring_points, write_updates
    from ..plot import render_flutter_plot

    points, updates = ring_points(node.gw.flutter), node.flutter_updates
    a, b = (int(m) for m in node.gw.cfg.flutter_pair)
    vf = float(sim.meta["flutter_speed_m_s"])
    print(f"flutter monitor (live, in the gateway node): flap and pitch modes {a} and {b} from the raw samples "
          f"on the bus (the pair estimator), {len(points)} test points; true flutter speed {vf:.1f} m/s")
    if len(points) < 3:
        print("flutter monitor: fewer than 3 test points, no prediction")
        return
    for p in points:
        line = f"  {p.airspeed_m_s:6.1f} m/s ({p.airspeed_m_s / vf:.2f} V_F):"
        for u in (u for u in updates if u.time_s == p.time_s):
            line += f"  {u.method} {prediction_text(u, vf)} [{u.level}: {margin_text(u)}]"
        print(line)
    for method in ("zw", "damping"):
        first = next((u for u in updates if u.method == method and u.level == "warning"), None)
        print(f"  first {method} warning: " + (f"at {first.airspeed_m_s:.1f} m/s ({first.airspeed_m_s / vf:.2f} V_F)"
                                                if first else "none"))
    staged_plot = render_flutter_plot(points, updates, plot_target_, DEFAULT_DENSITY,
                                      title=f"demo flutter monitor (live): flap and pitch from the raw samples, "
                                            f"true V_F {vf:.1f} m/s")
    write_updates(csv_target, updates, staged_plot)
    print(f"wrote {csv_target} and {plot_target_}")
