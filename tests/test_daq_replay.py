"""``daq`` and ``replay``: a simulated DAQ's accelerometer on CAN, decoded with a user DBC.

The DAQ (tests/data/daq_rig.dbc) sends DAQ_Accel (0x123): an 8-bit sample counter and a
16-bit signed acceleration scaled by 0.005 m/s^2, one frame per sample at 1 kHz. The frames
come from a simulated rig; the reference is the C kernel (and ``track``) on the same
quantised samples, which the results must equal row for row (the CSV text is compared).
"""

from __future__ import annotations

import math
import os
import threading
import time

import can
import cantools
import numpy as np
import pytest

from gateway.cli import main
from gateway.config import INVALID_MASK, STATUS_BITS, TrackerConfig
from gateway.kernel import Tracker
from gateway.results import merge, read_results, rows_from_estimates
from gateway.sinks import CsvSink

from conftest import assert_result_frames_carry_row

DBC = os.path.join(os.path.dirname(__file__), "data", "daq_rig.dbc")
FS = 1000.0
MODES = (10.0, 25.0)
MEMORY = "5"
OPTS = ["--fs", "1000", "--mode", "10", "--mode", "25", "--memory", MEMORY]
BAD_INPUT = STATUS_BITS["bad_input"]


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def db():
    return cantools.database.load_file(DBC)


@pytest.fixture(scope="module")
def rig():
    from firmware_sim.plants import simulate

    return simulate("rig", duration=30, seed=1, output="acceleration")


def accel_frames(db, signal, t0=0.0):
    """DAQ_Accel frames of ``signal`` (counter = sample number mod 256) and the decoded values."""
    msg = db.get_message_by_name("DAQ_Accel")
    frames, values = [], []
    for k, v in enumerate(signal):
        data = msg.encode({"Counter": k % 256, "Range": 1, "Accel": float(v)})
        values.append(msg.decode(data)["Accel"])
        frames.append(can.Message(timestamp=t0 + k / FS, arbitration_id=msg.frame_id, data=data,
                                  is_extended_id=False))
    return frames, np.array(values, dtype=np.float64)


def aux_frame(db, k, t):
    msg = db.get_message_by_name("DAQ_Aux")
    return can.Message(timestamp=t, arbitration_id=msg.frame_id, is_extended_id=False,
                       data=msg.encode({"Counter": k % 256, "Temperature": 21.5 + 0.01 * k}))


@pytest.fixture(scope="module")
def daq(db, rig):
    frames, values = accel_frames(db, rig.signal)
    return frames, values


def expected_csv(values, path) -> str:
    """The results CSV of the C kernel on ``values`` (the contract: same text as ``replay``)."""
    configs = [TrackerConfig(fs=FS, f0=f, memory=float(MEMORY)) for f in MODES]
    rows = merge([rows_from_estimates(Tracker(c).process(values), k, FS) for k, c in enumerate(configs)])
    with CsvSink(str(path)) as sink:
        sink.write_rows(rows)
    return path.read_text()


@pytest.fixture(scope="module")
def reference(daq, tmp_path_factory):
    """(kernel CSV text, ``track`` CSV text) of the quantised samples."""
    _, values = daq
    d = tmp_path_factory.mktemp("reference")
    kernel_text = expected_csv(values, d / "kernel.csv")
    with open(d / "samples.csv", "w") as fh:
        fh.write("accel\n" + "\n".join(repr(float(v)) for v in values) + "\n")
    assert main(["track", str(d / "samples.csv"), *OPTS, "--out", str(d / "track.csv")]) == 0
    return kernel_text, (d / "track.csv").read_text()


def write_log(path, frames):
    """Write ``frames`` with python-can's writer for the suffix."""
    suffix = os.path.splitext(str(path))[1]
    if suffix == ".asc":
        writer = can.ASCWriter(str(path))
    elif suffix == ".blf":
        writer = can.BLFWriter(str(path))
    else:
        writer = can.Logger(str(path))
    with writer:
        for m in frames:
            writer.on_message_received(m)


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


# ----------------------------------------------------------------------------- replay
@pytest.mark.parametrize("suffix", [".asc", ".blf", ".log"])
def test_replay_equals_track_row_for_row(tmp_path, db, daq, reference, suffix, capsys):
    frames, _ = daq
    mixed = []
    for k, m in enumerate(frames):  # other DAQ traffic on the bus is skipped
        mixed.append(m)
        if k % 97 == 0:
            mixed.append(aux_frame(db, k, m.timestamp + 1e-4))
    log = tmp_path / f"rig{suffix}"
    write_log(log, mixed)
    out = tmp_path / "out.csv"
    rc = main(["replay", str(log), "--dbc", DBC, "--signal", "Accel", *OPTS, "--out", str(out)])
    assert rc == 0
    kernel_text, track_text = reference
    assert kernel_text == track_text
    assert out.read_text() == kernel_text
    stdout = capsys.readouterr().out
    assert f"{len(frames)} frames of {len(mixed)}, {len(frames)} samples" in stdout
    rows = read_results(str(out))
    assert set(rows["mode"]) == {0, 1} and len(rows) > 2000
    ok = rows[(rows["mode"] == 0) & ((rows["status"] & INVALID_MASK) == 0)]
    assert abs(np.median(ok["freq_hz"]) - 10.0) < 0.2


def test_counter_gap_inserts_nan_and_is_flagged(tmp_path, db, daq, capsys):
    frames, values = daq
    n = 8000
    lost = range(5000, 5005)
    kept = [m for k, m in enumerate(frames[:n]) if k not in lost]
    kept.insert(7000, kept[6999])  # a repeated frame: dropped as a duplicate
    log = tmp_path / "gap.asc"
    write_log(log, kept)

    out = tmp_path / "gap.csv"
    rc = main(["replay", str(log), "--dbc", DBC, "--signal", "Accel", "--counter", "Counter", *OPTS,
               "--out", str(out)])
    assert rc == 0
    stdout = capsys.readouterr().out
    assert f"{n} samples (5 lost in 1 counter gaps, NaN inserted)" in stdout
    assert "duplicates dropped 1" in stdout
    with_nan = values[:n].copy()
    with_nan[list(lost)] = math.nan
    assert out.read_text() == expected_csv(with_nan, tmp_path / "expected.csv")
    rows = read_results(str(out))
    for mode in (0, 1):
        r = rows[rows["mode"] == mode]
        after = r[r["time_s"] >= 5000 / FS][0]  # first estimate after the gap
        assert after["status"] & BAD_INPUT
        assert not np.any(r[r["time_s"] < 5000 / FS]["status"] & BAD_INPUT)

    # without the counter, one frame is one sample: the gap closes up and nothing is flagged
    rc = main(["replay", str(log), "--dbc", DBC, "--signal", "Accel", *OPTS, "--out", str(out)])
    assert rc == 0
    assert f"{n - 5 + 1} samples" in capsys.readouterr().out
    assert not np.any(read_results(str(out))["status"] & BAD_INPUT)


def test_bad_frames_are_counted_not_fatal(tmp_path, db, daq, capsys):
    frames, values = daq
    n = 6000
    msg = db.get_message_by_name("DAQ_Accel")
    bad = [
        can.Message(timestamp=1.0, arbitration_id=msg.frame_id, data=b"\x01\x02", is_extended_id=False),
        can.Message(timestamp=2.0, arbitration_id=msg.frame_id, is_remote_frame=True, dlc=4,
                    is_extended_id=False),
        can.Message(timestamp=3.0, arbitration_id=0, is_error_frame=True),
        can.Message(timestamp=4.0, arbitration_id=msg.frame_id, data=bytes(4), is_extended_id=True),
    ]
    mixed = list(frames[:n])
    for k, m in enumerate(bad):
        mixed.insert(1000 * (k + 1), m)
    log = tmp_path / "bad.asc"
    write_log(log, mixed)
    out = tmp_path / "bad.csv"
    rc = main(["replay", str(log), "--dbc", DBC, "--signal", "Accel", *OPTS, "--out", str(out)])
    assert rc == 0
    stdout = capsys.readouterr().out
    assert "frames not decoded: remote_frame 1, wrong_length 1" in stdout
    assert out.read_text() == expected_csv(values[:n], tmp_path / "expected.csv")


def test_multiplexed_signal(tmp_path, db, rig, capsys):
    msg = db.get_message_by_name("DAQ_Mux")
    n = 6000
    frames, values = [], []
    for k, v in enumerate(rig.signal[:n]):
        data = msg.encode({"Group": 0, "Strain": float(v)})
        values.append(msg.decode(data)["Strain"])
        frames.append(can.Message(timestamp=k / FS, arbitration_id=msg.frame_id, data=data, is_extended_id=False))
        if k % 10 == 0:  # the other group of the same message is not a sample
            frames.append(can.Message(timestamp=k / FS + 1e-4, arbitration_id=msg.frame_id, is_extended_id=False,
                                      data=msg.encode({"Group": 1, "Supply": 12.0})))
    log = tmp_path / "mux.log"
    write_log(log, frames)
    out = tmp_path / "mux.csv"
    assert main(["replay", str(log), "--dbc", DBC, "--signal", "Strain", *OPTS, "--out", str(out)]) == 0
    assert "frames of other multiplexed groups 600" in capsys.readouterr().out
    assert out.read_text() == expected_csv(np.array(values), tmp_path / "expected.csv")


# ----------------------------------------------------------------------------- daq
def _wait_for_members(channel: str, count: int, timeout: float = 10.0) -> bool:
    """True once ``count`` virtual buses are open on ``channel`` (python-can's registry)."""
    from can.interfaces import virtual

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with virtual.channels_lock:
            if len(virtual.channels.get(channel, [])) >= count:
                return True
        time.sleep(0.01)
    return False


def _sending(prefix: str, frames, members: int, then=None):
    """A fresh virtual channel and a started thread that sends ``frames`` on it once
    ``members`` buses are open, then calls ``then()`` (also after a send error):
    (channel, the sender's bus, the thread, the failures it met)."""
    channel = f"{prefix}-{os.getpid()}-{time.monotonic_ns()}"
    sender = can.Bus(interface="virtual", channel=channel)
    failure = []

    def send():
        try:
            if not _wait_for_members(channel, members):
                failure.append("the daq bus never opened")
                return
            for m in frames:
                sender.send(m)
        except Exception as exc:  # reported by the test thread
            failure.append(exc)
        if then is not None:
            then()

    thread = threading.Thread(target=send, daemon=True)
    thread.start()
    return channel, sender, thread, failure


def test_daq_on_virtual_bus_matches_and_publishes(tmp_path, db, daq, capsys):
    from gateway.protocol import Decoder

    frames, values = daq
    n = 15000  # half the run keeps the test short: publishing dominates its time
    msg = db.get_message_by_name("DAQ_Accel")
    traffic = list(frames[:n])
    traffic.insert(12345, can.Message(arbitration_id=msg.frame_id, data=b"\x00", is_extended_id=False))
    traffic.insert(10000, aux_frame(db, 1, 0.0))
    channel, sender, thread, failure = _sending("daq-test", traffic, 3)
    listener = can.Bus(interface="virtual", channel=channel)
    out = tmp_path / "daq.csv"
    try:
        rc = main(["daq", "--bus", f"virtual:{channel}", "--dbc", DBC, "--signal", "Accel", *OPTS,
                   "--out", str(out), "--idle-timeout", "1", "--max-seconds", "60"])
        thread.join(timeout=10)
        received = []
        while (m := listener.recv(timeout=0)) is not None:
            received.append(m)
    finally:
        sender.shutdown()
        listener.shutdown()
    assert not failure, failure
    assert rc == 0
    stdout = capsys.readouterr().out
    assert "stopped: no frame carrying DAQ_Accel.Accel for 1 s; the 4153 rows are in" in stdout
    assert "frames not decoded: wrong_length 1" in stdout
    assert out.read_text() == expected_csv(values[:n], tmp_path / "expected.csv")

    rows = read_results(str(out))
    dec = Decoder(fast=False)  # cantools and the Python E2E checkers: not the C that packed them
    results = [dec.decode(m, now=0.0) for m in received if m.arbitration_id in (0x300, 0x301)]
    part_a = [f for f in results if f.name == "ModalResultA"]
    part_b = [f for f in results if f.name == "ModalResultB"]
    assert all(f.ok for f in results) and dec.totals().lost == 0
    assert len(part_a) == len(part_b) == len(rows)
    assert f"published {2 * len(rows)} ModalResult frames" in stdout
    for row, a, b in zip(rows, part_a, part_b):
        assert a.mode == b.mode == row["mode"]
        assert a.signals["IndexTag"] == b.signals["IndexTag"] == round(row["time_s"] * FS) % 256
        assert_result_frames_carry_row(a, b, row)


def test_daq_ctrl_c_commits_what_was_processed(tmp_path, db, daq, capsys):
    import _thread

    frames, values = daq
    n = 5000
    def interrupt():
        time.sleep(1.5)  # the daq has long processed them (and waits for more)
        _thread.interrupt_main()  # Ctrl-C

    out = tmp_path / "int.csv"
    channel, sender, thread, failure = _sending("daq-int", frames[:n], 2, then=interrupt)
    try:
        rc = main(["daq", "--bus", f"virtual:{channel}", "--dbc", DBC, "--signal", "Accel", *OPTS,
                   "--out", str(out), "--no-publish", "--idle-timeout", "20", "--max-seconds", "30"])
        thread.join(timeout=10)
    finally:
        sender.shutdown()
    assert not failure, failure
    assert rc == 0
    assert "stopped: interrupted (SIGINT/SIGTERM); the " in capsys.readouterr().out
    assert out.read_text() == expected_csv(values[:n], tmp_path / "expected.csv")


def test_daq_without_samples_exits_2(tmp_path, capsys):
    out = tmp_path / "none.csv"
    rc = main(["daq", "--bus", f"virtual:daq-silent-{os.getpid()}", "--dbc", DBC, "--signal", "Accel", *OPTS,
               "--out", str(out), "--idle-timeout", "0.3"])
    assert rc == 2
    assert "no frame carrying DAQ_Accel.Accel for 0.3 s; nothing written" in one_error_line(capsys)
    assert not out.exists() and not [p for p in os.listdir(tmp_path) if p.startswith(".results-")]
    rc = main(["daq", "--bus", f"virtual:daq-silent-{os.getpid()}", "--dbc", DBC, "--signal", "Accel", *OPTS,
               "--out", str(out), "--max-seconds", "0.3"])
    assert rc == 2
    assert "--max-seconds 0.3 reached before any frame carrying DAQ_Accel.Accel" in one_error_line(capsys)


# ----------------------------------------------------------------------------- bad input
@pytest.fixture(scope="module")
def small_log(daq, tmp_path_factory):
    path = tmp_path_factory.mktemp("small") / "small.log"
    write_log(path, daq[0][:3000])
    return str(path)


@pytest.mark.parametrize("change, message", [
    ({"--dbc": "missing.dbc"}, "DBC file not found"),
    ({"--signal": "Acel"}, "no signal 'Acel' in daq_rig.dbc; did you mean Accel"),
    ({"--signal": "Counter"}, "signal 'Counter' is in several messages (DAQ_Accel, DAQ_Aux); choose one with --message"),
    ({"--message": "DAQ_Aux"}, "message DAQ_Aux has no signal 'Accel'"),
    ({"--counter": "Temperature"}, "message DAQ_Accel has no counter signal 'Temperature'"),
    ({"log": "missing.blf"}, "log file not found"),
    ({"log": "garbage.blf"}, "cannot read log"),
    ({"log": "garbage.xyz"}, "cannot read log"),
    ({"--mode": "600"}, "not below the Nyquist frequency 500 Hz"),
    ({"--fs": "0"}, "--fs must be a positive finite rate"),
])
def test_replay_bad_input_is_one_line_and_exit_2(tmp_path, small_log, change, message, capsys):
    (tmp_path / "garbage.blf").write_bytes(b"not a BLF file" * 10)
    (tmp_path / "garbage.xyz").write_bytes(b"x")
    log = change.get("log", small_log)
    log = log if os.path.isabs(log) else str(tmp_path / log)
    dbc = change.get("--dbc", DBC)
    dbc = dbc if os.path.isabs(dbc) else str(tmp_path / dbc)
    args = ["replay", log, "--dbc", dbc, "--signal", change.get("--signal", "Accel"),
            "--fs", change.get("--fs", "1000"), "--mode", change.get("--mode", "10"), "--out", str(tmp_path / "o.csv")]
    for opt in ("--message", "--counter"):
        if opt in change:
            args += [opt, change[opt]]
    assert main(args) == 2
    line = one_error_line(capsys)
    assert line.startswith("modal-gateway replay: error: ") and message in line
    assert not (tmp_path / "o.csv").exists()


def test_daq_bad_input(tmp_path, capsys):
    out = str(tmp_path / "o.csv")
    base = ["daq", "--dbc", DBC, "--signal", "Accel", "--fs", "1000", "--mode", "10", "--out", out]
    assert main(base + ["--bus", "nonsense"]) == 2
    assert "bus must be INTERFACE:CHANNEL" in one_error_line(capsys)
    assert main(base[:-4] + ["--mode", "700", "--out", out, "--bus", "virtual:x"]) == 2
    assert "Nyquist" in one_error_line(capsys)
    assert main(["daq", "--bus", "virtual:x", "--dbc", DBC, "--signal", "Counter", "--fs", "1000",
                 "--mode", "10", "--out", out]) == 2
    assert "choose one with --message" in one_error_line(capsys)


def test_truncated_log_is_unreadable(tmp_path, daq, capsys):
    log = tmp_path / "cut.log"
    write_log(log, daq[0][:3000])
    text = log.read_text().splitlines()
    log.write_text("\n".join(text[:2000] + ["(12.5) vcan0 garbage"] + text[2000:]) + "\n")
    out = tmp_path / "o.csv"
    assert main(["replay", str(log), "--dbc", DBC, "--signal", "Accel", "--fs", "1000", "--mode", "10",
                 "--out", str(out)]) == 2
    assert "cannot read log" in one_error_line(capsys) and not out.exists()


def test_live_flush_when_due_is_exact(db, daq):
    """A live loop flushes only when an estimate is due: same rows, one kernel call per estimate."""
    from gateway.daq import SignalTracker, resolve_signal

    frames, _ = daq
    source = resolve_signal(db, "Accel", counter="Counter")
    configs = [TrackerConfig(fs=FS, f0=f, memory=float(MEMORY)) for f in MODES]
    lazy, eager = SignalTracker(source, configs), SignalTracker(source, configs)
    lazy_rows, eager_rows, lazy_at, eager_at = [], [], [], []
    for k, m in enumerate(frames[:3000]):
        assert lazy.push(m) and eager.push(m)
        if lazy.due:
            rows = lazy.flush()
            assert len(rows) > 0
            lazy_rows.append(rows)
            lazy_at.append(k)
        rows = eager.flush()
        if len(rows):
            eager_rows.append(rows)
            eager_at.append(k)
    assert lazy_at == eager_at and len(lazy_at) > 300
    np.testing.assert_array_equal(np.concatenate(lazy_rows), np.concatenate(eager_rows))


def test_acquire_reopens_a_bus_that_failed_and_loses_no_sample_after_it(db, daq):
    """daq shares the gateway's receive loop (gateway.runner): an adapter that fails is
    reopened and the acquisition carries on; the rows are those of an unbroken run of what
    arrived."""
    from gateway.daq import SignalTracker, acquire, resolve_signal

    frames, _ = daq
    source = resolve_signal(db, "Accel", counter="Counter")
    configs = [TrackerConfig(fs=FS, f0=f, memory=float(MEMORY)) for f in MODES]
    channel = f"daq-reopen-{os.getpid()}-{time.monotonic_ns()}"
    sender = can.Bus(interface="virtual", channel=channel)

    class FailsOnce(can.BusABC):
        def __init__(self, inner, after):
            super().__init__(channel=channel)
            self.inner, self.left = inner, after

        def send(self, msg, timeout=None):
            self.inner.send(msg, timeout)

        def _recv_internal(self, timeout):
            if self.left == 0:
                self.left = -1
                raise can.CanError("adapter unplugged")
            m = self.inner.recv(timeout)
            if m is not None and self.left > 0:
                self.left -= 1
            return m, False

        def shutdown(self):
            self.inner.shutdown()
            super().shutdown()

    first = FailsOnce(can.Bus(interface="virtual", channel=channel), after=1500)
    reopened = []

    def reopen():
        reopened.append(can.Bus(interface="virtual", channel=channel))
        return reopened[-1]

    got, sent = [], []

    def tick():  # once the bus is back, the DAQ sends the rest
        if reopened and not sent:
            sent.append(True)
            for m in frames[1500:3000]:
                sender.send(m)

    tracker = SignalTracker(source, configs)
    try:
        for m in frames[:1500]:
            sender.send(m)
        result = acquire(first, tracker, got.append, idle_timeout=1.0, reopen=reopen, reconnect_timeout=5.0,
                         max_seconds=20.0, tick=tick)
    finally:
        sender.shutdown()
        for b in reopened:
            b.shutdown()
    assert result.reason == "idle" and len(reopened) == 1
    assert tracker.stats.samples == 3000  # every frame sent after the reopen arrived too
    want = SignalTracker(source, configs)
    for m in frames[:3000]:
        want.push(m)
    np.testing.assert_array_equal(np.concatenate(got), want.flush())


def test_replay_mode_auto_finds_the_rig_mode_and_equals_track(tmp_path, daq, reference, capsys):
    """replay --mode auto: the modes found in the log's first samples, then tracked from the
    start, row for row as track --mode auto on the same decoded samples; the rig's 10 Hz mode
    is the oracle for what is found."""
    frames, values = daq
    log = tmp_path / "rig.log"
    write_log(log, frames)
    samples = tmp_path / "samples.csv"
    samples.write_text("accel\n" + "\n".join(repr(float(v)) for v in values) + "\n")
    auto = ["--fs", str(FS), "--mode", "auto", "--memory", str(MEMORY)]
    out_r, out_t = tmp_path / "replay.csv", tmp_path / "track.csv"
    assert main(["replay", str(log), "--dbc", DBC, "--signal", "Accel", *auto, "--out", str(out_r)]) == 0
    said = capsys.readouterr().out
    assert main(["track", str(samples), *auto, "--out", str(out_t)]) in (0, 3)
    said_track = capsys.readouterr().out
    found = [float(line.split()[2]) for line in said.splitlines() if line.startswith("  mode ")]
    assert found == [float(line.split()[2]) for line in said_track.splitlines() if line.startswith("  mode ")]
    assert len(found) >= 1 and min(abs(f - 10.0) for f in found) < 0.2
    assert out_r.read_text() == out_t.read_text()
    assert said.index("acquisition:") < said.index("wrote ")


def test_daq_and_replay_refuse_auto_options_without_auto(tmp_path, daq, capsys):
    frames, _ = daq
    log = tmp_path / "rig.log"
    write_log(log, frames[:3000])
    rc = main(["replay", str(log), "--dbc", DBC, "--signal", "Accel", "--fs", str(FS), "--mode", "10",
               "--band", "5:20", "--out", str(tmp_path / "o.csv")])
    assert rc == 2 and "go with --mode auto" in capsys.readouterr().err


def test_daq_mode_auto_on_a_live_bus_equals_replay(tmp_path, db, daq, capsys):
    """daq --mode auto: nothing is tracked until the first --acquire-seconds are in; then the
    modes found there are tracked from the first sample: the same rows as replay --mode auto
    on a log of the same frames."""
    frames, _ = daq
    n = 15000
    channel, sender, thread, failure = _sending("daq-auto", frames[:n], 2)
    auto = ["--fs", str(FS), "--mode", "auto", "--acquire-seconds", "12", "--memory", MEMORY]
    out = tmp_path / "daq.csv"
    try:
        rc = main(["daq", "--bus", f"virtual:{channel}", "--dbc", DBC, "--signal", "Accel", *auto,
                   "--out", str(out), "--idle-timeout", "1", "--max-seconds", "60", "--no-publish"])
        thread.join(timeout=10)
    finally:
        sender.shutdown()
    assert not failure, failure
    assert rc == 0
    said = capsys.readouterr().out
    assert "modes auto (found in the first 12 s of the signal; no row before)" in said
    assert "acquisition:" in said
    log = tmp_path / "rig.log"
    write_log(log, frames[:n])
    replayed = tmp_path / "replay.csv"
    assert main(["replay", str(log), "--dbc", DBC, "--signal", "Accel", *auto, "--out", str(replayed)]) == 0
    assert out.read_text() == replayed.read_text()
    assert len(read_results(str(out))) > 1000
