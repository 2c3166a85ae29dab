"""The flutter monitor written offline, with hindsight, as an oracle for the live one
(csrc/mgw_flutter_monitor.c): the dwells found in the whole airspeed record first, then each
test point's estimates picked from the results by time, then each method's fit over the points
so far. It shares only the margin and the extrapolation with the C monitor (csrc/mgw_flutter.c,
tested against their own oracles in test_flutter_margin.py), not the bookkeeping it checks:
dwells, halves, waiting for late estimates, the choice of mode, the levels.
"""

from __future__ import annotations

import numpy as np

from gateway.config import INVALID_MASK
from gateway.flutter import METHODS, DEFAULT_DENSITY, ModeEstimate, TestPoint, Update, extrapolate, margin, \
    speed_from_pressure

STEADY_FRACTION, STEADY_ABS = 0.002, 0.2
WARNING_FRACTION, ADVISORY_FRACTION = 0.05, 0.10


def _dwells(t: np.ndarray, v: np.ndarray, dwell: float) -> list[tuple[int, int]]:
    """Index ranges [a, b] of runs at constant airspeed lasting at least ``dwell`` s."""
    out, a = [], 0
    for k in range(1, len(t) + 1):
        if k < len(t) and abs(v[k] - v[a]) <= max(STEADY_FRACTION * v[a], STEADY_ABS):
            continue
        if t[k - 1] - t[a] >= dwell:
            out.append((a, k - 1))
        a = k
    return out


def test_points(rows: np.ndarray, t_air: np.ndarray, v_air: np.ndarray, pair: tuple[int, int],
                dwell: float, channels=None) -> tuple[list[TestPoint], int]:
    """The test points of a run (results ``rows``, the airspeed record): one per dwell of at
    least ``dwell`` s at constant airspeed, taken at its end, and the number of dwells
    skipped because a mode of the pair has no valid estimate in the dwell's second half.
    ``channels`` (a name per row): per mode, each channel's last valid estimate there, and of
    those the one with the smallest damping sigma (the first channel of equal ones)."""

    t1 = float(rows["time_s"].max())  # the caller checked the inputs (gateway.flutter.monitor does)
    valid = (rows["status"] & INVALID_MASK) == 0
    names = [None] if channels is None else list(dict.fromkeys(channels))
    points, skipped = [], 0
    for a, b in _dwells(t_air, v_air, dwell):
        start, end = float(t_air[a]), float(t_air[b])
        half = start + 0.5 * (end - start)
        chosen = []
        for m in pair:
            candidates = []
            for name in names:
                mine = valid if name is None else valid & (np.asarray(channels) == name)
                sel = np.flatnonzero(mine & (rows["mode"] == m) & (rows["time_s"] >= half) & (rows["time_s"] <= end))
                if sel.size:
                    candidates.append(rows[sel[-1]])
            if not candidates:
                break
            r = min(candidates, key=lambda c: float(c["damping_sigma"]))  # min keeps the first of equals
            chosen.append(ModeEstimate(float(r["freq_hz"]), float(r["damping"]), float(r["freq_sigma_hz"]),
                                       float(r["damping_sigma"])))
        if len(chosen) < 2:
            skipped += 1
            continue
        points.append(TestPoint(min(end, t1), float(np.mean(v_air[a:b + 1])), tuple(chosen)))
    return points, skipped


def _level(airspeed: float, value: float | None, sigma: float | None, lo_speed: float | None) -> str:
    if value is None or (sigma is not None and value - 3.0 * sigma <= 0):
        return "warning"
    if lo_speed is not None and lo_speed <= (1.0 + WARNING_FRACTION) * airspeed:
        return "warning"
    if lo_speed is not None and lo_speed <= (1.0 + ADVISORY_FRACTION) * airspeed:
        return "advisory"
    return "none"


def monitor(points: list[TestPoint], methods=METHODS, density: float = DEFAULT_DENSITY) -> list[Update]:
    """After each test point, one Update per method using the points so far only.

    ``zw``: the pair's margin against dynamic pressure, extrapolated to 0 (csrc/mgw_flutter.h).
    ``damping``: each mode's damping against airspeed, extrapolated to 0; the lower predicted
    speed of the two, its mode's damping in the margin fields."""
    out: list[Update] = []
    zw_pts: list[tuple[float, float, float]] = []
    for k, p in enumerate(points):
        v = p.airspeed_m_s
        if "zw" in methods:
            m = margin(*p.modes)
            speed = lo = hi = None
            if m is not None and m.sigma > 0:
                zw_pts.append((p.pressure(density), m.value, m.sigma))
            if len(zw_pts) >= 3:
                pred = extrapolate(*zip(*zw_pts))
                if pred is not None:
                    speed, lo, hi = (speed_from_pressure(x, density) for x in (pred.root, pred.lo, pred.hi))
            out.append(Update(p.time_s, v, "zw", None if m is None else m.value, None if m is None else m.sigma,
                              speed, lo, hi, _level(v, None if m is None else m.value,
                                                    None if m is None else m.sigma, lo)))
        if "damping" in methods:
            best = None  # (speed, lo, hi, mode index in the pair)
            if k >= 2:
                for j in range(2):
                    xs = [q.airspeed_m_s for q in points[:k + 1]]
                    ys = [q.modes[j].damping for q in points[:k + 1]]
                    ss = [max(q.modes[j].damping_sigma, 1e-12) for q in points[:k + 1]]
                    pred = extrapolate(xs, ys, ss)
                    if pred is not None and (best is None or pred.root < best[0]):
                        best = (pred.root, pred.lo, pred.hi, j)
            j = best[3] if best is not None else min(range(2), key=lambda i: p.modes[i].damping)
            z, sz = p.modes[j].damping, p.modes[j].damping_sigma
            speed, lo, hi = best[:3] if best is not None else (None, None, None)
            out.append(Update(p.time_s, v, "damping", z, sz, speed, lo, hi, _level(v, z, sz, lo)))
    return out
