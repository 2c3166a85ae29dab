"""The live flutter monitor (csrc/mgw_flutter_monitor.c) against the offline one written with
hindsight (tests/flutter_oracle.py): same test points, same updates, however far the airspeed
leads the estimates; its capacity, its bad inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gateway.config import INVALID_MASK
from gateway.errors import UsageError
from gateway.results import ROW_DTYPE

pytest.importorskip("gateway._mgw_kernel", reason="the C kernel is not built")

import flutter_oracle as oracle  # noqa: E402
from gateway.flutter import METHODS, ModeEstimate, Monitor, monitor  # noqa: E402
from gateway.flutter import ffi, lib  # noqa: E402

AIR_HZ, ROW_HZ = 10.0, 4.0


def flight(speeds, dwell=30.0, ramp=6.0, seed=0, invalid=0.1, hole=None):
    """An airspeed record (dwells at ``speeds``, linear ramps between) and result rows of modes
    0, 1 and 2 (2 is not in the pair) whose damping falls with airspeed, with noise, sigmas and
    some invalid rows; ``hole`` = (k, mode): that mode has no valid row in the second half of
    dwell k."""
    rng = np.random.default_rng(seed)
    t_air, v_air, t = [], [], 0.0
    bounds = []
    for k, v in enumerate(speeds):
        n = int(round(dwell * AIR_HZ))
        for i in range(n):
            t_air.append(t), v_air.append(v + rng.normal(0, 0.02))
            t += 1 / AIR_HZ
        bounds.append((t - dwell, t))
        if k + 1 < len(speeds):
            for i in range(int(round(ramp * AIR_HZ))):
                t_air.append(t), v_air.append(v + 0.9 * (speeds[k + 1] - v) * (i + 1) / (ramp * AIR_HZ + 1))
                t += 1 / AIR_HZ
    t_air, v_air = np.array(t_air), np.array(v_air)
    t_rows = np.arange(0.05, t_air[-1] - 0.5, 1 / ROW_HZ)
    v_at = np.interp(t_rows, t_air, v_air)
    parts = []
    for m, (f, z0, slope) in enumerate([(5.0, 0.15, -0.0003), (9.0, 0.030, -0.0006), (20.0, 0.02, 0.0)]):
        r = np.zeros(len(t_rows), dtype=ROW_DTYPE)
        r["time_s"], r["mode"] = t_rows, m
        r["freq_hz"] = f * (1 + 0.002 * rng.normal(size=len(t_rows))) + 0.004 * (v_at - 100)
        r["damping"] = z0 + slope * (v_at - 100) + 0.002 * rng.normal(size=len(t_rows))
        r["freq_sigma_hz"] = 0.01 * (1 + rng.random(len(t_rows)))
        r["damping_sigma"] = 0.002 * (1 + rng.random(len(t_rows)))
        r["status"] = np.where(rng.random(len(t_rows)) < invalid, 0x02, 0x00)
        if hole is not None and hole[1] == m:
            a, b = bounds[hole[0]]
            r["status"][(t_rows >= a + 0.4 * (b - a)) & (t_rows <= b + 1)] = 0x02
        parts.append(r)
    rows = np.concatenate(parts)
    return rows[np.lexsort((rows["mode"], rows["time_s"]))], t_air, v_air


def same(a, b):
    if a is None or b is None:
        return a is None and b is None
    return a == b or (math.isinf(a) and a == b) or abs(a - b) <= 1e-9 * max(abs(a), abs(b))


def assert_same_updates(got, want):
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert (g.method, g.level) == (w.method, w.level), (g, w)
        for field in ("time_s", "airspeed_m_s", "margin", "margin_sigma", "speed", "speed_lo", "speed_hi"):
            assert same(getattr(g, field), getattr(w, field)), (field, g, w)


def assert_same_points(got, want):
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert same(g.time_s, w.time_s) and same(g.airspeed_m_s, w.airspeed_m_s)
        for j in range(2):
            for field in ("freq_hz", "damping", "freq_sigma_hz", "damping_sigma"):
                assert same(getattr(g.modes[j], field), getattr(w.modes[j], field)), (j, field, g, w)


SPEEDS = (100.0, 110.0, 120.0, 128.0, 134.0, 138.0, 141.0)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("pair", [(0, 1), (1, 0), (0, 2)])
def test_the_live_monitor_gives_the_offline_monitors_points_and_updates(seed, pair):
    rows, t_air, v_air = flight(SPEEDS, seed=seed, hole=(2, pair[1]))
    want_points, skipped = oracle.test_points(rows, t_air, v_air, pair, 20.0)
    want = oracle.monitor(want_points, METHODS, 1.225)
    got = monitor(rows, t_air, v_air, pair, 20.0)
    assert skipped == 1 and got.stats.skipped == 1 and got.stats.late == 0
    assert len(want_points) == len(SPEEDS) - 1
    assert_same_points(got.points, want_points)
    assert_same_updates(got.updates, want)
    if 1 in pair:  # the case exercises both ends and predictions
        assert {u.level for u in want} >= {"none", "warning"}
        assert any(u.speed is not None for u in want)


def two_sensors(seed):
    """Two sensors' rows of the same flight: each sensor's sigmas scaled so that each is the
    better one for some modes and dwells, and the first sensor without a valid estimate of
    mode 1 in dwell 2's second half (the second one has it), both without one of mode 0 in
    dwell 5's."""
    rows_a, t_air, v_air = flight(SPEEDS, seed=seed, hole=(2, 1))
    rows_b, _, _ = flight(SPEEDS, seed=seed + 100)
    rng = np.random.default_rng(seed)
    for r in (rows_a, rows_b):
        r["damping_sigma"] *= np.exp(rng.normal(0.0, 0.7, len(r)))
    for r in (rows_a, rows_b):
        a, b = 5 * (30.0 + 6.0) + 15.0, 5 * (30.0 + 6.0) + 31.0  # dwell 5's second half and beyond
        r["status"][(r["mode"] == 0) & (r["time_s"] >= a - 3.0) & (r["time_s"] <= b)] = 0x02
    rows = np.concatenate([rows_a, rows_b])
    channels = np.array(["le"] * len(rows_a) + ["te"] * len(rows_b), dtype=object)
    order = np.lexsort((rows["mode"], rows["time_s"]))
    return rows[order], channels[order], t_air, v_air


@pytest.mark.parametrize("seed", range(3))
def test_two_sensors_give_each_mode_the_better_placed_sensor_s_estimate(seed):
    rows, channels, t_air, v_air = two_sensors(seed)
    want_points, skipped = oracle.test_points(rows, t_air, v_air, (0, 1), 20.0, channels)
    got = monitor(rows, t_air, v_air, (0, 1), 20.0, channels=channels)
    assert skipped == 1 and got.stats.skipped == 1  # dwell 5: mode 0 on neither sensor
    assert_same_points(got.points, want_points)
    assert_same_updates(got.updates, oracle.monitor(want_points, METHODS, 1.225))
    # both sensors contributed, and dwell 2's mode 1 came from the second one
    le = monitor(rows[channels == "le"], t_air, v_air, (0, 1), 20.0)
    assert le.stats.skipped == 2 and len(le.points) == len(got.points) - 1
    sources = {(round(p.time_s, 3), j): ("le" if any(same(e.damping, p.modes[j].damping) for e in
                                                   [q.modes[j] for q in le.points if same(q.time_s, p.time_s)])
                                         else "te") for p in got.points for j in range(2)}
    assert set(sources.values()) == {"le", "te"}


def test_more_sensors_than_the_monitor_takes_or_a_pair_missing_on_a_sensor_is_refused():
    rows, channels, t_air, v_air = two_sensors(0)
    five = np.array([f"s{k % 5}" for k in range(len(rows))], dtype=object)
    with pytest.raises(UsageError, match="5 channels; the flutter monitor takes at most 4"):
        monitor(rows, t_air, v_air, (0, 1), 20.0, channels=five)
    keep = ~((channels == "te") & (rows["mode"] == 1))
    with pytest.raises(UsageError, match="mode 1 was not tracked on channel te"):
        monitor(rows[keep], t_air, v_air, (0, 1), 20.0, channels=channels[keep])
    mon = ffi.new("mgw_flutter_monitor *")
    cfg = ffi.new("mgw_flutter_monitor_config *")
    lib.mgw_flutter_monitor_config_default(cfg)
    for bad in (0, lib.MGW_MONITOR_MAX_SENSORS + 1):
        cfg.sensors = bad
        assert lib.mgw_flutter_monitor_init(mon, cfg) == lib.MGW_MONITOR_ERR_CONFIG
    cfg.sensors = 2
    assert lib.mgw_flutter_monitor_init(mon, cfg) == lib.MGW_MONITOR_OK
    assert lib.mgw_flutter_monitor_estimate_sensor(mon, 0, 2, 1.0, ffi.NULL) == lib.MGW_MONITOR_ERR_INPUT
    assert mon.stats.rejected == 1


@pytest.mark.parametrize("lead_s", [-1.5, -0.3, 0.0, 0.7, 3.0, 19.0])
def test_an_airspeed_leading_or_lagging_the_estimates_changes_nothing(lead_s):
    """On a bus the airspeed arrives before the estimates of its time (the filter's delay), or
    a little after them (a block of outputs sent before the block's airspeed): each test point
    waits for both modes' estimates up to its dwell's end, or finds its estimate among the
    mode's recent ones (MGW_MONITOR_HISTORY: 8, here 2 s)."""
    rows, t_air, v_air = flight(SPEEDS, seed=5)
    want = monitor(rows, t_air, v_air, (0, 1), 20.0)
    mon = Monitor(20.0)
    sel = rows[np.isin(rows["mode"], (0, 1))]
    fed = 0
    for r in sel:
        while fed < len(t_air) and t_air[fed] <= r["time_s"] + lead_s:
            mon.airspeed(float(t_air[fed]), float(v_air[fed]))
            fed += 1
        ok = (r["status"] & INVALID_MASK) == 0
        mon.estimate(int(r["mode"]), float(r["time_s"]),
                     ModeEstimate(float(r["freq_hz"]), float(r["damping"]), float(r["freq_sigma_hz"]),
                                  float(r["damping_sigma"])) if ok else None)
    while fed < len(t_air):
        mon.airspeed(float(t_air[fed]), float(v_air[fed]))
        fed += 1
    mon.finish(float(rows["time_s"].max()))
    assert mon.stats.late == 0
    assert_same_points(mon.points, want.points)
    assert_same_updates(mon.updates, want.updates)


def test_an_airspeed_lagging_the_estimates_is_counted_late():
    """5 s behind, beyond the 8 estimates a mode keeps: every test point takes an estimate
    after its dwell's end."""
    rows, t_air, v_air = flight(SPEEDS[:4], seed=6, invalid=0.0)
    mon = Monitor(20.0)
    sel = rows[np.isin(rows["mode"], (0, 1))]
    fed = 0
    for r in sel:  # the airspeed 5 s behind
        while fed < len(t_air) and t_air[fed] <= r["time_s"] - 5.0:
            mon.airspeed(float(t_air[fed]), float(v_air[fed]))
            fed += 1
        mon.estimate(int(r["mode"]), float(r["time_s"]), ModeEstimate(float(r["freq_hz"]), float(r["damping"]),
                                                                       0.01, 0.002))
    mon.finish(float(rows["time_s"].max()))
    assert mon.stats.points == mon.stats.late == 4


def test_the_fits_use_the_newest_test_points_beyond_capacity():
    cap = lib.MGW_MONITOR_MAX_POINTS
    speeds = tuple(60.0 + 2.0 * k for k in range(cap + 6))
    rows, t_air, v_air = flight(speeds, dwell=22.0, ramp=2.0, seed=7, invalid=0.0)
    got = monitor(rows, t_air, v_air, (0, 1), 20.0)
    want_points, _ = oracle.test_points(rows, t_air, v_air, (0, 1), 20.0)
    assert len(got.points) == len(want_points) == cap + 6 and got.stats.dropped == 6
    assert_same_points(got.points, want_points)
    want_last = oracle.monitor(want_points[-cap:], METHODS, 1.225)[-2:]
    assert_same_updates(got.updates[-2:], want_last)
    # and not the fit over every point: the dropped ones change the prediction
    everything = oracle.monitor(want_points, METHODS, 1.225)[-2:]
    assert any(not same(a.speed, b.speed) for a, b in zip(everything, want_last))


def test_one_method_only():
    rows, t_air, v_air = flight(SPEEDS, seed=1)
    got = monitor(rows, t_air, v_air, (0, 1), 20.0, methods=("damping",))
    want_points, _ = oracle.test_points(rows, t_air, v_air, (0, 1), 20.0)
    assert_same_updates(got.updates, oracle.monitor(want_points, ("damping",), 1.225))


def test_bad_inputs_are_refused_and_counted():
    mon = Monitor(20.0)
    est = ModeEstimate(5.0, 0.1, 0.01, 0.002)
    mon.estimate(0, 1.0, est)
    mon.estimate(0, 1.0, est)  # time does not increase
    mon.estimate(0, 0.5, est)
    mon.airspeed(1.0, 100.0)
    mon.airspeed(0.9, 100.0)
    mon.airspeed(2.0, float("nan"))
    mon.airspeed(3.0, -1.0)
    mon.estimate(1, 2.0, ModeEstimate(5.0, 1.5, 0.01, 0.002))  # |damping| >= 1: a row without estimate
    assert mon.stats.rejected == 6
    assert lib.mgw_flutter_monitor_estimate(mon._mon, 2, 5.0, mon._est) == lib.MGW_MONITOR_ERR_INPUT
    for bad in (dict(dwell_s=0.0), dict(dwell_s=math.inf), dict(density=0.0), dict(methods=())):
        with pytest.raises(UsageError):
            Monitor(**{"dwell_s": 20.0, **bad})


def test_results_the_monitor_cannot_use_are_refused():
    rows, t_air, v_air = flight(SPEEDS[:3], seed=2)
    with pytest.raises(UsageError, match="mode 4 was not tracked"):
        monitor(rows, t_air, v_air, (0, 4), 20.0)
    with pytest.raises(UsageError, match="--airspeed covers"):
        monitor(rows, t_air[10:], v_air[10:], (0, 1), 20.0)


@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("cc", ["gcc", "clang", "arm-none-eabi-gcc"])
def test_the_monitor_c_compiles_warnings_clean(tmp_path, cc, real):
    from conftest import assert_compiles_warnings_clean

    assert_compiles_warnings_clean(tmp_path, cc, real, "mgw_flutter_monitor.c")


def test_margin_text_says_what_the_level_rests_on():
    """The demo's reading of an update: the margin's sigma as a share of it, the damping and
    its sigma in %, and the cases without them."""
    from gateway.flutter import Update, margin_text

    def u(method, margin, sigma):
        return Update(1.0, 150.0, method, margin, sigma, None, None, None, "none")

    assert margin_text(u("zw", 2.0e7, 9.0e6)) == "F +- 45 %"
    assert margin_text(u("zw", -4.0e6, 1.0e6)) == "F +- 25 %"
    assert margin_text(u("zw", 0.0, 1.0)) == "F = 0"
    assert margin_text(u("zw", None, None)) == "margin undefined"
    assert margin_text(u("damping", 0.0121, 0.0038)) == "damping 1.21 +- 0.38 %"
    assert margin_text(u("damping", None, None)) == "no damping"
    assert margin_text(u("zw", 1.0, None)) == ""
