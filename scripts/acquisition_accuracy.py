#!/usr/bin/env python3
"""Accuracy of automatic mode acquisition (``gateway.acquire``) on the simulated structures.

For ``chain`` and ``chain-harmonic`` (the chain with a rotating machine's lines at 24 and 48 Hz)
and each seed, the first ``--seconds`` of the response are acquired with no user frequencies
and compared with the plant's truth: every mode with damping under 5 % must be found (a
reported mode within ``--tolerance`` of its frequency), no other mode reported, and every
harmonic line flagged as a harmonic (within 0.5 %). Prints one row per run and a summary
table; every number comes from this run.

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


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--seconds", type=float, default=120.0, help="seconds acquired (default 120)")
    p.add_argument("--tolerance", type=float, default=0.02, help="frequency match (default 2 %%)")
    args = p.parse_args(argv)

    rows = []
    for name in SCENARIOS:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            sim = simulate(name, seed=seed, duration=max(args.seconds, 1.0))
            t0 = time.perf_counter()
            report = acquire(sim.signal, sim.fs, seconds=args.seconds)
            elapsed = time.perf_counter() - t0
            r = judge(sim, report, args.tolerance)
            r.update(name=name, seed=seed, seconds=elapsed)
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
    for name in SCENARIOS:
        rs = [r for r in rows if r["name"] == name]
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
              f"{100 * np.sqrt(np.mean(np.square(ez))):.0f} % | "
              f"{1000 * np.median(t):.0f} / {1000 * max(t):.0f} ms |")
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
