"""How well could any estimator do? Cramer-Rao bounds of the flutter margin at each test point,
and what they leave of the flutter-speed prediction.

For each test point of ``flutter_accuracy.py`` (0.60 .. 0.95 V_F) the wing model at that
airspeed, sampled as the simulator samples it (ZOH gust, fs = 200 Hz), seen by one or two
sensors with the simulator's white noise, is a zero-mean Gaussian process whose spectral matrix
S(w) = sigma_w^2 h h^H + diag(sigma_v^2) has the parameters: both modes' frequency and damping,
each sensor's transfer-function numerator (four coefficients: the modes' residues there) and
each sensor's noise level. Its Whittle information for N samples,
I_ij = N / (4 pi) int tr(S^-1 dS/dp_i S^-1 dS/dp_j) dw, inverted, bounds the covariance of any
unbiased estimate of the modal parameters from one dwell; pushed through the margin's gradient,
it bounds the margin's sigma (gateway.crb.pair_crb; tests/test_crb.py checks it against the
scalar Whittle information with one sensor). Then the monitor's quadratic
extrapolation (gateway.flutter.extrapolate) of the exact margins plus Gaussian errors of exactly
those sigmas: the prediction error an efficient estimator would leave with these dwells.

    python scripts/flutter_crb.py [--dwell 40] [--draws 2000]
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
import scipy.signal

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from firmware_sim.plants import _lti, wing  # noqa: E402
from gateway.crb import pair_crb  # noqa: E402
from gateway.flutter import ModeEstimate, extrapolate, margin  # noqa: E402

FRACTIONS = (0.60, 0.70, 0.78, 0.85, 0.90, 0.95)
CUTOFFS = (0.85, 0.90, 0.95)
LAYOUTS = {"trailing edge": (1.0,), "60 % chord": (0.6,), "leading + trailing edge": (0.0, 1.0)}
VARIANTS = (("default", 1 / 6), ("strip theory (0.5)", 0.5))
FS = 200.0
NOISE = 0.05  # the simulator's default: sensor noise std / the record's noise-free std


def true_parameters(v: float, chords, noise_var, factor: float) -> tuple[np.ndarray, tuple]:
    """p at airspeed v: the model's modes and, per sensor, the ZOH numerator scaled by the gust's
    standard deviation per sample; and the modes (flap, pitch) as (f, zeta) pairs."""
    A, B = wing.system([v], pitch_stiffness_factor=factor)
    Ad, Bd = _lti.zoh(A, B, 1.0 / FS)
    lam = wing._tracked(np.array([v]), pitch_stiffness_factor=factor)[0]
    modes = tuple((abs(s) / (2 * np.pi), -s.real / abs(s)) for s in lam)
    sigma_w = np.sqrt(wing_gust_variance())
    p = [modes[0][0], modes[0][1], modes[1][0], modes[1][1]]
    for c in chords:
        row = np.r_[wing.SEMI_SPAN_M, (c - wing.FLEXURAL_AXIS) * wing.CHORD_M, 0.0, 0.0]
        num, den = scipy.signal.ss2tf(Ad[0], Bd[0], row[None, :], np.zeros((1, 1)))
        num = np.real(num[0]) / den[0]  # monic denominator
        p.extend(sigma_w * num[1:5])  # z^-1 .. z^-4 (strictly proper: num[0] is 0)
    p.extend(np.log(noise_var))
    return np.array(p), modes


def wing_gust_variance() -> float:
    """Variance of the simulator's held gust per sample: one-sided PSD times fs / 2."""
    return 0.01 * FS / 2.0  # wing.GUST_PSD default, (m/s)^2/Hz


def margin_sigma(p: np.ndarray, cov: np.ndarray) -> tuple[float, float]:
    """F of the pair in p and its sigma from the covariance of (f1, z1, f2, z2)."""
    def f_of(q):
        return margin(ModeEstimate(q[0], q[1]), ModeEstimate(q[2], q[3])).value


    g = np.zeros(4)
    for i in range(4):
        h = 1e-6 * abs(p[i])
        up, dn = p[:4].copy(), p[:4].copy()
        up[i] += h
        dn[i] -= h
        g[i] = (f_of(up) - f_of(dn)) / (2 * h)
    return f_of(p[:4]), float(np.sqrt(g @ cov[:4, :4] @ g))


def noise_variances(chords, factor: float, dwell: float = 40.0) -> np.ndarray:
    """The simulator's sensor noise: NOISE times the noise-free std of the whole record (one
    run of the 40 s schedule, seed 1; the ramp into flutter at its end dominates it). Held at
    that for every --dwell, as a sensor's noise floor would be (the simulator's grows with a
    longer schedule, whose final ramp diverges further)."""
    vf = wing.flutter_point(pitch_stiffness_factor=factor)[0]
    points = tuple(round(f * vf, 2) for f in FRACTIONS)
    second = {"second_sensor_chord": chords[1]} if len(chords) > 1 else {}
    sim = wing.flutter_steps(seed=1, sensor_chord=chords[0], pitch_stiffness_factor=factor, test_points=points,
                             v_end=round(1.02 * vf, 2), duration=dwell * (len(points) + 1), noise=0.0, **second)
    cols = [sim.signal, *sim.sensors.values()]
    return np.array([(NOISE * np.std(c)) ** 2 for c in cols])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dwell", type=float, default=40.0, help="seconds of data per test point")
    ap.add_argument("--draws", type=int, default=2000)
    args = ap.parse_args(argv)
    n = args.dwell * FS
    rng = np.random.default_rng(0)
    print(f"Cramer-Rao bounds per test point of {args.dwell:g} s (N = {n:.0f} samples at {FS:g} Hz)")
    print("| sensors | wing | V/V_F | flap: sigma f, sigma zeta | pitch: sigma f, sigma zeta | margin: sigma / F |")
    print("| --- | --- | --- | --- | --- | --- |")
    best = {}
    for layout, chords in LAYOUTS.items():
        for name, factor in VARIANTS:
            vf = wing.flutter_point(pitch_stiffness_factor=factor)[0]
            nv = noise_variances(chords, factor)
            rows = []
            for frac in FRACTIONS:
                v = round(frac * vf, 2)
                p, modes = true_parameters(v, chords, nv, factor)
                cov = pair_crb(p, len(chords), FS, n)
                F, sF = margin_sigma(p, cov)
                rows.append((0.5 * wing.AIR_DENSITY_KG_M3 * v ** 2, F, sF))
                sd = np.sqrt(np.diag(cov))
                print(f"| {layout} | {name} | {frac:.2f} | {100 * sd[0] / modes[0][0]:.2f} %, {100 * sd[1]:.2f} pp | "
                      f"{100 * sd[2] / modes[1][0]:.2f} %, {100 * sd[3]:.2f} pp | {100 * sF / F:.1f} % |")
            best[(layout, name, vf)] = rows
    print(f"\nThe monitor's fit of margins with exactly these errors, {args.draws} draws")
    print("| sensors | wing | points up to | predicted: error median (quartiles) | within 3 % | within 1.5 % | no root |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for (layout, name, vf), rows in best.items():
        q, F, sF = (np.array(c) for c in zip(*rows))
        qf = 0.5 * wing.AIR_DENSITY_KG_M3 * vf ** 2
        for c in CUTOFFS:
            k = sum(1 for f in FRACTIONS if f <= c + 1e-9)
            errs, none = [], 0
            for _ in range(args.draws):
                pr = extrapolate(q[:k], F[:k] + sF[:k] * rng.standard_normal(k), sF[:k])
                if pr is None or not np.isfinite(pr.root):
                    none += 1
                else:
                    errs.append(100.0 * (np.sqrt(pr.root / qf) - 1.0))
            e = np.array(errs)
            pred = (f"{np.median(e):+.1f} % ({np.percentile(e, 25):+.1f} .. {np.percentile(e, 75):+.1f})"
                    if e.size else "none")
            print(f"| {layout} | {name} | {c:.2f} V_F | {pred} | {100.0 * np.sum(np.abs(e) <= 3.0) / args.draws:.0f} % | "
                  f"{100.0 * np.sum(np.abs(e) <= 1.5) / args.draws:.0f} % | {100.0 * none / args.draws:.0f} % |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
