"""The ``track`` command line contract: input forms, output columns, bad input."""

import os
import subprocess
import sys

import numpy as np
import pytest

from gateway.cli import main
from gateway.results import RESULT_COLUMNS, read_results

from conftest import mode_response

HEADER = "time_s,mode,freq_hz,damping,freq_sigma_hz,damping_sigma,wavelet_freq_hz"
FS = 1000.0


@pytest.fixture(scope="module")
def signal():
    a = mode_response(30000, FS, 10.0, 0.02, seed=11)
    b = mode_response(30000, FS, 31.0, 0.01, seed=12)
    return a / a.std() + b / b.std()


def write_csv(path, x, header=True):
    with open(path, "w") as fh:
        if header:
            fh.write("acceleration\n")
        fh.write("\n".join(repr(float(v)) for v in x) + "\n")


def test_output_contract(tmp_path, signal, capsys):
    src = tmp_path / "in.csv"
    write_csv(src, signal)
    out = tmp_path / "out.csv"
    rc = main(["track", str(src), "--fs", "1000", "--mode", "10", "--mode", "31", "--memory", "5",
               "--out", str(out), "--plot", str(tmp_path / "p.png")])
    assert rc == 0
    lines = out.read_text().splitlines()
    assert lines[0].split(",")[:7] == HEADER.split(",")
    assert lines[0] == HEADER + ",status"
    rows = read_results(str(out))
    assert set(rows["mode"]) == {0, 1}
    assert np.all(np.diff(rows["time_s"]) >= 0)  # time order
    for mode, f0 in ((0, 10.0), (1, 31.0)):
        r = rows[rows["mode"] == mode]
        d = int(np.floor(FS / (8 * f0) + 0.5))  # decimation: 8 samples per period, rounded half up
        # one row per estimate: the d-th, 2d-th, ... input sample; time = newest sample used
        assert len(r) == len(signal) // d
        np.testing.assert_allclose(r["time_s"], (np.arange(1, len(r) + 1) * d - 1) / FS, atol=1e-9)
        ok = (r["status"] & 0x1DF) == 0
        assert abs(np.median(r["freq_hz"][ok]) - f0) < 0.02 * f0
    assert (tmp_path / "p.png").stat().st_size > 10000
    assert "mode 1: f = " in capsys.readouterr().out


def test_input_forms_agree(tmp_path, signal):
    x = signal[:12000]
    write_csv(tmp_path / "h.csv", x, header=True)
    write_csv(tmp_path / "n.csv", x, header=False)
    np.save(tmp_path / "a.npy", x)
    outs = []
    for name in ("h.csv", "n.csv", "a.npy"):
        out = tmp_path / f"{name}.out.csv"
        assert main(["track", str(tmp_path / name), "--fs", "1000", "--mode", "10", "--out", str(out)]) == 0
        outs.append(out.read_text())
    # stdin, through the installed entry point
    out = tmp_path / "stdin.out.csv"
    proc = subprocess.run([sys.executable, "-m", "gateway", "track", "-", "--fs", "1000", "--mode", "10",
                           "--out", str(out)], input=(tmp_path / "h.csv").read_text(), text=True,
                          capture_output=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    outs.append(out.read_text())
    assert all(o == outs[0] for o in outs)


def test_engines_agree(tmp_path, signal):
    x = signal[:15000]
    np.save(tmp_path / "a.npy", x)
    rows = []
    for engine in ("c", "numpy"):
        out = tmp_path / f"{engine}.csv"
        assert main(["track", str(tmp_path / "a.npy"), "--fs", "1000", "--mode", "10", "--memory", "3",
                     "--engine", engine, "--out", str(out)]) == 0
        rows.append(read_results(str(out)))
    for name in RESULT_COLUMNS:
        np.testing.assert_allclose(rows[0][name], rows[1][name], rtol=1e-9)


def bad_cases(tmp_path, signal):
    good = tmp_path / "good.csv"
    write_csv(good, signal[:20000])
    nan = tmp_path / "nan.csv"
    x = signal[:20000].copy()
    x[500] = np.nan
    write_csv(nan, x)
    empty = tmp_path / "empty.csv"
    empty.write_text("response\n")
    short = tmp_path / "short.csv"
    write_csv(short, signal[:300])
    two = tmp_path / "two.csv"
    two.write_text("a,b\n1,2\n3,4\n")
    text = tmp_path / "text.csv"
    text.write_text("x\n1.0\nabc\n")
    g = str(good)
    return {
        "nan": [str(nan), "--fs", "1000", "--mode", "10"],
        "empty": [str(empty), "--fs", "1000", "--mode", "10"],
        "short": [str(short), "--fs", "1000", "--mode", "10"],
        "two-columns": [str(two), "--fs", "1000", "--mode", "10"],
        "not-a-number": [str(text), "--fs", "1000", "--mode", "10"],
        "missing": [str(tmp_path / "nope.csv"), "--fs", "1000", "--mode", "10"],
        "mode-zero": [g, "--fs", "1000", "--mode", "0"],
        "mode-negative": [g, "--fs", "1000", "--mode", "-5"],
        "mode-nyquist": [g, "--fs", "1000", "--mode", "500"],
        "mode-above-nyquist": [g, "--fs", "1000", "--mode", "10", "--mode", "700"],
        "memory-zero": [g, "--fs", "1000", "--mode", "10", "--memory", "0"],
        "memory-negative": [g, "--fs", "1000", "--mode", "10", "--memory", "-1"],
        "cycles-zero": [g, "--fs", "1000", "--mode", "10", "--cycles", "0"],
        "tolerance": [g, "--fs", "1000", "--mode", "10", "--tolerance", "1.5"],
        "fs-zero": [g, "--fs", "0", "--mode", "10"],
        "mode-too-low-for-taps": [g, "--fs", "1000", "--mode", "0.01"],
    }


BAD_CASES = ["nan", "empty", "short", "two-columns", "not-a-number", "missing", "mode-zero",
             "mode-negative", "mode-nyquist", "mode-above-nyquist", "memory-zero", "memory-negative",
             "cycles-zero", "tolerance", "fs-zero", "mode-too-low-for-taps"]


@pytest.mark.parametrize("case", BAD_CASES)
def test_bad_input_one_line_exit_2_no_output(tmp_path, signal, capsys, case):
    args = bad_cases(tmp_path, signal)[case]
    out = tmp_path / "out.csv"
    before = set(os.listdir(tmp_path))
    rc = main(["track", *args, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and "error" in err[0]
    assert not out.exists()
    assert set(os.listdir(tmp_path)) == before  # no temporary file left behind
