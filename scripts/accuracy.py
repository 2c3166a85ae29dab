#!/usr/bin/env python3
"""Accuracy of the tracker on the simulated structures, as the README's tables report it.

Rerun with ``make accuracy`` (or ``python scripts/accuracy.py``); every number printed comes
from this run. Estimates are compared with the truth at the same instant (the time of the
newest input sample the estimate used), so the filter's delay and the estimator's lag count
as error. Warm-up and held estimates are excluded (status bits), as a user would.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from firmware_sim.plants import simulate  # noqa: E402
from gateway.config import INVALID_MASK, TrackerConfig  # noqa: E402
from gateway.crb import mode_crb  # noqa: E402
from gateway.pipeline import track  # noqa: E402
from gateway.results import rows_from_estimates  # noqa: E402


def run(sim, f0s, **kw):
    cfgs = [TrackerConfig(fs=sim.fs, f0=f0, **kw) for f0 in f0s]
    return [rows_from_estimates(r.estimates, k, sim.fs) for k, r in enumerate(track(sim.signal, cfgs))]


def truth_at(sim, rows, mode):
    idx = np.round(rows["time_s"] * sim.fs).astype(int)
    return sim.truth_freq[idx, mode], sim.truth_damping[idx, mode]


def valid(rows):
    return (rows["status"] & INVALID_MASK) == 0


def stationary(seeds: int, duration: float, memory: float) -> list[dict]:
    """1-DOF, 10 Hz, 2 %, 5 % sensor noise: pooled over seeds, after two memories."""
    out = []
    n_eff = 2 * memory * 1000.0
    crb_f, crb_z = mode_crb(10.0, 0.02, 1000.0, n_eff)
    for est in ("riv", "ls"):
        ferr, zest, fin, zin, zerr = [], [], [], [], []
        for seed in range(seeds):
            sim = simulate("rig", duration=duration, seed=seed)
            rows = run(sim, [10.0], memory=memory, estimator=est)[0]
            rows = rows[valid(rows) & (rows["time_s"] > 2 * memory)]
            f_t, z_t = truth_at(sim, rows, 0)
            ferr.append(rows["freq_hz"] - f_t)
            zerr.append(rows["damping"] - z_t)
            zest.append(rows["damping"])
            fin.append(np.abs(rows["freq_hz"] - f_t) <= 3 * rows["freq_sigma_hz"])
            zin.append(np.abs(rows["damping"] - z_t) <= 3 * rows["damping_sigma"])
        ferr, zest, zerr = map(np.concatenate, (ferr, zest, zerr))
        out.append(dict(
            estimator=est,
            freq_rms_pct=100 * np.sqrt(np.mean(ferr**2)) / 10.0,
            freq_spread_over_crb=np.std(ferr) / crb_f,
            damping_median=np.median(zest),
            damping_bias_pct=100 * (np.median(zest) - 0.02) / 0.02,
            damping_rms_pp=100 * np.sqrt(np.mean(zerr**2)),
            damping_spread_over_crb=np.std(zerr) / crb_z,
            freq_coverage=np.mean(np.concatenate(fin)),
            damping_coverage=np.mean(np.concatenate(zin)),
        ))
    return out


def ramp(memory: float, cycles: float, seeds: int, plot_dir: str | None) -> list[dict]:
    """Stiffness ramp 10 -> 15 Hz over 20..80 s: adaptive filter against a fixed one.

    Lock: the wavelet centre stays within the filter's bandwidth (one standard deviation of
    its Gaussian response, fw / cycles) of the true frequency at every estimate; separately,
    whether every valid estimate stays within 10 % of the truth. RMS after the ramp: from its
    end (80 s), and once the estimator has settled (80 s + two memories).
    """
    out = []
    for adapt in (True, False):
        lock, within, worst, rms_end, rms_settled, finals, retunes = [], [], [], [], [], [], []
        cover_f, cover_z = [], []  # truth inside 3 sigma, every valid estimate during the ramp
        for seed in range(seeds):
            sim = simulate("rig-ramp", seed=seed)
            rows = run(sim, [10.0], memory=memory, cycles=cycles, adapt=adapt)[0]
            ok = valid(rows)
            t = rows["time_s"]
            f_t, _ = truth_at(sim, rows, 0)
            rel = np.abs(rows["freq_hz"] - f_t) / f_t
            centred = np.abs(rows["wavelet_freq_hz"] - f_t) <= rows["wavelet_freq_hz"] / cycles
            settled = t > 2 * memory
            lock.append(bool(np.all(centred[settled])))
            within.append(bool(np.all(rel[ok & settled] < 0.10)))
            during = ok & (t >= 20) & (t <= 80)
            worst.append(np.max(rel[during]))
            _, z_t = truth_at(sim, rows, 0)
            cover_f.append(np.abs(rows["freq_hz"] - f_t)[during] <= 3 * rows["freq_sigma_hz"][during])
            cover_z.append(np.abs(rows["damping"] - z_t)[during] <= 3 * rows["damping_sigma"][during])
            rms_end.append(np.sqrt(np.mean(rel[ok & (t > 80)] ** 2)))
            rms_settled.append(np.sqrt(np.mean(rel[ok & (t > 80 + 2 * memory)] ** 2)))
            finals.append(rows["freq_hz"][-1])
            retunes.append(int(np.sum((rows["status"] & 0x20) != 0)))
            if plot_dir and seed == 0:
                from gateway.plot import plot_results
                from gateway.truth import Truth

                truth = Truth(sim.time(), sim.truth_freq, sim.truth_damping)
                name = "ramp-adaptive" if adapt else "ramp-fixed"
                plot_results(rows, os.path.join(plot_dir, f"{name}.png"), truth=truth, modes_f0=[10.0],
                             title=f"rig 10 -> 15 Hz ramp, {'adaptive' if adapt else 'fixed'} filter, "
                                   f"memory {memory:g} s")
        out.append(dict(
            adapt=adapt,
            lock_kept=f"{sum(lock)}/{seeds}",
            within=f"{sum(within)}/{seeds}",
            max_err_during_pct=100 * max(worst),
            rms_end_pct=100 * float(np.sqrt(np.mean(np.square(rms_end)))),
            rms_settled_pct=100 * float(np.sqrt(np.mean(np.square(rms_settled)))),
            final_freq=float(np.mean(finals)),
            retunes=float(np.mean(retunes)),
            cover_f_during=float(np.mean(np.concatenate(cover_f))),
            cover_z_during=float(np.mean(np.concatenate(cover_z))),
        ))
    return out


def flutter(memory: float, cycles: float, seeds: int, plot_dir: str | None) -> list[dict]:
    """Binary wing, airspeed 170 -> 185 m/s over 300 s: the flutter (pitch) mode.

    ``cycles`` 4 rather than 3: the heavily damped flap mode 45 % below would otherwise leak
    into the pitch mode's filter.
    """
    out = []
    for seed in range(seeds):
        sim = simulate("flutter", seed=seed)
        k = int(sim.meta["flutter_mode"])
        v_flutter = float(sim.meta["flutter_speed_m_s"])
        f0 = float(sim.truth_freq[0, k])
        rows = run(sim, [f0], memory=memory, cycles=cycles)[0]
        ok = valid(rows) & (rows["time_s"] > memory)
        f_t, z_t = truth_at(sim, rows, k)
        idx = np.round(rows["time_s"] * sim.fs).astype(int)
        v = sim.extra["airspeed_m_s"][idx]
        z = rows["damping"]
        # Airspeed where the tracked damping last crosses zero going down (interpolated).
        zs, vs = z[ok], v[ok]
        down = np.flatnonzero((zs[:-1] > 0) & (zs[1:] <= 0))
        if down.size:
            i = down[-1]
            v_cross = vs[i] + (vs[i + 1] - vs[i]) * zs[i] / (zs[i] - zs[i + 1])
        else:
            v_cross = np.nan
        out.append(dict(
            seed=seed,
            freq_rms_pct=100 * np.sqrt(np.mean(((rows["freq_hz"] - f_t) / f_t)[ok] ** 2)),
            freq_max_pct=100 * np.max(np.abs((rows["freq_hz"] - f_t) / f_t)[ok]),
            damping_rms_pp=100 * np.sqrt(np.mean((z - z_t)[ok] ** 2)),
            damping_rms_near_pp=100 * np.sqrt(np.mean((z - z_t)[ok & (v >= 175.0)] ** 2)),
            damping_coverage=np.mean((np.abs(z - z_t) <= 3 * rows["damping_sigma"])[ok]),
            freq_coverage=np.mean((np.abs(rows["freq_hz"] - f_t) <= 3 * rows["freq_sigma_hz"])[ok]),
            v_flutter=v_flutter,
            v_cross=v_cross,
        ))
        if plot_dir and seed == 0:
            from gateway.plot import plot_results
            from gateway.truth import Truth

            truth = Truth(sim.time(), sim.truth_freq, sim.truth_damping)
            plot_results(rows, os.path.join(plot_dir, "flutter.png"), truth=truth, modes_f0=[f0],
                         title=f"binary wing 170 -> 185 m/s, flutter at {v_flutter:.1f} m/s, "
                               f"memory {memory:g} s, {cycles:g} cycles")
    return out


def _plot_jumps(sim, rows, memory: float, plot_dir: str, seconds: float = 12.0) -> None:
    """The first seconds of seed 0, with the re-acquisition's scan and without it (``--no-rescan``,
    what the gateway node does), as two figures."""
    from gateway.plot import plot_results
    from gateway.truth import Truth

    n = int(seconds * sim.fs)
    truth = Truth(sim.time()[:n], sim.truth_freq[:n], sim.truth_damping[:n])
    without = run(sim, [26.0], memory=memory, rescan=False)[0]
    for name, r, how in (("jumps", rows, "re-acquired by a scan of the raw input"),
                         ("jumps-no-rescan", without, "--no-rescan: re-acquired at the guide's frequency")):
        plot_results(r[r["time_s"] < seconds], os.path.join(plot_dir, f"{name}.png"), truth=truth, modes_f0=[26.0],
                     title=f"rig-jumps, seed 0, memory {memory:g} s: {how}")


def jumps(seeds: int, memory: float = 0.25, plot_dir: str | None = None) -> list[dict]:
    """``rig-jumps`` (5 kHz, a 30-60 % jump every 1-2 s within 20..50 Hz), memory 0.25 s, the
    default minimum retune interval (half a memory) and 1 s. Per dwell after a jump:

    - re-centred: from some instant on, the filter centre stays within 5 % of the mode to the
      next jump (a 3-cycle filter attenuates a mode 5 % off by under 1 %); that instant, from
      the jump, in memories, is the re-centring time;
    - the median error of the valid estimates from two memories after the jump on, and the
      share of them within 2 %;
    - re-locked in the strict sense: from some instant on, every valid estimate is within 1 %
      (at this memory the frequency's Cramer-Rao bound alone is 1.1-1.8 %).

    Also the retunes of a stationary 26 Hz rig over 400 s with the same settings, per seed."""
    out = []
    for min_retune in (None, 1.0):
        locked, recentred, errs, share, n_dwells = 0, [], [], [], 0
        for seed in range(seeds):
            sim = simulate("rig-jumps", seed=seed, schedule_seed=seed)
            rows = run(sim, [26.0], memory=memory, min_retune=min_retune)[0]
            if plot_dir and seed == 0 and min_retune is None:
                _plot_jumps(sim, rows, memory, plot_dir)
            ok = valid(rows)
            t = rows["time_s"]
            f_t, _ = truth_at(sim, rows, 0)
            rel = np.abs(rows["freq_hz"] - f_t) / f_t
            off = np.abs(rows["wavelet_freq_hz"] - f_t) / f_t
            edges = list(sim.meta["jump_times_s"]) + [t[-1] + 1e-9]
            for a, b in zip(edges[:-1], edges[1:]):
                n_dwells += 1
                dwell = np.flatnonzero((t >= a) & (t < b))
                bad = np.flatnonzero(off[dwell] > 0.05)
                start = 0 if not bad.size else bad[-1] + 1
                recentred.append((t[dwell[start]] - a) / memory if start < dwell.size else np.inf)
                late = dwell[ok[dwell] & (t[dwell] >= a + 2 * memory)]
                if late.size:
                    errs.append(np.median(rel[late]))
                    share.append(np.mean(rel[late] <= 0.02))
                sel = dwell[ok[dwell]]
                bad = np.flatnonzero(rel[sel] > 0.01)
                if sel.size and (not bad.size or bad[-1] + 1 < sel.size):
                    locked += 1
        recentred = np.array(recentred)
        done = recentred[np.isfinite(recentred)]
        still = []
        for seed in range(1, seeds + 1):
            sim = simulate("rig", fs=5000.0, duration=400.0, seed=seed, f0=26.0)
            rows = run(sim, [26.0], memory=memory, min_retune=min_retune)[0]
            still.append(int(np.sum((rows["status"] & 0x20) != 0)))
        out.append(dict(min_retune=min_retune, dwells=n_dwells, locked=locked,
                        recentred=int(done.size),
                        recentre_median=float(np.median(done)) if done.size else float("nan"),
                        recentre_p90=float(np.percentile(recentred, 90, method="higher")),
                        within_2=int(np.sum(recentred <= 2.0)),
                        err_median=100 * float(np.median(errs)), err_p90=100 * float(np.percentile(errs, 90)),
                        share_2pct=100 * float(np.mean(share)),
                        stationary_retunes=still))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--duration", type=float, default=400.0, help="stationary record length, s")
    p.add_argument("--memory", type=float, default=60.0, help="memory for the stationary case, s")
    p.add_argument("--ramp-memory", type=float, default=6.0)
    p.add_argument("--ramp-cycles", type=float, default=3.0)
    p.add_argument("--flutter-memory", type=float, default=20.0)
    p.add_argument("--flutter-cycles", type=float, default=4.0)
    p.add_argument("--plots", default="docs/img", help="where to write the figures ('' for none)")
    args = p.parse_args(argv)
    plot_dir = args.plots or None
    if plot_dir:
        os.makedirs(plot_dir, exist_ok=True)

    print(f"## 1-DOF stationary (10 Hz, 2 %, 5 % sensor noise): {args.seeds} seeds x {args.duration:g} s, "
          f"memory {args.memory:g} s\n")
    print("| estimator | freq RMS error | freq spread / CRB | damping median (bias) | damping RMS error "
          "| damping spread / CRB | truth inside 3-sigma: freq | damping |")
    print("|---|---|---|---|---|---|---|---|")
    for r in stationary(args.seeds, args.duration, args.memory):
        print(f"| {r['estimator']} | {r['freq_rms_pct']:.3f} % | {r['freq_spread_over_crb']:.2f} | "
              f"{100 * r['damping_median']:.3f} % ({r['damping_bias_pct']:+.1f} %) | {r['damping_rms_pp']:.3f} pp | "
              f"{r['damping_spread_over_crb']:.2f} | {100 * r['freq_coverage']:.1f} % | {100 * r['damping_coverage']:.1f} % |")

    print(f"\n## 1-DOF stiffness ramp 10 -> 15 Hz (20..80 s), memory {args.ramp_memory:g} s, "
          f"{args.ramp_cycles:g} cycles, {args.seeds} seeds\n")
    print("| filter | lock kept (filter centred on the mode) | every estimate within 10 % "
          "| max freq error during ramp | freq RMS after ramp "
          "| ... once settled (80 s + 2 memories) | mean final estimate (truth 15 Hz) | retunes "
          "| truth inside 3-sigma during the ramp: freq / damping |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in ramp(args.ramp_memory, args.ramp_cycles, args.seeds, plot_dir):
        print(f"| {'adaptive' if r['adapt'] else 'fixed (--no-adapt)'} | {r['lock_kept']} | {r['within']} | "
              f"{r['max_err_during_pct']:.2f} % | {r['rms_end_pct']:.2f} % | {r['rms_settled_pct']:.2f} % | "
              f"{r['final_freq']:.3f} Hz | {r['retunes']:.1f} | "
              f"{100 * r['cover_f_during']:.1f} % / {100 * r['cover_z_during']:.1f} % |")

    print(f"\n## rig-jumps (5 kHz, a 30-60 % jump every 1-2 s), memory 0.25 s, {args.seeds} seeds\n")
    print("| --min-retune | filter re-centred (within 5 % to the next jump) | re-centring time, median / 90 % "
          "(memories) | re-centred within 2 memories | dwell's median error after 2 memories, median / 90 % "
          "| estimates within 2 % | every estimate within 1 % from some instant | retunes of a stationary "
          "rig in 400 s, per seed |")
    print("|---|---|---|---|---|---|---|---|")
    for r in jumps(args.seeds, plot_dir=plot_dir):
        name = "default (half a memory)" if r["min_retune"] is None else f"{r['min_retune']:g} s"
        p90 = f"{r['recentre_p90']:.1f}" if np.isfinite(r["recentre_p90"]) else "never"
        print(f"| {name} | {r['recentred']}/{r['dwells']} | {r['recentre_median']:.1f} / {p90} "
              f"| {r['within_2']}/{r['dwells']} | {r['err_median']:.2f} / {r['err_p90']:.2f} % "
              f"| {r['share_2pct']:.0f} % | {r['locked']}/{r['dwells']} "
              f"| {' '.join(str(n) for n in r['stationary_retunes'])} |")
    lo, hi = (mode_crb(f, 0.02, 5000.0, 2 * 0.25 * 5000.0)[0] / f for f in (50.0, 20.0))
    print(f"\nThe frequency's Cramer-Rao bound at this memory: {100 * lo:.1f} % (50 Hz) to {100 * hi:.1f} % (20 Hz).")

    print(f"\n## Binary wing through flutter (170 -> 185 m/s in 300 s), flutter mode, memory "
          f"{args.flutter_memory:g} s, {args.flutter_cycles:g} cycles\n")
    print("| seed | freq RMS error | freq max error | damping RMS error | ... from 175 m/s on "
          "| truth inside 3-sigma: freq / damping | damping = 0 at | true flutter speed |")
    print("|---|---|---|---|---|---|---|---|")
    for r in flutter(args.flutter_memory, args.flutter_cycles, max(1, args.seeds // 2), plot_dir):
        print(f"| {r['seed']} | {r['freq_rms_pct']:.2f} % | {r['freq_max_pct']:.2f} % | {r['damping_rms_pp']:.3f} pp | "
              f"{r['damping_rms_near_pp']:.3f} pp | "
              f"{100 * r['freq_coverage']:.1f} % / {100 * r['damping_coverage']:.1f} % | {r['v_cross']:.1f} m/s | "
              f"{r['v_flutter']:.1f} m/s |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
