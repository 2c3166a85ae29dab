"""``daq --flutter-pair I,J --airspeed-signal NAME``: the flutter monitor beside a DAQ's
trackers, on the user's own DBC (tests/data/daq_wing.dbc: the wing's response in DAQ_Accel,
one frame per sample at 200 Hz, the airspeed in AirData at 10 Hz).

Oracle: the monitor over the results the daq wrote and the airspeed as the frames carried it,
each stamped with the sample before it; cantools for the published frames."""

from __future__ import annotations

import os

import can
import cantools
import numpy as np
import pytest

from gateway.cli import main
from gateway.results import read_results

pytest.importorskip("gateway._mgw_kernel", reason="the C kernel is not built")

from hil_common import assert_flutter_csv_matches  # noqa: E402
from test_daq_replay import _sending  # noqa: E402

DBC = os.path.join(os.path.dirname(__file__), "data", "daq_wing.dbc")
FS = 200.0
OPTS = ["--fs", "200", "--mode", "5.06", "--mode", "9.46", "--memory", "20", "--cycles", "4"]


@pytest.fixture(scope="module")
def flight():
    from firmware_sim import scenarios

    _, sim, _ = scenarios.simulate("flutter-steps", duration=130.0, seed=3)
    db = cantools.database.load_file(DBC)
    accel, air = db.get_message_by_name("DAQ_Accel"), db.get_message_by_name("AirData")
    frames, t_air, v_air, values = [], [], [], []
    for k, x in enumerate(sim.signal):
        if k % 20 == 0:  # the air data system at 10 Hz, before the sample of its time
            data = air.encode({"Airspeed": float(sim.extra["airspeed_m_s"][k])})
            frames.append(can.Message(arbitration_id=air.frame_id, data=data, is_extended_id=False))
            t_air.append(max(k - 1, 0) / FS)
            v_air.append(air.decode(data)["Airspeed"])
        data = accel.encode({"Counter": k % 256, "Accel": float(x)})
        frames.append(can.Message(arbitration_id=accel.frame_id, is_extended_id=False, data=data))
        values.append(accel.decode(data)["Accel"])
    return frames, np.array(t_air), np.array(v_air), np.array(values)


def test_daq_runs_the_flutter_monitor_on_the_users_airspeed(tmp_path, flight, capsys):
    from gateway.flutter import Monitor, replay
    from gateway.protocol import Decoder

    frames, t_air, v_air, _ = flight
    channel, sender, thread, failure = _sending("daq-flutter", frames, 3)
    listener = can.Bus(interface="virtual", channel=channel)
    out, fl = tmp_path / "daq.csv", tmp_path / "flutter.csv"
    try:
        rc = main(["daq", "--bus", f"virtual:{channel}", "--dbc", DBC, "--signal", "Accel", *OPTS,
                   "--out", str(out), "--idle-timeout", "1", "--max-seconds", "120",
                   "--flutter-pair", "0,1", "--airspeed-signal", "Airspeed", "--flutter-dwell", "15",
                   "--flutter-out", str(fl)])
        thread.join(timeout=10)
        received = []
        while (m := listener.recv(timeout=0)) is not None:
            received.append(m)
    finally:
        sender.shutdown()
        listener.shutdown()
    assert not failure and rc == 0
    captured = capsys.readouterr()
    rows = read_results(str(out))
    # the first airspeed comes before any sample: stamped 0, as is the first sample's
    want = replay(rows, t_air, v_air, (0, 1), Monitor(15.0)).updates
    n = assert_flutter_csv_matches(fl, want)
    assert n >= 2 * 5
    assert f"flutter monitor: {len(t_air)} airspeeds, {n // 2} test points, " \
           f"{n} updates, {2 * n} frames sent" in captured.out
    assert sum(line.startswith("flutter: ") for line in captured.err.splitlines()) == n
    dec = Decoder(fast=False)
    published = [dec.decode(m, now=0.0) for m in received if m.arbitration_id in (0x302, 0x303)]
    assert len(published) == 2 * (n) and all(f.ok for f in published)
    assert [f.signals["Method"] for f in published[::2]] == [("zw", "damping").index(u.method) for u in want]


@pytest.mark.parametrize("extra, message", [
    (["--flutter-pair", "0,1"], "--flutter-pair needs --airspeed-signal NAME"),
    (["--airspeed-signal", "Airspeed"], "--airspeed-signal goes with --flutter-pair"),
    (["--flutter-pair", "0,2", "--airspeed-signal", "Airspeed"], "2 modes are tracked"),
    (["--flutter-pair", "0,1", "--airspeed-signal", "Accel"], "is in the tracked signal's message"),
    (["--flutter-pair", "0,1", "--airspeed-signal", "Speed"], "no signal 'Speed'"),
    (["--flutter-pair", "1,1", "--airspeed-signal", "Airspeed"], "two different"),
    (["--flutter-out", "x.csv"], "--flutter-out needs --flutter-pair"),
])
def test_bad_flutter_options_are_refused_before_the_bus_opens(tmp_path, capsys, extra, message):
    rc = main(["daq", "--bus", "virtual:never-opened", "--dbc", DBC, "--signal", "Accel", *OPTS,
               "--out", str(tmp_path / "r.csv"), *extra])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "r.csv").exists()


def _daq_pair_against_track(tmp_path, flight, capsys, pair_opts, name, flutter_pair="0,1"):
    """``track`` on the decoded samples, then ``daq`` over the frames with the same options and
    the live monitor on modes 0 and 1: (track's output, daq's, the daq's rows equal track's,
    the monitor's updates from an offline replay of those rows, the flutter CSV checked
    against them)."""
    from gateway.flutter import Monitor, replay

    frames, t_air, v_air, _ = flight
    samples = _samples_csv(tmp_path, flight)
    assert main(["track", str(samples), *pair_opts, "--out", str(tmp_path / "track.csv")]) == 0
    offline = capsys.readouterr().out
    channel, sender, thread, failure = _sending(name, frames, 2)
    out, fl = tmp_path / "daq.csv", tmp_path / "flutter.csv"
    try:
        rc = main(["daq", "--bus", f"virtual:{channel}", "--dbc", DBC, "--signal", "Accel", *pair_opts,
                   "--out", str(out), "--idle-timeout", "1", "--max-seconds", "120", "--no-publish",
                   "--flutter-pair", flutter_pair, "--airspeed-signal", "Airspeed", "--flutter-dwell", "15",
                   "--flutter-out", str(fl)])
        thread.join(timeout=10)
    finally:
        sender.shutdown()
    assert not failure and rc == 0
    live = capsys.readouterr().out
    assert out.read_text() == (tmp_path / "track.csv").read_text()
    want = replay(read_results(str(out)), t_air, v_air, (0, 1), Monitor(15.0)).updates
    return offline, live, want, assert_flutter_csv_matches(fl, want)


def test_daq_pair_tracks_as_track_pair_and_feeds_the_monitor(tmp_path, flight, capsys):
    """``daq --pair``: the pair estimator on the DAQ's signal, its two modes 0 and 1 row for
    row as ``track --pair`` on the decoded samples; the live monitor on them."""
    _, live, want, n = _daq_pair_against_track(tmp_path, flight, capsys,
                                               ["--fs", "200", "--pair", "5,9.2", "--memory", "20"], "daq-pair")
    assert "pair 5 + 9.2 Hz" in live
    assert n >= 2 * 5
    assert any(u.speed is not None for u in want)


def _samples_csv(tmp_path, flight):
    """The flight's decoded samples as the one-column CSV ``track`` reads."""
    samples = tmp_path / "samples.csv"
    samples.write_text("accel\n" + "\n".join(repr(float(v)) for v in flight[3]) + "\n")
    return samples


def _log_and_samples(tmp_path, flight):
    """The flight's frames as an ASC log (1 ms apart) and its decoded samples as a CSV."""
    log = tmp_path / "wing.asc"
    with can.ASCWriter(str(log)) as writer:
        for k, m in enumerate(flight[0]):
            writer.on_message_received(can.Message(timestamp=k * 1e-3, arbitration_id=m.arbitration_id,
                                                   data=m.data, is_extended_id=False))
    return log, _samples_csv(tmp_path, flight)


def test_replay_pair_equals_track_pair(tmp_path, flight):
    log, samples = _log_and_samples(tmp_path, flight)
    pair_opts = ["--fs", "200", "--pair", "5,9.2", "--memory", "20"]
    assert main(["track", str(samples), *pair_opts, "--mode", "20", "--out", str(tmp_path / "track.csv")]) == 0
    assert main(["replay", str(log), "--dbc", DBC, "--signal", "Accel", *pair_opts, "--mode", "20",
                 "--out", str(tmp_path / "replay.csv")]) == 0
    assert (tmp_path / "replay.csv").read_text() == (tmp_path / "track.csv").read_text()


def test_replay_pair_auto_equals_track_pair_auto(tmp_path, flight, capsys):
    """--pair auto through the live path (SignalTracker, its acquisition on the first frames)
    writes what the offline one writes, and both print the pair they found."""
    log, samples = _log_and_samples(tmp_path, flight)
    opts = ["--fs", "200", "--pair", "auto", "--acquire-seconds", "60", "--band", "2:20"]
    assert main(["track", str(samples), *opts, "--out", str(tmp_path / "track.csv")]) == 0
    offline = capsys.readouterr().out
    assert main(["replay", str(log), "--dbc", DBC, "--signal", "Accel", *opts, "--out", str(tmp_path / "replay.csv")]) == 0
    live = capsys.readouterr().out
    pair = [line for line in offline.splitlines() if line.startswith("  pair: ")]
    assert len(pair) == 1 and pair[0] in live.splitlines()
    assert (tmp_path / "replay.csv").read_text() == (tmp_path / "track.csv").read_text()


def test_daq_pair_auto_feeds_the_monitor_the_pair_it_found(tmp_path, flight, capsys):
    """``daq --pair auto --flutter-pair 0,1``: the pair found in the first 60 s of the DAQ's
    signal, rows as ``track --pair auto`` on the decoded samples, the live monitor on them
    (the test points flown while the acquisition waited included)."""
    offline, live, want, n = _daq_pair_against_track(
        tmp_path, flight, capsys,
        ["--fs", "200", "--pair", "auto", "--acquire-seconds", "60", "--band", "2:20", "--memory", "20"],
        "daq-pair-auto")
    found = [line for line in offline.splitlines() if line.startswith("  pair: ")]
    assert len(found) == 1 and found[0] in live.splitlines()
    assert n >= 2 * 3
    assert any(u.margin is not None for u in want)


def test_daq_mode_and_pair_auto_with_the_monitor_on_the_pair(tmp_path, flight, capsys):
    """``daq --mode auto --pair auto --flutter-pair pair``: the pair first (modes 0 and 1),
    whatever else the acquisition finds, so the monitor's modes are known before it does."""
    offline, live, want, n = _daq_pair_against_track(
        tmp_path, flight, capsys,
        ["--fs", "200", "--mode", "auto", "--pair", "auto", "--acquire-seconds", "60", "--band", "2:20",
         "--memory", "20"], "daq-mode-pair-auto", flutter_pair="pair")
    found = [line for line in offline.splitlines() if line.startswith("  pair: ")]
    assert len(found) == 1 and found[0] in live.splitlines() and "as modes 0 and 1" in found[0]
    assert n >= 2 * 3
