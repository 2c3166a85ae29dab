"""Flutter monitor accuracy on tracked estimates: predicted flutter speed, its interval, warnings.

Per sensor layout (one sensor at 60 % chord; or a leading- and a trailing-edge sensor,
``--param second_sensor_chord``, each tracked on its own with ``track --channel``, the monitor
taking each mode from the better one), wing variant (the default binary wing, V_F = 182.4 m/s,
and the strip-theory one, ``pitch_stiffness_factor=0.5``, V_F = 154.4 m/s, a hump mode) and
seed: ``simulate flutter-steps`` with test points at 0.60, 0.70, 0.78, 0.85, 0.90 and 0.95 V_F
(40 s each, then a ramp to 1.02 V_F); ``track --pair`` (the flap and pitch modes together,
csrc/mgw_pair.c); ``flutter`` (both methods). The same commands a user runs, in a
temporary directory. Reported per method: the prediction made after the last test point at or
below 0.85, 0.90 and 0.95 V_F (error, and whether its 95 % interval covers V_F), the airspeed of
the first warning, and warnings below 0.85 V_F; then how honest the margin's sigma is at the
test points (against the wing model's exact margin there). A second table: the pair's tracking accuracy
(frequency and damping error, 3-sigma coverage) on the standard ``flutter-steps`` run.

    python scripts/flutter_accuracy.py [--seeds 8] [--memory 20] [--dwell 40]
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import os
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from firmware_sim.plants import wing  # noqa: E402
from gateway.cli import main as cli  # noqa: E402
from gateway.flutter import ModeEstimate, margin  # noqa: E402

FRACTIONS = (0.60, 0.70, 0.78, 0.85, 0.90, 0.95)
CUTOFFS = (0.85, 0.90, 0.95)
VARIANTS = (("default", 1 / 6, "5,9.2"), ("strip theory (0.5)", 0.5, "5,9.2"))


def _quiet(argv):
    with contextlib.redirect_stdout(io.StringIO()):
        rc = cli(argv)
    if rc not in (0, 3):
        raise SystemExit(f"{' '.join(argv)}: exit {rc}")


#: Sensor layouts (chord fractions): one sensor at 60 % chord, or a leading- and a trailing-edge
#: sensor, each tracked on its own and the monitor taking each mode from the better one.
LAYOUTS = {"60 % chord": (0.6,), "leading + trailing edge": (0.0, 1.0)}


def one_run(tmp: str, factor: float, pair: str, seed: int, memory: float,
            dwell: float = 40.0, chords=(0.6,)) -> tuple[float, list[dict]]:
    vf = wing.flutter_point(pitch_stiffness_factor=factor)[0]
    points = tuple(round(f * vf, 2) for f in FRACTIONS)
    second = {"second_sensor_chord": chords[1]} if len(chords) > 1 else {}
    sim = wing.flutter_steps(seed=seed, sensor_chord=chords[0], pitch_stiffness_factor=factor,
                             test_points=points, v_end=round(1.02 * vf, 2), duration=dwell * (len(points) + 1),
                             **second)
    sig, truth = os.path.join(tmp, "sig.csv"), os.path.join(tmp, "sig.truth.csv")
    names = ["response", *sim.sensors]
    np.savetxt(sig, np.column_stack([sim.signal, *sim.sensors.values()]), delimiter=",", header=",".join(names),
               comments="")
    channels = [a for name in names for a in ("--channel", name)] if len(names) > 1 else []
    with open(truth, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", "airspeed_m_s"])
        w.writerows(zip(sim.time(), sim.extra["airspeed_m_s"]))
    res, out = os.path.join(tmp, "res.csv"), os.path.join(tmp, "fl.csv")
    _quiet(["track", sig, "--fs", str(sim.fs), "--pair", pair, "--memory", str(memory), *channels, "--out", res])
    _quiet(["flutter", res, "--airspeed", truth, "--out", out])
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:  # the wing model's exact margin at the test point, to judge the margin's sigma
        if r["method"] == "zw":
            i = min(int(round(float(r["time_s"]) * sim.fs)), len(sim.signal) - 1)
            exact = margin(*(ModeEstimate(sim.truth_freq[i, m], sim.truth_damping[i, m]) for m in range(2)))
            r["margin_true"] = exact.value if exact is not None else None
    return vf, rows


def _num(s: str) -> float | None:
    return None if s == "" else float(s)


def summarise(vf: float, rows: list[dict], method: str) -> dict:
    mine = [r for r in rows if r["method"] == method]
    out = {}
    for c in CUTOFFS:
        upto = [r for r in mine if float(r["airspeed_m_s"]) <= c * vf * 1.001]
        last = upto[-1] if upto else None
        speed = None if last is None else _num(last["flutter_speed_m_s"])
        if speed is None:
            out[c] = None
        else:
            lo, hi = _num(last["flutter_speed_lo_m_s"]), _num(last["flutter_speed_hi_m_s"])
            out[c] = (100.0 * (speed - vf) / vf, lo <= vf <= hi)
    warn = [float(r["airspeed_m_s"]) / vf for r in mine if r["level"] == "warning"]
    out["z"] = [(float(r["margin"]) - r["margin_true"]) / float(r["margin_sigma"]) for r in mine
                if r.get("margin_true") is not None and r["margin"] != "" and _num(r["margin_sigma"])]
    out["rel_sigma"] = {round(float(r["airspeed_m_s"]) / vf, 2): float(r["margin_sigma"]) / r["margin_true"]
                        for r in mine if r.get("margin_true") and _num(r["margin_sigma"])}
    out["first_warning"] = warn[0] if warn else None
    out["false_warnings"] = sum(1 for w in warn if w < 0.85 - 1e-9)
    return out


def table(results: dict, seeds: int) -> None:
    print(f"Flutter monitor on tracked estimates (track --pair, flutter), {seeds} seeds")
    print("| sensors | wing (V_F) | method | points up to | predicted: error median (range) | 95 % interval covers | "
          "first warning (V/V_F) | warnings below 0.85 V_F |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for (layout, name, vf), per_method in results.items():
        for method, runs in per_method.items():
            firsts = [r["first_warning"] for r in runs if r["first_warning"] is not None]
            late = sum(1 for r in runs if r["first_warning"] is None or r["first_warning"] >= 1.0)
            false = sum(r["false_warnings"] for r in runs)
            for c in CUTOFFS:
                got = [r[c] for r in runs if r[c] is not None]
                errs = [e for e, _ in got]
                covered = sum(1 for _, ok in got if ok)
                pred = (f"{np.median(errs):+.1f} % ({min(errs):+.1f} .. {max(errs):+.1f})" if errs else "none")
                if len(got) < len(runs):
                    pred += f", {len(runs) - len(got)} without"
                warn = (f"{min(firsts):.2f} .. {max(firsts):.2f}" if firsts else "none") + \
                       (f", {late} not before V_F" if late else "")
                print(f"| {layout} | {name} ({vf:.1f}) | {method} | {c:.2f} V_F | {pred} | {covered}/{len(got)} | "
                      f"{warn if c == CUTOFFS[0] else ''} | {false if c == CUTOFFS[0] else ''} |")


def calibration(results: dict) -> None:
    """How honest the margin's sigma is: (F - F_true) / sigma over every zw test point."""
    print("\n| sensors | wing | test points | (F - F_true) / sigma: mean, rms | beyond 3 |")
    print("| --- | --- | --- | --- | --- |")
    for (layout, name, _), per_method in results.items():
        z = np.array([v for r in per_method["zw"] for v in r["z"]])
        print(f"| {layout} | {name} | {z.size} | {np.mean(z):+.2f}, {np.sqrt(np.mean(z ** 2)):.2f} | "
              f"{int(np.sum(np.abs(z) > 3))} |")
    print("\nThe margin's sigma / the exact margin at each test point, median over the seeds (compare "
          "scripts/flutter_crb.py)")
    print("| sensors | wing | " + " | ".join(f"{f:.2f} V_F" for f in FRACTIONS) + " |")
    print("| --- | --- | " + " | ".join("---" for _ in FRACTIONS) + " |")
    for (layout, name, _), per_method in results.items():
        cells = []
        for f in FRACTIONS:
            v = [r["rel_sigma"][round(f, 2)] for r in per_method["zw"] if round(f, 2) in r["rel_sigma"]]
            cells.append(f"{100 * np.median(v):.0f} %" if v else "")
        print(f"| {layout} | {name} | " + " | ".join(cells) + " |")


def extrapolation_noise(draws: int = 2000, rels=(0.05, 0.10, 0.15), seed: int = 0) -> None:
    """What noise alone does to the prediction: the default wing's exact margins at the test
    points, Gaussian errors of a fraction ``rel`` of each (the sigmas given to the fit the
    same), the monitor's weighted quadratic (gateway.flutter.extrapolate, the C fit)."""
    from gateway.flutter import extrapolate
    vf = wing.flutter_point()[0]
    v = np.array([f * vf for f in FRACTIONS])
    q, qf = 0.5 * wing.AIR_DENSITY_KG_M3 * v ** 2, 0.5 * wing.AIR_DENSITY_KG_M3 * vf ** 2
    exact = []
    for s in wing._tracked(v):
        f, z = np.abs(s) / (2 * np.pi), -s.real / np.abs(s)
        exact.append(margin(ModeEstimate(f[0], z[0]), ModeEstimate(f[1], z[1])).value)
    exact = np.array(exact)
    rng = np.random.default_rng(seed)
    print(f"\nThe fit alone: exact margins of the default wing plus Gaussian errors, {draws} draws")
    print("| error (fraction of F) | points up to | predicted: error median (quartiles) | no root |")
    print("| --- | --- | --- | --- |")
    for rel in rels:
        for c in CUTOFFS:
            n = sum(1 for f in FRACTIONS if f <= c + 1e-9)
            errs, none = [], 0
            for _ in range(draws):
                sig = rel * exact[:n]
                p = extrapolate(q[:n], exact[:n] + sig * rng.standard_normal(n), sig)
                if p is None or not np.isfinite(p.root):
                    none += 1
                else:
                    errs.append(100.0 * (np.sqrt(p.root / qf) - 1.0))
            e = np.array(errs)
            print(f"| {100 * rel:.0f} % | {c:.2f} V_F | {np.median(e):+.1f} % ({np.percentile(e, 25):+.1f} .. "
                  f"{np.percentile(e, 75):+.1f}) | {100.0 * none / draws:.0f} % |")


def tracking(seeds: int, memory: float) -> None:
    """Flap and pitch modes of ``flutter-steps`` (its own test points, 140 .. 178 m/s, then the
    ramp), sensor at 60 % chord, tracked by the pair estimator: errors and coverage over every
    valid estimate after the first memory."""
    from gateway.config import INVALID_MASK
    from gateway.pair import PairConfig, PairTracker

    print(f"\nPair tracking on flutter-steps (140 .. 178 m/s, then into flutter), {seeds} seeds, memory {memory:g} s")
    print("| mode | truth f, damping | freq error: median, RMS | damping error: median, RMS | damping bias | "
          "truth inside 3-sigma: f / damping |")
    print("| --- | --- | --- | --- | --- | --- |")
    acc = {0: [], 1: []}
    for seed in range(1, seeds + 1):
        sim = wing.flutter_steps(seed=seed, sensor_chord=0.6)
        est = PairTracker(PairConfig(sim.fs, 5.0, 9.2, memory_s=memory)).process(sim.signal)
        for m in range(2):
            e = est[m]
            keep = ((e["status"] & INVALID_MASK) == 0) & (e["index"] >= memory * sim.fs)
            idx = e["index"][keep].astype(int)
            acc[m].append((e[keep], sim.truth_freq[idx, m], sim.truth_damping[idx, m]))
    names = sim.meta["mode_names"]
    for m in range(2):
        e = np.concatenate([a[0] for a in acc[m]])
        tf = np.concatenate([a[1] for a in acc[m]])
        tz = np.concatenate([a[2] for a in acc[m]])
        ferr = (e["freq_hz"] - tf) / tf
        zerr = e["damping"] - tz
        cf = np.mean(np.abs(e["freq_hz"] - tf) <= 3 * e["freq_sigma_hz"])
        cz = np.mean(np.abs(zerr) <= 3 * e["damping_sigma"])
        print(f"| {names[m]} | {tf.min():.2f}-{tf.max():.2f} Hz, {100 * tz.min():.1f}-{100 * tz.max():.1f} % | "
              f"{100 * np.median(np.abs(ferr)):.2f} %, {100 * np.sqrt(np.mean(ferr ** 2)):.2f} % | "
              f"{100 * np.median(np.abs(zerr)):.2f} pp, {100 * np.sqrt(np.mean(zerr ** 2)):.2f} pp | "
              f"{100 * zerr.mean():+.2f} pp | {100 * cf:.1f} % / {100 * cz:.1f} % |")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--memory", type=float, default=20.0)
    p.add_argument("--dwell", type=float, default=40.0, help="seconds at each test point")
    args = p.parse_args(argv)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for layout, chords in LAYOUTS.items():
            for name, factor, pair in VARIANTS:
                per = {"zw": [], "damping": []}
                vf = None
                for seed in range(1, args.seeds + 1):
                    vf, rows = one_run(tmp, factor, pair, seed, args.memory, dwell=args.dwell, chords=chords)
                    for method in per:
                        per[method].append(summarise(vf, rows, method))
                results[(layout, name, vf)] = per
    print(f"Test points of {args.dwell:g} s, memory {args.memory:g} s")
    table(results, args.seeds)
    calibration(results)
    extrapolation_noise()
    tracking(args.seeds, args.memory)
    return 0


if __name__ == "__main__":
    sys.exit(main())
