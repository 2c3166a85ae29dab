"""The flutter monitor live in the HIL loop: the accelerator emulator sends the scenario's
airspeed as FlightCondition frames, the C gateway node runs the monitor on its flap and pitch
channels and publishes FlutterWarning and FlutterMargin after each test point.

Oracles: the offline monitor written with hindsight (tests/flutter_oracle.py) over the rows
the node made and the airspeed the frames carried; cantools' decoding of the frames."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim import scenarios
from firmware_sim.hil_loop import run_loop
from gateway.bus import open_bus
from gateway.config import TrackerConfig
from gateway.protocol import Decoder

pytest.importorskip("gateway._mgw_kernel", reason="the C kernel is not built")

import flutter_oracle as oracle  # noqa: E402
from gateway.flutter import METHODS, FlutterSettings  # noqa: E402


@pytest.fixture(scope="module")
def live(request):
    sc, sim, _ = scenarios.simulate("flutter-steps", seed=1)
    f0s = [float(sim.truth_freq[0, 0]), float(sim.truth_freq[0, 1])]  # flap, pitch
    configs = [TrackerConfig(fs=sim.fs, f0=f, memory=sc.memory, cycles=sc.cycles) for f in f0s]
    spec = f"virtual:hil-flutter-{id(request)}"
    tap = open_bus(spec)  # sees every frame of both nodes
    try:
        node, accel = run_loop(spec, sim.signal, sim.fs, configs, airspeed=sim.extra["airspeed_m_s"],
                               flutter=FlutterSettings((0, 1), dwell_s=20.0))
        frames = []
        while (msg := tap.recv(timeout=0.0)) is not None:
            frames.append(msg)
    finally:
        tap.shutdown()
    return sim, node, frames


def test_the_live_monitor_gives_the_offline_monitors_updates(live):
    sim, node, frames = live
    decoder = Decoder()
    fc = [decoder.decode(m) for m in frames if m.arbitration_id == 0x180]
    assert fc and all(f.ok for f in fc)
    assert node.gw.stats.airspeeds == len(fc) == math.ceil(len(sim.signal) / 20)  # 10 Hz at 200 Hz
    t_air = np.array([f.signals["SampleIndex"] for f in fc]) / sim.fs
    v_air = np.array([f.signals["Airspeed"] for f in fc])
    rows = node.rows()
    # the airspeed ends at its last frame; no dwell reaches beyond it
    points, skipped = oracle.test_points(rows[rows["time_s"] <= t_air[-1]], t_air, v_air, (0, 1), 20.0)
    want = oracle.monitor(points, METHODS, 1.225)
    got = node.flutter_updates
    assert len(points) == len(sim.meta["test_points_m_s"]) - skipped >= 5
    assert len(got) == len(want) == 2 * len(points)
    for g, w in zip(got, want):
        assert (g.method, g.level) == (w.method, w.level)
        for field in ("time_s", "airspeed_m_s", "margin", "margin_sigma", "speed", "speed_lo", "speed_hi"):
            a, b = getattr(g, field), getattr(w, field)
            assert (a is None and b is None) or a == b or abs(a - b) <= 1e-9 * abs(b), (field, g, w)
    assert [round(p.airspeed_m_s, 1) for p in points] == list(sim.meta["test_points_m_s"][:len(points)])


def test_each_update_is_on_the_bus_as_flutter_warning_and_margin(live):
    _, node, frames = live
    decoder = Decoder()
    warnings = [decoder.decode(m) for m in frames if m.arbitration_id == 0x302]
    margins = [decoder.decode(m) for m in frames if m.arbitration_id == 0x303]
    assert all(f.ok for f in warnings + margins)
    updates = node.flutter_updates
    assert len(warnings) == len(margins) == len(updates) == node.gw.stats.flutter_updates
    for u, w, m in zip(updates, warnings, margins):
        sw, sm = w.signals, m.signals
        assert METHODS[sw["Method"]] == METHODS[sm["Method"]] == u.method
        assert ("none", "advisory", "warning")[sw["Level"]] == u.level
        for name, value in (("FlutterSpeed", u.speed), ("FlutterSpeedLo", u.speed_lo),
                            ("FlutterSpeedHi", u.speed_hi)):
            if value is None or value == math.inf:
                assert sw[name] == pytest.approx(655.35), name  # NotAvailable
            else:
                assert sw[name] == pytest.approx(min(value, 655.34), abs=0.005), name
        assert sm["MarginValid"] == (u.margin is not None)
        if u.margin is not None:
            assert sm["Margin"] == pytest.approx(u.margin, rel=1e-7)  # float32
            assert sm["MarginSigmaRatio"] == pytest.approx(min(u.margin_sigma / abs(u.margin), 65.534), abs=5e-4)


def test_without_a_flutter_pair_the_node_leaves_flight_condition_alone():
    sc, sim, f0s = scenarios.simulate("flutter-steps", duration=30.0, seed=2)
    configs = [TrackerConfig(fs=sim.fs, f0=f, memory=sc.memory, cycles=sc.cycles) for f in f0s]
    node, _ = run_loop(f"virtual:hil-flutter-off-{id(sim)}", sim.signal, sim.fs, configs,
                       airspeed=sim.extra["airspeed_m_s"])
    assert node.gw.stats.airspeeds == 0 and node.flutter_updates == []
    assert node.decoder.counters()[("FlightCondition", None)].ok == 300  # decoded by the host


@pytest.mark.parametrize("pair", [(0, 0), (0, 2)])
def test_a_flutter_pair_the_node_does_not_track_is_refused(pair):
    from gateway.node import GatewayNode

    configs = [TrackerConfig(fs=200.0, f0=f, memory=20.0, cycles=4.0) for f in (5.0, 9.0)]
    bus = open_bus("virtual:hil-flutter-refused")
    try:
        with pytest.raises(ValueError, match="flutter pair"):
            GatewayNode(bus, configs, flutter=FlutterSettings(pair))
    finally:
        bus.shutdown()


@pytest.mark.slcan
def test_run_pair_and_flutter_pair_against_emulate_in_two_processes(tmp_path):
    """``emulate --scenario flutter-steps --raw-out`` sends the wing's airspeed and its raw
    samples; ``run --mode 9.46 --pair 5,9.2 --flutter-pair 1,2`` tracks the pitch mode with the
    accelerator's filter and the pair from the raw samples, and publishes, prints and writes
    the monitor's updates on the pair: the same as the monitor over its results file and the
    airspeed the frames carried (the FlightCondition grid and steps; the results file holds 10
    significant digits, hence the tolerance)."""
    from hil_common import LOCKSTEP, assert_flutter_csv_matches, run_pair

    from gateway.flutter import Monitor, replay
    from gateway.results import read_results

    sc, sim, _ = scenarios.simulate("flutter-steps", duration=130.0, seed=3)
    out, fl = tmp_path / "results.csv", tmp_path / "flutter.csv"
    err = []
    stdout = run_pair(
        ["--serve-slcan", "--scenario", "flutter-steps", "--duration", "130", "--seed", "3",
         "--mode", "9.46", *LOCKSTEP, "--raw-out"],
        ["--bus", "slcan:{PORT}", "--fs", "200", "--mode", "9.46", "--memory", "20", "--cycles", "4",
         "--pair", "5,9.2", "--out", str(out), "--flutter-pair", "1,2", "--flutter-dwell", "15",
         "--flutter-out", str(fl)],
        stderr=err)
    rows = read_results(str(out))
    assert set(np.unique(rows["mode"])) == {0, 1, 2}
    k = np.arange(0, len(sim.signal), 20)
    v = np.array([round(x / 0.01) for x in sim.extra["airspeed_m_s"][k]]) * 0.01
    want = replay(rows, k / sim.fs, v, (1, 2), Monitor(15.0)).updates  # 18.6 s dwells
    assert assert_flutter_csv_matches(fl, want) >= 2 * 5
    printed = [line for line in err[0].splitlines() if line.startswith("flutter: ")]
    assert len(printed) == len(want) and "test point 150.0 m/s, zw" in printed[2]
    airspeeds = math.ceil(len(sim.signal) / 20)
    assert f"flutter monitor: {airspeeds} airspeeds, {len(want) // 2} test points, {len(want)} updates, " \
           f"{2 * len(want)} frames sent" in stdout


@pytest.mark.parametrize("args, message", [
    (["run", "--bus", "virtual:never", "--mode", "5", "--out", "{d}/r.csv", "--flutter-pair", "0,1"],
     "--flutter-pair 0,1: 1 modes are tracked"),
    (["run", "--bus", "virtual:never", "--mode", "5", "--mode", "9", "--out", "{d}/r.csv",
      "--flutter-pair", "0,1", "--flutter-dwell", "0"], "--flutter-dwell must be a positive"),
    (["run", "--bus", "virtual:never", "--mode", "5", "--mode", "9", "--out", "{d}/r.csv",
      "--flutter-pair", "0,1", "--flutter-out", "{d}/r.csv"], "is the same file as --out"),
    (["run", "--bus", "virtual:never", "--mode", "5", "--out", "{d}/r.csv", "--flutter-out", "{d}/f.csv"],
     "--flutter-out needs --flutter-pair"),
    (["emulate", "--bus", "virtual:never", "--scenario", "flutter-steps", "--airspeed", "{d}/a.csv"],
     "--airspeed goes with --input"),
    (["emulate", "--bus", "virtual:never", "--from-bus", "--fs", "200", "--raw-out"],
     "--raw-out: with --from-bus"),
    (["run", "--bus", "virtual:never", "--pair", "5,9.2", "--out", "{d}/r.csv"], "give the accelerator's modes"),
    (["run", "--bus", "virtual:never", "--fs", "200", "--mode", "9", "--pair", "5,9.2", "--out", "{d}/r.csv",
      "--flutter-pair", "1,3"], "--flutter-pair 1,3: 3 modes are tracked"),
    (["run", "--bus", "virtual:never", "--fs", "200", "--mode", "9", "--mode", "5", "--out", "{d}/r.csv",
      "--flutter-pair", "pair"], "--flutter-pair pair: no --pair is tracked"),
    (["run", "--bus", "virtual:never", "--fs", "200", "--mode", "auto", "--modes", "15", "--pair", "auto",
      "--out", "{d}/r.csv"], "--modes 15: with --pair the node keeps at most 14 modes of the scan"),
    (["run", "--bus", "virtual:never", "--fs", "200", "--mode", "auto", "--modes", "1", "--pair", "auto",
      "--out", "{d}/r.csv"], "--modes 1: --pair auto takes two of the modes the scan keeps"),
    (["run", "--bus", "virtual:never", "--fs", "200", "--mode", "auto", "--modes", "3", "--pair", "5,9",
      "--out", "{d}/r.csv", "--flutter-pair", "2,3"], "--flutter-pair 2,3: 3 modes of the scan are named by index (the pair's: --flutter-pair pair)"),
])
def test_bad_flutter_options_are_refused(tmp_path, capsys, args, message):
    from gateway.cli import main

    rc = main([a.replace("{d}", str(tmp_path)) for a in args])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and message in err[0], err
    assert not any(tmp_path.iterdir())


# ----------------------------------------------------------------------------- the pair in the node
@pytest.fixture(scope="module")
def live_pair(request):
    """The HIL loop with the pitch mode's wavelet channel (mode 0) and the pair estimator on the
    raw samples the accelerator node puts on the bus (modes 1 and 2), monitored live."""
    from gateway.pair import PairConfig

    sc, sim, f0s = scenarios.simulate("flutter-steps", seed=1)
    configs = [TrackerConfig(fs=sim.fs, f0=f, memory=sc.memory, cycles=sc.cycles) for f in f0s]
    pair = PairConfig(sim.fs, 5.0, 9.2, memory_s=20.0)
    node, _ = run_loop(f"virtual:hil-pair-{id(request)}", sim.signal, sim.fs, configs,
                       airspeed=sim.extra["airspeed_m_s"], flutter=FlutterSettings((1, 2), dwell_s=20.0), pair=pair)
    return sim, pair, node


def test_the_nodes_pair_estimator_is_the_offline_one_on_the_bus_samples(live_pair):
    """Rows of modes 1 and 2 bit for bit the pair estimator's on the float32 samples the
    RawSample frames carried (gateway.pair.PairTracker: the same C, offline)."""
    from gateway.pair import PairTracker

    sim, pair, node = live_pair
    est = PairTracker(pair).process(np.float32(sim.signal).astype(np.float64))
    rows = node.rows()
    assert node.gw.stats.raw_samples == len(sim.signal)
    assert (node.gw.stats.raw_gaps, node.gw.stats.raw_restarts, node.gw.stats.raw_late) == (0, 0, 0)
    for j in range(2):
        r = rows[rows["mode"] == 1 + j]
        assert len(r) == len(est[j]) > 10000
        for field in ("freq_hz", "damping", "freq_sigma_hz", "damping_sigma"):
            assert np.array_equal(r[field], est[j][field]), field
        assert np.array_equal(r["time_s"], est[j]["index"] / sim.fs)
        assert np.array_equal(r["status"], est[j]["status"]) and not r["wavelet_freq_hz"].any()


def test_the_live_monitor_on_the_nodes_pair(live_pair):
    sim, _, node = live_pair
    rows = node.rows()
    k = np.arange(0, len(sim.signal), 20)
    v = np.array([round(x / 0.01) for x in sim.extra["airspeed_m_s"][k]]) * 0.01
    t = k / sim.fs
    points, _ = oracle.test_points(rows[rows["time_s"] <= t[-1]], t, v, (1, 2), 20.0)
    want = oracle.monitor(points, METHODS, 1.225)
    got = node.flutter_updates
    assert len(got) == len(want) == 2 * len(sim.meta["test_points_m_s"])
    for g, w in zip(got, want):
        assert (g.method, g.level) == (w.method, w.level)
        for field in ("time_s", "airspeed_m_s", "margin", "margin_sigma", "speed", "speed_lo", "speed_hi"):
            a, b = getattr(g, field), getattr(w, field)
            assert (a is None and b is None) or a == b or abs(a - b) <= 1e-9 * abs(b), (field, g, w)
    # with the pair's flap estimates the margin predicts, where the wavelet channel's did not
    assert any(u.speed is not None for u in got if u.method == "zw")


def test_raw_sample_gaps_late_frames_and_jumps_as_the_offline_estimator_sees_them():
    """RawSample frames fed to a node one by one: a gap of 10 samples (NaN, flagged), a
    repeated frame (dropped), the 20-bit index wrapping, and a jump of 500 (a restart there)."""
    from gateway.node import GatewayNode
    from gateway.pair import PairConfig, PairTracker
    from gateway.protocol import Encoder

    fs = 200.0
    rng = np.random.default_rng(4)
    t = np.arange(6000) / fs
    x = np.float32(np.sin(2 * np.pi * 5.0 * t) + 0.3 * np.sin(2 * np.pi * 9.0 * t)
                   + 0.2 * rng.normal(size=t.size)).astype(np.float64)
    start = (1 << 20) - 1500  # the classic frame's 20-bit index wraps after 1 500 samples
    pair = PairConfig(fs, 5.0, 9.2, memory_s=5.0)
    enc = Encoder()
    bus = open_bus("virtual:hil-pair-gaps")
    try:
        node = GatewayNode(bus, [TrackerConfig(fs=fs, f0=9.0, memory=5.0)], pair=pair, configure=False)
        sent = []
        for k in range(len(x)):
            if 2000 <= k < 2010 or 4000 <= k < 4500:  # a gap, and a jump beyond the bridged 50
                continue
            sent.append(k)
            node.handle(enc.raw_sample(start + k, float(x[k])))
            if k == 3000:
                node.handle(enc.raw_sample(start + k, float(x[k])))  # repeated
        rows = node.rows()
    finally:
        bus.shutdown()
    st = node.gw.stats
    assert (st.raw_gaps, st.raw_late, st.raw_restarts) == (1, 1, 1)
    bridged = x[:4000].copy()
    bridged[2000:2010] = np.nan
    before = PairTracker(pair).process(bridged)
    after = PairTracker(pair).process(x[4500:])
    for j in range(2):
        r = rows[rows["mode"] == 1 + j]
        want_f = np.concatenate([before[j]["freq_hz"], after[j]["freq_hz"]])
        want_i = np.concatenate([before[j]["index"], after[j]["index"] + 4500]) + start
        assert np.array_equal(r["freq_hz"], want_f)
        assert np.array_equal(np.round(r["time_s"] * fs).astype(np.int64), want_i.astype(np.int64))
        bad = r["status"][(want_i >= start + 2000) & (want_i < start + 2020)]
        assert bad.any()  # the NaN samples' estimates are flagged (bad input)


def test_the_nodes_pair_estimator_on_raw_sample_fd_frames():
    """The accelerator node sends the raw samples as RawSampleFD frames (14 each) with its FD
    outputs: the node's pair rows are the offline estimator's all the same."""
    from gateway.pair import PairConfig, PairTracker

    sc, sim, f0s = scenarios.simulate("flutter-steps", duration=60.0, seed=2)
    configs = [TrackerConfig(fs=sim.fs, f0=f, memory=sc.memory, cycles=sc.cycles) for f in f0s]
    pair = PairConfig(sim.fs, 5.0, 9.2, memory_s=10.0)
    node, _ = run_loop(f"virtual:hil-pair-fd-{id(sim)}", sim.signal, sim.fs, configs, fd=True, pair=pair)
    est = PairTracker(pair).process(np.float32(sim.signal).astype(np.float64))
    rows = node.rows()
    assert node.gw.stats.raw_samples == len(sim.signal) and node.gw.stats.raw_gaps == 0
    for j in range(2):
        r = rows[rows["mode"] == 1 + j]
        assert np.array_equal(r["freq_hz"], est[j]["freq_hz"]) and np.array_equal(r["damping"], est[j]["damping"])
