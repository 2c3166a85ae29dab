"""``modal-gateway batch``: every input's results byte for byte what ``track`` / ``replay``
write for it (the oracle: the single commands, run separately), failures reported per input,
resumable after a kill, the same on a Dask cluster started here."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from firmware_sim.plants import simulate
from gateway.cli import main
from gateway.config import INVALID_MASK
from gateway.results import read_results

OPTS = ["--fs", "1000", "--mode", "10", "--memory", "5"]


def make_inputs(directory, n, duration=20.0):
    paths = []
    for k in range(n):
        sim = simulate("rig", duration=duration, seed=100 + k)
        if k % 3 == 2:
            path = directory / f"rec{k:02d}.npy"
            np.save(path, sim.signal)
        else:
            path = directory / f"rec{k:02d}.csv"
            np.savetxt(path, sim.signal, fmt="%.17g", header="accel", comments="")
        paths.append(path)
    return paths


def track_text(path, tmp):
    out = tmp / (path.name + ".track.csv")
    assert main(["track", str(path), *OPTS, "--out", str(out)]) == 0
    return out.read_text()


def read_summary(directory):
    with open(directory / "summary.csv", newline="") as fh:
        return {os.path.basename(r["input"]): r for r in csv.DictReader(fh)}


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("inputs")
    paths = make_inputs(d, 8)
    ref = tmp_path_factory.mktemp("ref")
    return d, paths, {p.name: track_text(p, ref) for p in paths}


def test_batch_equals_separate_track_runs_and_reports_a_bad_input(inputs, tmp_path, capsys):
    d, paths, expected = inputs
    bad = tmp_path / "broken.csv"
    bad.write_text("accel\n1.0\nnot a number\n")
    out = tmp_path / "out"
    rc = main(["batch", str(d / "rec*"), str(bad), *OPTS, "--out-dir", str(out), "--workers", "2"])
    assert rc == 1  # one input failed; the others are done
    for p in paths:
        name = p.name.rsplit(".", 1)[0] + ".results.csv"
        assert (out / name).read_text() == expected[p.name], p.name
    summary = read_summary(out)
    assert summary["broken.csv"]["result"] == "failed" and "broken.csv:3: not a number" in summary["broken.csv"]["error"]
    assert not (out / "broken.results.csv").exists()
    for p in paths:
        row = summary[p.name]
        assert row["result"] == "done" and int(row["samples"]) == 20000
        assert int(row["rows"]) == expected[p.name].count("\n") - 1
        ref = tmp_path / (p.name + ".ref.csv")
        ref.write_text(expected[p.name])
        rows = read_results(str(ref))
        valid = rows[(rows["status"] & INVALID_MASK) == 0]
        assert float(row["freq_hz_0"]) == valid["freq_hz"][-1] and float(row["damping_0"]) == valid["damping"][-1]
        assert int(row["valid_rows_0"]) == len(valid) and int(row["invalid_rows_0"]) == len(rows) - len(valid)
    err = capsys.readouterr().err
    assert "failed: " in err and "broken.csv" in err


def test_a_killed_batch_resumes_without_redoing_or_corrupting(tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    paths = make_inputs(d, 16, duration=60.0)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "gateway", "batch", str(d / "rec*"), *OPTS, "--out-dir", str(out), "--workers", "1"]
    job = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(out.glob("rec*.results.csv"))) < 3 and job.poll() is None:
        time.sleep(0.02)
    job.send_signal(signal.SIGKILL)
    job.wait()
    finished = sorted(p.name for p in out.glob("rec*.results.csv"))
    assert 3 <= len(finished) < len(paths), "the batch finished before it could be killed"
    assert main(["batch", str(d / "rec*"), *OPTS, "--out-dir", str(out), "--workers", "2"]) == 0
    summary = read_summary(out)
    skipped = sorted(os.path.basename(r["results"]) for r in summary.values() if r["result"] == "skipped")
    assert skipped == finished  # nothing done twice
    ref = tmp_path / "ref"
    ref.mkdir()
    for p in paths:  # and nothing corrupt: every file equals its own track run
        assert (out / (p.name.rsplit(".", 1)[0] + ".results.csv")).read_text() == track_text(p, ref), p.name
    assert not list(out.glob(".*.part"))


def test_logs_with_a_dbc_equal_replay(tmp_path):
    import can
    import cantools

    dbc = os.path.join(os.path.dirname(__file__), "data", "daq_rig.dbc")
    msg = cantools.database.load_file(dbc).get_message_by_name("DAQ_Accel")
    logs = []
    for k in range(2):
        sim = simulate("rig", duration=15.0, seed=7 + k, output="acceleration")
        path = tmp_path / f"run{k}.log"
        with can.Logger(str(path)) as log:
            for i, v in enumerate(sim.signal):
                log.on_message_received(can.Message(timestamp=i / 1000.0, arbitration_id=msg.frame_id,
                                                    is_extended_id=False,
                                                    data=msg.encode({"Counter": i % 256, "Range": 1, "Accel": float(v)})))
        logs.append(path)
    out = tmp_path / "out"
    src = ["--dbc", dbc, "--signal", "Accel"]
    assert main(["batch", *map(str, logs), *src, *OPTS, "--out-dir", str(out), "--workers", "2"]) == 0
    for path in logs:
        single = tmp_path / (path.name + ".replay.csv")
        assert main(["replay", str(path), *src, *OPTS, "--out", str(single)]) == 0
        assert (out / (path.stem + ".results.csv")).read_text() == single.read_text()


def test_the_same_tasks_on_a_local_dask_cluster(inputs, tmp_path):
    distributed = pytest.importorskip("distributed", reason="Dask distributed is not installed (pip install "
                                                            "'dask[distributed]', in the test extra)")
    d, paths, expected = inputs
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  host="127.0.0.1") as cluster:
        out = tmp_path / "out"
        assert main(["batch", str(d / "rec*"), *OPTS, "--out-dir", str(out), "--scheduler", cluster.scheduler_address]) == 0
    for p in paths:
        assert (out / (p.name.rsplit(".", 1)[0] + ".results.csv")).read_text() == expected[p.name]
    assert {r["result"] for r in read_summary(out).values()} == {"done"}


@pytest.mark.parametrize("case, message", [
    ("nomatch", "no file matches"),
    ("collision", "would both write"),
    ("settings", "holds results of other settings"),
    ("half-source", "--dbc and --signal go together"),
])
def test_bad_batches_are_one_line_and_exit_2(inputs, tmp_path, capsys, case, message):
    d, paths, _ = inputs
    out = tmp_path / "out"
    args = ["batch", str(paths[0]), *OPTS, "--out-dir", str(out)]
    if case == "nomatch":
        args[1] = str(d / "nothing*.csv")
    elif case == "collision":
        other = tmp_path / "x"
        other.mkdir()
        (other / paths[0].name).write_text(paths[0].read_text())
        args.insert(2, str(other / paths[0].name))
    elif case == "settings":
        assert main(args) == 0
        args[args.index("5")] = "6"
    elif case == "half-source":
        args += ["--signal", "Accel"]
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_mode_auto_finds_each_input_s_own_modes(tmp_path, capsys):
    """--mode auto in a batch: every input's modes are found in that input (rigs at 8, 12 and
    20 Hz, and a CAN log), each results file is byte for byte what `track --mode auto` (or
    `replay --mode auto`) writes for it, the summary's last estimates are near each rig's truth,
    and a rerun skips them all with the same summary."""
    import can
    import cantools

    d = tmp_path / "in"
    d.mkdir()
    truth = {}
    for k, f0 in enumerate((8.0, 12.0, 20.0)):
        sim = simulate("rig", duration=60.0, seed=40 + k, f0=f0)
        path = d / f"rig{k}.npy"
        np.save(path, sim.signal)
        truth[path.name] = float(sim.truth_freq[-1, 0])
    np.save(d / "rig_chain.npy", simulate("chain", seed=3).signal)  # five modes, 3.5-30 Hz, 120 s
    auto = ["--fs", "1000", "--mode", "auto", "--memory", "5"]
    out = tmp_path / "out"
    assert main(["batch", str(d / "rig*.npy"), *auto, "--out-dir", str(out), "--workers", "2"]) == 0
    summary = read_summary(out)
    for name, f_true in truth.items():
        single = tmp_path / (name + ".track.csv")
        assert main(["track", str(d / name), *auto, "--out", str(single)]) == 0
        assert (out / (name[:-4] + ".results.csv")).read_text() == single.read_text(), name
        row = summary[name]
        assert row["result"] == "done"
        assert abs(float(row["freq_hz_0"]) - f_true) < 0.02 * f_true, (name, row["freq_hz_0"], f_true)
        assert row["freq_hz_1"] == "" and row["valid_rows_4"] == ""  # one mode: the others' fields empty
    # the chain's five modes found: the summary's columns are for the input with the most modes,
    # each mode's last valid estimate as its results file holds it
    row, rows = summary["rig_chain.npy"], read_results(str(out / "rig_chain.results.csv"))
    assert sorted(set(rows["mode"].tolist())) == [0, 1, 2, 3, 4] and "freq_hz_5" not in row
    for m in range(5):
        mine = rows[(rows["mode"] == m) & ((rows["status"] & INVALID_MASK) == 0)]
        assert float(row[f"freq_hz_{m}"]) == mine["freq_hz"][-1] and int(row[f"valid_rows_{m}"]) == len(mine)
    first = (out / "summary.csv").read_text()
    assert main(["batch", str(d / "rig*.npy"), *auto, "--out-dir", str(out), "--workers", "1"]) == 0
    again = read_summary(out)
    assert {r["result"] for r in again.values()} == {"skipped"}

    def same_fields(rows):
        return {name: {k: v for k, v in r.items() if k not in ("seconds", "result", "samples")} for name, r in rows.items()}

    assert same_fields(again) == same_fields(read_summary_text(first))
    # the same settings but given frequencies: refused, not mixed
    assert main(["batch", str(d / "rig*.npy"), "--fs", "1000", "--mode", "8", "--memory", "5",
                 "--out-dir", str(out)]) == 2
    assert "holds results of other settings" in capsys.readouterr().err

    dbc = os.path.join(os.path.dirname(__file__), "data", "daq_rig.dbc")
    msg = cantools.database.load_file(dbc).get_message_by_name("DAQ_Accel")
    sim = simulate("rig", duration=60.0, seed=47, output="acceleration", f0=15.0)
    log_path = tmp_path / "run.log"
    with can.Logger(str(log_path)) as log:
        for i, v in enumerate(sim.signal):
            log.on_message_received(can.Message(timestamp=i / 1000.0, arbitration_id=msg.frame_id, is_extended_id=False,
                                                data=msg.encode({"Counter": i % 256, "Range": 1, "Accel": float(v)})))
    src = ["--dbc", dbc, "--signal", "Accel"]
    logs_out = tmp_path / "logs"
    assert main(["batch", str(log_path), *src, *auto, "--out-dir", str(logs_out), "--workers", "1"]) == 0
    single = tmp_path / "run.replay.csv"
    assert main(["replay", str(log_path), *src, *auto, "--out", str(single)]) == 0
    assert (logs_out / "run.results.csv").read_text() == single.read_text()
    assert abs(float(read_summary(logs_out)["run.log"]["freq_hz_0"]) - 15.0) < 0.3


def read_summary_text(text):
    return {os.path.basename(r["input"]): r for r in csv.DictReader(text.splitlines())}
