"""Live commands keep their data: the results file grows as estimates come (flushed at least
once a second), --rotate parts, SIGTERM/SIGINT end the stream with every row written and exit
0, and even SIGKILL leaves every row up to the last second readable in the user's file."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import can
import numpy as np
import pytest

from gateway import output
from gateway.cli import main
from gateway.results import read_results
from gateway.sinks import HEADER, CsvSink

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CLI = [sys.executable, "-m", "gateway"]
ROW = (1.0, 0, 10.0, 0.02, 0.01, 0.001, 10.0, 0)


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def lines_of(path):
    with open(path) as fh:
        return fh.read().splitlines()


def test_live_file_appears_with_the_first_row_and_is_readable_within_a_second(tmp_path):
    path = tmp_path / "r.csv"
    clock = Clock()
    stream = output.StreamingFile(output.resolve(str(path)), HEADER, clock=clock)
    assert not path.exists()
    stream.write("a\n")
    assert lines_of(path) == [HEADER.strip(), "a"]  # whole writes reach the file at once
    stream.write("b\n")
    clock.t = 0.5
    stream.poll()
    assert lines_of(path)[-1] == "b"
    stream.close()
    assert lines_of(path) == [HEADER.strip(), "a", "b"]


def test_live_sink_rows_reach_the_file_on_poll_and_failures_keep_them(tmp_path):
    path = tmp_path / "r.csv"
    sink = CsvSink(str(path), live=True)
    for _ in range(3):
        sink.write(*ROW)
    assert not path.exists()  # batched in memory until the next poll (the receive loop's second)
    sink._stream.clock = lambda: time.monotonic() + 10.0  # a second has passed
    sink.poll()
    assert len(lines_of(path)) == 4
    sink.write(*ROW)
    sink.abort()  # a failed run keeps every row it had
    assert len(lines_of(path)) == 5
    assert len(read_results(str(path))) == 4


def test_live_sink_that_fails_before_any_row_leaves_an_existing_file(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("previous results\n")
    sink = CsvSink(str(path), live=True)
    sink.abort()
    assert path.read_text() == "previous results\n"
    sink = CsvSink(str(path), live=True)
    sink.commit()  # a complete run with no row: the header alone
    assert path.read_text() == HEADER


def test_rotation_by_size_numbers_parts_after_the_existing_ones(tmp_path):
    path = tmp_path / "r.csv"
    (tmp_path / "r.0007.csv").write_text("an earlier run\n")
    sink = CsvSink(str(path), live=True, rotation=output.parse_rotate("4096B"))
    for _ in range(1000):
        sink.write(*ROW)
        sink._flush()
    sink.commit()
    parts = sorted(p.name for p in tmp_path.iterdir())
    assert parts[0] == "r.0007.csv" and (tmp_path / "r.0007.csv").read_text() == "an earlier run\n"
    assert "r.csv" not in parts
    assert len(parts) > 3 and parts[1] == "r.0008.csv"
    total = 0
    for name in parts[1:]:
        lines = lines_of(tmp_path / name)
        assert lines[0] == HEADER.strip()
        size = os.path.getsize(tmp_path / name)
        assert size < 4096 + 200  # a part closes at the first row past the size
        total += len(lines) - 1
    assert total == 1000
    assert sink.paths == [str(tmp_path / n) for n in parts[1:]]


def test_rotation_by_age(tmp_path):
    path = tmp_path / "r.csv"
    sink = CsvSink(str(path), live=True, rotation=output.parse_rotate("1min"))
    clock = Clock()
    sink._stream.clock = clock
    for k in range(10):
        clock.t = 30.0 * k
        sink.write(*ROW)
        sink._flush()
    sink.commit()
    # new parts at t = 60, 120, 180, 240: rows 0-1, 2-3, 4-5, 6-7, 8-9
    assert [len(lines_of(p)) - 1 for p in sink.paths] == [2, 2, 2, 2, 2]


@pytest.mark.parametrize("text,want", [("100MB", output.Rotation(bytes=100 * 10**6)),
                                       ("1GiB", output.Rotation(bytes=2**30)),
                                       ("6h", output.Rotation(seconds=6 * 3600.0)),
                                       ("30min", output.Rotation(seconds=1800.0)),
                                       ("1d", output.Rotation(seconds=86400.0))])
def test_parse_rotate(text, want):
    assert output.parse_rotate(text) == want


def _accelerator_thread(channel, seconds, failures, started):
    from firmware_sim.accelerator import Accelerator, AcceleratorNode, signal_blocks
    from firmware_sim.plants import simulate

    sim = simulate("rig", duration=seconds, seed=2)
    accel = Accelerator(sim.fs, [10.0])
    bus = can.Bus(interface="virtual", channel=channel)
    node = AcceleratorNode(bus, accel, source=signal_blocks(sim.signal, accel.decimation(0)), realtime=True)

    def run():
        try:
            started.set()
            node.run()
        except Exception as exc:  # reported by the test
            failures.append(exc)
        finally:
            bus.shutdown()

    thread = threading.Thread(target=run, daemon=True)
    return node, thread


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_run_with_every_row_written(tmp_path, capsys, signum):
    """SIGTERM (systemd, docker, kill) and SIGINT (Ctrl-C) end the stream: exit 0, the rows so
    far under --out, the counters printed; the file is readable while the run goes on."""
    channel = f"live-stop-{os.getpid()}-{signum}"
    out = tmp_path / "r.csv"
    failures: list = []
    started = threading.Event()
    accel, thread = _accelerator_thread(channel, 60.0, failures, started)
    seen = []

    def stop_when_rows_are_in_the_file():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if out.exists() and len(lines_of(out)) > 200:
                seen.append(len(lines_of(out)) - 1)
                os.kill(os.getpid(), signum)
                return
            time.sleep(0.05)
        failures.append("no rows reached the file within 60 s")
        os.kill(os.getpid(), signum)

    killer = threading.Thread(target=stop_when_rows_are_in_the_file, daemon=True)
    thread.start()
    started.wait(5)
    killer.start()
    try:
        rc = main(["run", "--bus", f"virtual:{channel}", "--fs", "1000", "--mode", "10", "--memory", "6",
                   "--idle-timeout", "20", "--out", str(out)])
    finally:
        accel.stop()
        thread.join(10)
        killer.join(10)
    assert not failures, failures
    assert rc == 0
    stdout = capsys.readouterr().out
    name = signal.Signals(signum).name
    assert f"gateway: stopped by {name}; the " in stdout
    rows = read_results(str(out))
    estimates = int(stdout.split(" estimates,")[0].rsplit(" ", 1)[-1])
    assert len(rows) == estimates >= seen[0] > 200  # every estimate is in the file
    assert np.all(np.diff(rows["time_s"]) > 0)


@pytest.mark.slcan
def test_sigkill_leaves_every_row_up_to_the_last_second(tmp_path):
    """Two processes over SLCAN; the gateway is killed with SIGKILL mid-stream: the rows it had
    a second before are in its --out file, whole."""
    out = tmp_path / "r.csv"
    env = dict(os.environ, PYTHONPATH=ROOT)
    em = subprocess.Popen(CLI + ["emulate", "--serve-slcan", "--scenario", "rig", "--duration", "120",
                                 "--realtime"], cwd=ROOT, env=env, text=True,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    gw = None
    try:
        line = em.stdout.readline()
        assert line.startswith("PORT "), line
        gw = subprocess.Popen(CLI + ["run", "--bus", f"slcan:{line.split()[1]}", "--mode", "10", "--memory", "6",
                                     "--out", str(out)], cwd=ROOT, env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and not (out.exists() and len(lines_of(out)) > 300):
            assert gw.poll() is None, gw.stderr.read()
            time.sleep(0.1)
        assert out.exists(), "no row reached the file"
        before = len(lines_of(out))
        time.sleep(2.5)  # 310 more estimates at 125/s, of which those older than 1 s must be there
        gw.send_signal(signal.SIGKILL)
        gw.wait(10)
    finally:
        for p in (gw, em):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
    text = out.read_text()
    lines = text.splitlines()
    assert len(lines) >= before + 90  # rows kept reaching the file until a second before the kill
    assert text.endswith("\n")  # whole rows only
    rows = read_results(str(out))
    assert len(rows) == len(lines) - 1
