"""Several channels of one input (``track --channel``, ``batch --channel``): each tracked
independently with the same modes. The oracle for each channel is ``track`` on a file holding
that channel alone; a single channel keeps today's header, several add a ``channel`` column."""

from __future__ import annotations

import numpy as np
import pytest

from firmware_sim.plants import simulate
from gateway.cli import main

OPTS = ["--fs", "1000", "--mode", "10", "--memory", "5"]
HEADER = "time_s,mode,freq_hz,damping,freq_sigma_hz,damping_sigma,wavelet_freq_hz,status"


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    d = tmp_path_factory.mktemp("channels")
    a = simulate("rig", duration=20.0, seed=1).signal
    b = simulate("rig", duration=20.0, seed=2).signal
    np.savetxt(d / "multi.csv", np.column_stack([a, b, a + b]), delimiter=",", header="left,right,sum",
               comments="", fmt="%.17g")
    np.save(d / "multi.npy", np.column_stack([a, b]))
    single = {}
    for name, x in (("left", a), ("right", b)):
        np.savetxt(d / f"{name}.csv", x, header=name, comments="", fmt="%.17g")
        out = d / f"{name}.track.csv"
        assert main(["track", str(d / f"{name}.csv"), *OPTS, "--out", str(out)]) == 0
        single[name] = out.read_text().splitlines()
    return d, single


def split_by_channel(lines):
    assert lines[0] == HEADER + ",channel"
    out = {}
    for line in lines[1:]:
        body, channel = line.rsplit(",", 1)
        out.setdefault(channel, []).append(body)
    return out


@pytest.mark.parametrize("suffix, chans, names", [(".csv", ["left", "right"], ["left", "right"]),
                                                   (".csv", ["0", "right"], ["left", "right"]),
                                                   (".npy", ["0", "1"], ["0", "1"])])
def test_each_channel_is_tracked_as_if_alone(recording, tmp_path, suffix, chans, names):
    d, single = recording
    out = tmp_path / "out.csv"
    args = ["track", str(d / f"multi{suffix}"), *OPTS, "--out", str(out)]
    for c in chans:
        args += ["--channel", c]
    assert main(args) == 0
    lines = out.read_text().splitlines()
    parts = split_by_channel(lines)
    assert list(parts) == names
    for name, oracle in zip(names, ("left", "right")):
        assert parts[name] == single[oracle][1:]
    times = [float(x.split(",")[0]) for x in lines[1:]]
    assert times == sorted(times)  # time order, then channel, then mode


def test_one_named_channel_keeps_the_single_channel_file(recording, tmp_path):
    d, single = recording
    out = tmp_path / "out.csv"
    assert main(["track", str(d / "multi.csv"), *OPTS, "--channel", "right", "--out", str(out)]) == 0
    assert out.read_text().splitlines() == single["right"]


@pytest.mark.parametrize("args, message", [
    (["--channel", "nope"], "multi.csv has the channels left, right, sum"),
    ([], "expected one numeric column"),
    (["--channel", "left", "--channel", "right", "--plot", "p.png"], "--plot draws one channel"),
])
def test_bad_channel_choices_are_one_line_and_exit_2(recording, tmp_path, capsys, args, message):
    d, _ = recording
    out = tmp_path / "out.csv"
    fixed = [a if a != "p.png" else str(tmp_path / "p.png") for a in args]
    assert main(["track", str(d / "multi.csv"), *OPTS, *fixed, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_batch_tracks_the_same_channels(recording, tmp_path):
    d, single = recording
    out = tmp_path / "batch"
    assert main(["batch", str(d / "multi.csv"), *OPTS, "--channel", "left", "--channel", "right",
                 "--out-dir", str(out), "--workers", "1"]) == 0
    parts = split_by_channel((out / "multi.results.csv").read_text().splitlines())
    assert parts["left"] == single["left"][1:] and parts["right"] == single["right"][1:]
    head = (out / "summary.csv").read_text().splitlines()[0].split(",")
    assert "freq_hz_0_0" in head and "freq_hz_1_0" in head
    # a rerun skips it and summarises the same from the file
    first = (out / "summary.csv").read_text().splitlines()[1].split(",")
    assert main(["batch", str(d / "multi.csv"), *OPTS, "--channel", "left", "--channel", "right",
                 "--out-dir", str(out), "--workers", "1"]) == 0
    again = (out / "summary.csv").read_text().splitlines()[1].split(",")
    assert again[2] == "skipped" and again[7:] == first[7:]
