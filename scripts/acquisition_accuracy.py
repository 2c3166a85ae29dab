#!/usr/bin/env python3
"""Accuracy of automatic mode acquisition (``gateway.acquire``) on the simulated structures.

For ``chain`` and ``chain-harmonic`` (the chain with a rotating machine's lines at 24 and 48 Hz)
and each seed, the first ``--seconds`` of the response are acquired with no user frequencies
and compared with the plant's truth: every mode with damping under 5 % must be found (a
reported mode within ``--tolerance`` of its frequency), no other mode reported, and every
harmonic line flagged as a harmonic (within 0.5 %). Then the modes found are tracked over
the same record as ``track --mode auto`` tracks them (gateway.pipeline.ModeFinder: each mode's
cycles chosen to keep the other lines out, gateway/separation.py) and, for comparison, with 3
cycles for every mode (``--cycles 3``): per true mode, the share of valid estimates within 2 %
of the truth in the record's second half, the median damping error there, and the time to the
first valid estimate. ``--scan`` also judges the accelerator's scan (``run --mode auto``: the
emulator's filter bank, firmware_sim/scan_bank.py, and the peaks of gateway/scan.py) on the same
records. Prints one row per run and the summary tables; every number comes from this run.

    python scripts/acquisition_accuracy.py [--seeds 8] [--seconds 120] [--tolerance 0.02]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from firmware_sim.plants import simulate  # noqa: E402
from gateway.acquire import acquire  # noqa: E402
from gateway.config import INVALID_MASK, TrackerConfig  # noqa: E402
from gateway.pipeline import ModeFinder, track  # noqa: E402

SCENARIOS = ("chain", "chain-harmonic")
#: Modes damped less than this must be found.
MAX_DAMPING = 0.05
#: A harmonic is flagged when a "harmonic" line lies this close (relative).
LINE_TOLERANCE = 0.005


def judge(sim, report, tolerance: float) -> dict:
    """Match the report against the simulation's truth."""
    f_true, z_true = sim.truth_freq[0], sim.truth_damping[0]
    wanted = [k for k in range(sim.n_modes) if z_true[k] < MAX_DAMPING]
    lines = list(sim.meta.get("harmonic_hz", ()))
    found, errors_f, errors_z, spurious = {}, [], [], []
    for m in report.modes:
        rel = np.abs(f_true - m.freq_hz) / f_true
        k = int(np.argmin(rel))
        if rel[k] <= tolerance and k not in found:
            found[k] = m
            errors_f.append(m.freq_hz / f_true[k] - 1)
            errors_z.append(m.damping / z_true[k] - 1)
        elif rel[k] > tolerance or k in found:
            spurious.append(m)
    flagged = [any(abs(h.freq_hz / f - 1) <= LINE_TOLERANCE for h in report.harmonics)
               for f in lines]
    false_flags = [h for h in report.harmonics
                   if not any(abs(h.freq_hz / f - 1) <= LINE_TOLERANCE for f in lines)]
    return dict(
        wanted=len(wanted), found=sum(k in found for k in wanted), spurious=len(spurious),
        lines=len(lines), flagged=sum(flagged), false_flags=len(false_flags),
        max_f=max((abs(e) for e in errors_f), default=float("nan")),
        rms_f=float(np.sqrt(np.mean(np.square(errors_f)))) if errors_f else float("nan"),
        rms_z=float(np.sqrt(np.mean(np.square(errors_z)))) if errors_z else float("nan"),
        spurious_hz=[round(m.freq_hz, 3) for m in spurious],
        missed_hz=[round(float(f_true[k]), 3) for k in wanted if k not in found],
        ok=(all(k in found for k in wanted) and not spurious and all(flagged)
            and not false_flags))


def tracked(sim, seconds: float, separate: bool) -> dict:
    """Per true mode k: (share within 2 % in the second half, median damping error there,
    time of the first valid estimate) of the tracker seeded nearest to it."""
    finder = ModeFinder(TrackerConfig(fs=sim.fs, f0=sim.fs / 4), seconds=seconds, separate=separate)
    configs, _ = finder.find(sim.signal)
    half = 0.5 * sim.signal.size / sim.fs
    out = {}
    for config, result in zip(configs, track(sim.signal, configs)):
        e = result.estimates
        k = int(np.argmin(np.abs(sim.truth_freq[0] - config.f0)))
        valid = (e["status"] & INVALID_MASK) == 0
        t = e["index"] / sim.fs
        late = valid & (t > half)
        f_true = sim.truth_freq[e["index"][late].astype(int), k]
        z_true = sim.truth_damping[e["index"][late].astype(int), k]
        within = float(np.mean(np.abs(e["freq_hz"][late] / f_true - 1) < 0.02)) if late.any() else 0.0
        dz = float(np.median(e["damping"][late] - z_true)) if late.any() else float("nan")
        first = float(t[valid][0]) if valid.any() else float("nan")
        out[k] = (within, dz, first, config.cycles)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--seconds", type=float, default=120.0, help="seconds acquired (default 120)")
    p.add_argument("--tolerance", type=float, default=0.02, help="frequency match (default 2 %%)")
    p.add_argument("--no-tracking", action="store_true", help="the acquisition alone")
    p.add_argument("--scan", action="store_true", help="also the accelerator's scan (run --mode auto)")
    args = p.parse_args(argv)

    rows = []
    for name in SCENARIOS:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            sim = simulate(name, seed=seed, duration=max(args.seconds, 1.0))
            t0 = time.perf_counter()
            report = acquire(sim.signal, sim.fs, seconds=args.seconds)
            elapsed = time.perf_counter() - t0
            r = judge(sim, report, args.tolerance)
            r.update(name=name, seed=seed, seconds=elapsed, truth=sim.truth_freq[0], damping=sim.truth_damping[0])
            if args.scan:
                from firmware_sim.scan_bank import scan
                from gateway.scan import ScanRequest, modes_from_scan

                request = ScanRequest.checked(sim.fs, args.seconds, None)
                t1 = time.perf_counter()
                scanned = modes_from_scan(request, sim.fs, *scan(sim.signal[:int(round(args.seconds * sim.fs))],
                                                                 sim.fs, request.frequencies))
                rs = judge(sim, scanned, args.tolerance)
                rs.update(name=name + " (scan)", seed=seed, seconds=time.perf_counter() - t1)
                rows.append(rs)
                print(f"{name + ' (scan)':15s} seed {seed:3d}: modes {rs['found']}/{rs['wanted']}, spurious "
                      f"{rs['spurious']}, harmonics flagged {rs['flagged']}/{rs['lines']} (false "
                      f"{rs['false_flags']}), freq error max {100 * rs['max_f']:.2f} %  {'ok' if rs['ok'] else 'FAIL'}")
            if report.modes and not args.no_tracking:
                r["separate"] = tracked(sim, args.seconds, True)
                r["three"] = tracked(sim, args.seconds, False)
            rows.append(r)
            print(f"{name:15s} seed {seed:3d}: modes {r['found']}/{r['wanted']}, spurious "
                  f"{r['spurious']}{' ' + str(r['spurious_hz']) if r['spurious'] else ''}"
                  f"{', missed ' + str(r['missed_hz']) if r['missed_hz'] else ''}, harmonics "
                  f"flagged {r['flagged']}/{r['lines']} (false {r['false_flags']}), freq error "
                  f"max {100 * r['max_f']:.2f} %, damping error rms {100 * r['rms_z']:.0f} %, "
                  f"{elapsed * 1000:.0f} ms  {'ok' if r['ok'] else 'FAIL'}")

    print()
    print(f"Acquisition, first {args.seconds:g} s, {args.seeds} seeds, frequency match within "
          f"{100 * args.tolerance:g} %:")
    print()
    print("| scenario | runs all right | modes found (damping < 5 %) | spurious modes | "
          "harmonics flagged | false harmonic flags | freq error RMS / max | damping error RMS "
          "(relative) | time per acquisition (median / max) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in [n + s for n in SCENARIOS for s in ("", " (scan)")]:
        rs = [r for r in rows if r["name"] == name]
        if not rs:
            continue
        lines = sum(r["lines"] for r in rs)
        ef = [r["rms_f"] for r in rs if np.isfinite(r["rms_f"])]
        ez = [r["rms_z"] for r in rs if np.isfinite(r["rms_z"])]
        t = [r["seconds"] for r in rs]
        print(f"| {name} | {sum(r['ok'] for r in rs)} / {len(rs)} | "
              f"{sum(r['found'] for r in rs)} / {sum(r['wanted'] for r in rs)} | "
              f"{sum(r['spurious'] for r in rs)} | "
              f"{(str(sum(r['flagged'] for r in rs)) + ' / ' + str(lines)) if lines else '-'} | "
              f"{sum(r['false_flags'] for r in rs)} | "
              f"{100 * np.sqrt(np.mean(np.square(ef))):.2f} % / "
              f"{100 * max(r['max_f'] for r in rs if np.isfinite(r['max_f'])):.2f} % | "
              f"{(format(100 * np.sqrt(np.mean(np.square(ez))), '.0f') + ' %') if ez else '-'} | "
              f"{1000 * np.median(t):.0f} / {1000 * max(t):.0f} ms |")
    if not args.no_tracking:
        print()
        print("Tracking the modes found, record's second half (per true mode: valid estimates within "
              "2 %, median over seeds and worst; median damping error over seeds; first valid "
              "estimate, median; cycles, median):")
        print()
        print("| scenario | mode (truth) | cycles | within 2 %, chosen cycles | within 2 %, 3 cycles | "
              "damping error, chosen | damping error, 3 cycles | first valid estimate |")
        print("|---|---|---|---|---|---|---|---|")
        for name in SCENARIOS:
            rs = [r for r in rows if r["name"] == name and "separate" in r]
            if not rs:
                continue
            for k in sorted(rs[0]["separate"]):
                sep = np.array([r["separate"][k] for r in rs if k in r["separate"]])
                three = np.array([r["three"][k] for r in rs if k in r["three"]])
                print(f"| {name} | {rs[0]['truth'][k]:.2f} Hz, {100 * rs[0]['damping'][k]:.1f} % | "
                      f"{np.median(sep[:, 3]):.1f} | {100 * np.median(sep[:, 0]):.0f} % (worst "
                      f"{100 * sep[:, 0].min():.0f} %) | {100 * np.median(three[:, 0]):.0f} % (worst "
                      f"{100 * three[:, 0].min():.0f} %) | {100 * np.nanmedian(sep[:, 1]):+.2f} pp | "
                      f"{100 * np.nanmedian(three[:, 1]):+.2f} pp | {np.nanmedian(sep[:, 2]):.1f} s |")
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
