"""Every command keeps its promise on bad input, bad options and bad output paths.

A table of cases, each run in a fresh directory of inputs: the exit status, one line on
stderr (``modal-gateway CMD: error: ...``) when it fails, and the file system before and
after: no file created, changed or removed other than the promised output (checked by
content, type, permission bits and link target of everything in the directory).
"""

from __future__ import annotations

import hashlib
import os
import re
import shlex
import shutil
import stat

import can
import cantools
import numpy as np
import pytest

from conftest import mode_response
from gateway.cli import main

HERE = os.path.dirname(os.path.abspath(__file__))
RIG_DBC = os.path.join(HERE, "data", "daq_rig.dbc")
FS = 1000.0
IS_ROOT = os.geteuid() == 0

DUP_DBC = """VERSION ""

NS_ :

BS_:

BU_: DAQ

BO_ 291 DAQ_Accel: 4 DAQ
 SG_ Accel : 16|16@1- (0.005,0) [-163.84|163.835] "m/s^2" Vector__XXX

BO_ 291 DAQ_Other: 4 DAQ
 SG_ Other : 16|16@1- (0.005,0) [-163.84|163.835] "m/s^2" Vector__XXX
"""


# ----------------------------------------------------------------------------- the inputs
@pytest.fixture(scope="module")
def template(tmp_path_factory):
    """A directory of inputs, good and bad; each case gets a copy."""
    d = tmp_path_factory.mktemp("inputs")
    x = mode_response(12000, FS, 10.0, 0.02, seed=3)
    x = x / x.std()
    (d / "v.csv").write_text("acc\n" + "\n".join(repr(float(v)) for v in x) + "\n")
    np.save(d / "v.npy", x)
    np.save(d / "c.npy", x.astype(np.complex128))
    np.save(d / "two.npy", np.column_stack([x, x, x]))
    lines = [repr(float(v)) for v in x[:50]]
    lines[6] = "nan"
    (d / "nan.csv").write_text("acc\n" + "\n".join(lines) + "\n")
    (d / "text.csv").write_text("acc\nhello\nworld\n")
    (d / "empty.csv").write_text("")
    (d / "short.csv").write_text("\n".join(repr(float(v)) for v in x[:100]) + "\n")
    (d / "zeros.csv").write_text("\n".join(["0.0"] * 12000) + "\n")
    (d / "bin.dat").write_bytes(bytes(range(256)) * 4)
    t = np.arange(12000) / FS
    truth = np.column_stack([t, np.full_like(t, 10.0), np.full_like(t, 0.02)])
    np.savetxt(d / "truth.csv", truth, delimiter=",", header="time_s,freq_hz_0,damping_0", comments="")
    (d / "badtruth.csv").write_text("a,b\n1,2\n")
    (d / "prev.csv").write_text("old results\n")
    os.chmod(d / "prev.csv", 0o644)
    (d / "target.csv").write_text("link target\n")
    os.symlink("target.csv", d / "link.csv")
    os.symlink("v.csv", d / "vlink.csv")
    os.link(d / "v.csv", d / "vhard.csv")
    (d / "sub").mkdir()
    shutil.copy(RIG_DBC, d / "rig.dbc")
    (d / "dup.dbc").write_text(DUP_DBC)
    (d / "bad.dbc").write_text("BO_ this is not a DBC\n")
    db = cantools.database.load_file(RIG_DBC)
    msg = db.get_message_by_name("DAQ_Accel")
    frames = [can.Message(timestamp=k / FS, arbitration_id=msg.frame_id, is_extended_id=False,
                          data=msg.encode({"Counter": k % 256, "Range": 1, "Accel": float(np.clip(v, -100, 100))}))
              for k, v in enumerate(x)]
    for ext in ("asc", "blf", "log", "trc", "csv"):
        path = d / f"log.{ext}"
        with can.Logger(str(path)) as logger:
            for m in frames:
                logger.on_message_received(m)
        data = path.read_bytes()
        cut = len(data) // 2
        if ext == "log":  # a cut at a line end cannot be told from a shorter log: cut mid-line
            cut = data.index(b"\n", cut) - 3
        (d / f"trunc.{ext}").write_bytes(data[:cut])
    return d


@pytest.fixture
def workdir(template, tmp_path, monkeypatch):
    d = tmp_path / "w"
    shutil.copytree(template, d, symlinks=True)
    # copytree copies a hard link as a second file: make it a hard link of v.csv again
    os.unlink(d / "vhard.csv")
    os.link(d / "v.csv", d / "vhard.csv")
    monkeypatch.chdir(d)
    return d


def snapshot(root) -> dict:
    """Everything under ``root``: type, permission bits, and content hash or link target."""
    out = {}
    for base, dirs, files in os.walk(root):
        for name in dirs + files:
            p = os.path.join(base, name)
            rel = os.path.relpath(p, root)
            st = os.lstat(p)
            if stat.S_ISLNK(st.st_mode):
                out[rel] = ("link", os.readlink(p))
            elif stat.S_ISDIR(st.st_mode):
                out[rel] = ("dir", stat.S_IMODE(st.st_mode))
            else:
                with open(p, "rb") as fh:
                    out[rel] = ("file", stat.S_IMODE(st.st_mode), hashlib.sha1(fh.read()).hexdigest())
    return out


# ----------------------------------------------------------------------------- the table
T = "track v.csv --fs 1000 --mode 10 --memory 2"
R = "run --bus virtual:bad-paths-run --mode 10"
D = "daq --bus virtual:bad-paths-daq --dbc rig.dbc --signal Accel --fs 1000 --mode 10 --memory 2"
P = "--dbc rig.dbc --signal Accel --fs 1000 --mode 10 --memory 2"
BG = "bench-gateway --no-virtual"
ERR = r"modal-gateway \S+: error: "

#: (argv, exit status, stderr regex (after "modal-gateway CMD: error: ") or None, files that may
#: change). An empty change set: nothing in the directory may change.
CASES = [
    # track: outputs
    (f"{T} --out o.csv", 0, None, {"o.csv"}),
    (f"{T} --out v.csv", 2, r"--out v.csv is the input v.csv", set()),
    (f"{T} --out ./v.csv", 2, r"is the input", set()),
    (f"{T} --out sub/../v.csv", 2, r"is the input", set()),
    (f"{T} --out vlink.csv", 2, r"is the input", set()),
    (f"{T} --out vhard.csv", 2, r"is the input", set()),
    ("track v.npy --fs 1000 --mode 10 --memory 2 --out v.npy", 2, r"is the input", set()),
    (f"{T} --out sub", 2, r"--out sub is a directory", set()),
    (f"{T} --out sub/", 2, r"is a directory", set()),
    (f"{T} --out .", 2, r"is a directory", set()),
    ([*shlex.split(T), "--out", ""], 2, r"--out is empty", set()),
    (f"{T} --out /proc/o.csv", 2, r"--out /proc/o.csv: cannot create a file", set()),
    (f"{T} --out nodir/o.csv", 2, r"directory nodir does not exist", set()),
    (f"{T} --out prev.csv", 0, None, {"prev.csv"}),
    (f"{T} --out link.csv", 0, None, {"target.csv"}),
    (f"{T} --out /dev/null", 0, None, set()),
    (f"{T} --out -", 0, None, set()),
    (f"{T} --out /dev/stdout", 0, None, set()),
    # track: --plot and --truth are checked before anything is written
    (f"{T} --out o.csv --plot nodir/p.png", 2, r"--plot nodir/p.png: directory nodir does not exist", set()),
    (f"{T} --out o.csv --plot p.csv", 2, r"--plot p.csv: give an image file name", set()),
    (f"{T} --out o.csv --plot p", 2, r"give an image file name", set()),
    (f"{T} --out o.csv --plot v.csv", 2, r"is the input", set()),
    (f"{T} --out o.png --plot o.png", 2, r"--plot o.png is the same file as --out", set()),
    (f"{T} --out o.csv --plot sub", 2, r"is a directory", set()),
    (f"{T} --out o.csv --plot p.png", 0, None, {"o.csv", "p.png"}),
    (f"{T} --out o.csv --plot p.svg --truth truth.csv", 0, None, {"o.csv", "p.svg"}),
    (f"{T} --out o.csv --plot p.png --truth missing.csv", 2, r"cannot read truth file missing.csv", set()),
    (f"{T} --out o.csv --plot p.png --truth bin.dat", 2, r"truth file bin.dat", set()),
    (f"{T} --out o.csv --plot p.png --truth badtruth.csv", 2, r"truth file badtruth.csv: expected columns", set()),
    (f"{T} --out o.csv --truth badtruth.csv", 2, r"expected columns", set()),
    (f"{T} --out truth.csv --truth truth.csv", 2, r"is the input", set()),
    # track: inputs
    ("track nan.csv --fs 1000 --mode 10 --out o.csv", 2, r"nan.csv:8: sample 7 is not finite \(nan\)", set()),
    ("track text.csv --fs 1000 --mode 10 --out o.csv", 2, r"text.csv:2: not a number: .hello.", set()),
    ("track empty.csv --fs 1000 --mode 10 --out o.csv", 2, r"no samples", set()),
    ("track bin.dat --fs 1000 --mode 10 --out o.csv", 2, r"cannot read bin.dat", set()),
    ("track c.npy --fs 1000 --mode 10 --out o.csv", 2, r"c.npy: complex samples", set()),
    ("track two.npy --fs 1000 --mode 10 --out o.csv", 2, r"expected a 1-D numeric array", set()),
    ("track missing.csv --fs 1000 --mode 10 --out o.csv", 2, r"cannot read missing.csv", set()),
    ("track sub --fs 1000 --mode 10 --out o.csv", 2, r"cannot read sub", set()),
    ("track short.csv --fs 1000 --mode 10 --out o.csv", 2, r"signal too short: 100 samples", set()),
    # track: no valid estimate is said, with its own exit status
    ("track zeros.csv --fs 1000 --mode 10 --memory 2 --out o.csv", 3, None, {"o.csv"}),
    # track: every numeric option
    (f"{T} --fs 0 --out o.csv", 2, r"--fs must be a positive finite number, got 0$", set()),
    (f"{T} --fs -5 --out o.csv", 2, r"--fs must be a positive finite number, got -5$", set()),
    (f"{T} --fs nan --out o.csv", 2, r"--fs must be a positive finite number, got nan$", set()),
    (f"{T} --fs inf --out o.csv", 2, r"--fs must be a positive finite number, got inf$", set()),
    ("track v.csv --fs 1000 --mode 600 --out o.csv", 2, r"--mode 600 Hz is not below the Nyquist frequency 500 Hz",
     set()),
    ("track v.csv --fs 1000 --mode 500 --out o.csv", 2, r"not below the Nyquist", set()),
    ("track v.csv --fs 1000 --mode 0 --out o.csv", 2, r"--mode must be a positive finite number, got 0$", set()),
    ("track v.csv --fs 1000 --mode -1 --out o.csv", 2, r"--mode must be a positive finite number, got -1$", set()),
    ("track v.csv --fs 1000 --mode nan --out o.csv", 2, r"--mode must be a positive finite number, got nan$", set()),
    ("track v.csv --fs 1000 --mode 0.0001 --out o.csv", 2, r"--mode 0.0001 Hz is too low for --memory 20 s", set()),
    (f"{T} --memory 0 --out o.csv", 2, r"--memory must be a positive finite number, got 0$", set()),
    (f"{T} --memory -1 --out o.csv", 2, r"--memory must be a positive finite number, got -1$", set()),
    (f"{T} --memory nan --out o.csv", 2, r"--memory must be a positive finite number, got nan$", set()),
    (f"{T} --memory inf --out o.csv", 2, r"--memory must be a positive finite number, got inf$", set()),
    (f"{T} --cycles 0 --out o.csv", 2, r"--cycles must be a positive finite number, got 0$", set()),
    (f"{T} --cycles nan --out o.csv", 2, r"--cycles must be a positive finite number", set()),
    (f"{T} --tolerance 0 --out o.csv", 2, r"--tolerance must be in \(0, 1\), got 0$", set()),
    (f"{T} --tolerance 1.5 --out o.csv", 2, r"--tolerance must be in \(0, 1\), got 1.5$", set()),
    (f"{T} --tolerance nan --out o.csv", 2, r"--tolerance must be in \(0, 1\), got nan$", set()),
    (f"{T} --min-retune -1 --out o.csv", 2, r"--min-retune must be >= 0 s, got -1$", set()),
    (f"{T} --min-retune nan --out o.csv", 2, r"--min-retune must be >= 0 s, got nan$", set()),
    (f"{T} --samples-per-period 1 --out o.csv", 2, r"--samples-per-period must be in \[2.5, 32\], got 1$", set()),
    (f"{T} --samples-per-period 100 --out o.csv", 2, r"--samples-per-period must be in", set()),
    # simulate
    ("simulate rig --duration 1e12 --out s.csv", 2, r"--duration 1e\+12 s at 1000 Hz: 1e\+15 samples need", set()),
    ("simulate rig --duration 0 --out s.csv", 2, r"--duration must be a positive finite number, got 0$", set()),
    ("simulate rig --duration nan --out s.csv", 2, r"--duration must be a positive finite number, got nan$", set()),
    ("simulate rig --duration -1 --out s.csv", 2, r"--duration must be a positive", set()),
    ("simulate rig --fs 0 --out s.csv", 2, r"--fs must be a positive finite number, got 0$", set()),
    ("simulate rig --fs nan --out s.csv", 2, r"--fs must be a positive", set()),
    ("simulate rig --fs 1e9 --duration 1e6 --out s.csv", 2, r"samples need", set()),
    ("simulate rig --noise -1 --out s.csv", 2, r"--noise must be a finite number >= 0, got -1$", set()),
    ("simulate rig --noise nan --out s.csv", 2, r"--noise must be a finite number >= 0", set()),
    ("simulate nope --out s.csv", 2, r"unknown scenario 'nope'", set()),
    ("simulate rig --duration 2 --out sub", 2, r"--out sub is a directory", set()),
    ("simulate rig --duration 2 --out -", 2, r"--out -: needs a file name", set()),
    ("simulate rig --duration 2 --out nodir/s.csv", 2, r"directory nodir does not exist", set()),
    ("simulate rig --duration 2 --out /proc/s.csv", 2, r"cannot create a file", set()),
    ("simulate rig --duration 2 --out s.csv", 0, None, {"s.csv", "s.truth.csv"}),
    # bench
    ("bench --seconds nan", 2, r"--seconds must be a positive finite number, got nan$", set()),
    ("bench --seconds inf", 2, r"--seconds must be a positive finite number, got inf$", set()),
    ("bench --seconds 0", 2, r"--seconds must be a positive finite number, got 0$", set()),
    ("bench --seconds -1", 2, r"--seconds must be a positive", set()),
    ("bench --seconds 1e12", 2, r"--seconds 1e\+12 at --fs 1000: 1e\+15 samples need", set()),
    ("bench --repeats 0", 2, r"--repeats must be at least 1, got 0$", set()),
    ("bench --repeats -3", 2, r"--repeats must be at least 1, got -3$", set()),
    ("bench --fs 0", 2, r"--fs must be a positive", set()),
    ("bench --mode 600", 2, r"--mode 600 Hz is not below the Nyquist frequency 500 Hz", set()),
    ("bench --mode nan", 2, r"--mode must be a positive", set()),
    # bench-gateway
    (f"{BG} --seconds nan", 2, r"--seconds must be a positive finite number, got nan$", set()),
    (f"{BG} --seconds 0", 2, r"--seconds must be a positive", set()),
    (f"{BG} --seconds 1e12", 2, r"samples need", set()),
    (f"{BG} --repeats 0", 2, r"--repeats must be at least 1, got 0$", set()),
    (f"{BG} --rate 0", 2, r"--rate must be a positive finite number, got 0$", set()),
    (f"{BG} --rate nan", 2, r"--rate must be a positive", set()),
    (f"{BG} --publish-every 0", 2, r"--publish-every must be at least 1, got 0$", set()),
    (f"{BG} --rx-queue 0", 2, r"--rx-queue must be at least 1", set()),
    (f"{BG} --timeout 0", 2, r"--timeout must be a positive", set()),
    (f"{BG} --fs nan", 2, r"--fs must be a positive", set()),
    (f"{BG} --top 0", 2, r"--top must be at least 1", set()),
    # run: options and outputs, all refused before the bus is opened
    (f"{R} --idle-timeout nan --out r.csv", 2, r"--idle-timeout must be a positive finite number, got nan$", set()),
    (f"{R} --idle-timeout 0 --out r.csv", 2, r"--idle-timeout must be a positive", set()),
    (f"{R} --idle-timeout -1 --out r.csv", 2, r"--idle-timeout must be a positive", set()),
    (f"{R} --reconnect-timeout -5 --out r.csv", 2, r"--reconnect-timeout must be a finite number >= 0, got -5$",
     set()),
    (f"{R} --reconnect-timeout nan --out r.csv", 2, r"--reconnect-timeout must be a finite number >= 0", set()),
    (f"{R} --bitrate -1 --out r.csv", 2, r"--bitrate must be a positive finite number, got -1$", set()),
    (f"{R} --bitrate 0 --out r.csv", 2, r"--bitrate must be a positive", set()),
    (f"{R} --publish-every 0 --out r.csv", 2, r"--publish-every must be at least 1, got 0$", set()),
    (f"{R} --mode 600 --out r.csv", 2, r"--mode 600 Hz is not below the Nyquist", set()),
    (f"{R} --out sub", 2, r"--out sub is a directory", set()),
    ([*shlex.split(R), "--out", ""], 2, r"--out is empty", set()),
    (f"{R} --out nodir/r.csv", 2, r"directory nodir does not exist", set()),
    (f"{R} --out /proc/r.csv", 2, r"cannot create a file", set()),
    (f"{R} --rotate 5 --out r.csv", 2, r"--rotate '5': give a size or an age with its unit", set()),
    (f"{R} --rotate 1kB --out r.csv", 2, r"--rotate 1kB: parts of at least 4096 bytes", set()),
    (f"{R} --rotate 0.5s --out r.csv", 2, r"--rotate 0.5s: parts of at least 1 s", set()),
    (f"{R} --rotate 1h --out -", 2, r"--rotate needs a file for --out", set()),
    ("run --bus nope:x --mode 10 --out r.csv", 2, r"unknown CAN interface 'nope'", set()),
    # run --mode auto: a scan that cannot be done is refused before the bus is opened
    ("run --bus nope:x --mode auto --band 0.2:40 --acquire-seconds 60 --out r.csv", 2,
     r"--band: the scan of 60 s reaches down to 1.91 Hz, not 0.2 Hz", set()),
    ("run --bus nope:x --mode auto --band 5:450 --out r.csv", 2, r"--band: the scan covers up to 400 Hz", set()),
    ("run --bus nope:x --mode auto --acquire-seconds 900 --out r.csv", 2, r"--acquire-seconds must be in", set()),
    ("run --bus nope:x --mode auto --mode 10 --out r.csv", 2, r"--mode auto finds every mode itself", set()),
    ("run --bus nope:x --mode 10 --band 1:40 --out r.csv", 2, r"--modes, --band and --acquire-seconds go with", set()),
    (f"{R} --idle-timeout 1 --out prev.csv", 2, r"nothing was written \(prev.csv unchanged\)", set()),
    # daq
    (f"{D} --idle-timeout nan --out r.csv", 2, r"--idle-timeout must be a positive finite number, got nan$", set()),
    (f"{D} --idle-timeout 0 --out r.csv", 2, r"--idle-timeout must be a positive", set()),
    (f"{D} --max-seconds 0 --out r.csv", 2, r"--max-seconds must be a positive", set()),
    (f"{D} --max-seconds nan --out r.csv", 2, r"--max-seconds must be a positive", set()),
    (f"{D} --bitrate -1 --out r.csv", 2, r"--bitrate must be a positive", set()),
    (f"{D} --reconnect-timeout -1 --out r.csv", 2, r"--reconnect-timeout must be a finite number >= 0, got -1$",
     set()),
    (f"{D} --out rig.dbc", 2, r"--out rig.dbc is the input rig.dbc", set()),
    (f"{D} --out sub", 2, r"is a directory", set()),
    (f"{D} --rotate 10 --out r.csv", 2, r"--rotate '10'", set()),
    ("daq --bus virtual:bad-paths-daq --dbc dup.dbc --signal Accel --fs 1000 --mode 10 --out r.csv", 2,
     r"DBC dup.dbc: messages DAQ_Accel and DAQ_Other have the same frame ID 0x123", set()),
    ("daq --bus virtual:bad-paths-daq --dbc bad.dbc --signal Accel --fs 1000 --mode 10 --out r.csv", 2,
     r"cannot read DBC bad.dbc", set()),
    ("daq --bus virtual:bad-paths-daq --dbc missing.dbc --signal Accel --fs 1000 --mode 10 --out r.csv", 2,
     r"DBC file not found: missing.dbc", set()),
    ("daq --bus virtual:bad-paths-daq --dbc rig.dbc --signal Nope --fs 1000 --mode 10 --out r.csv", 2,
     r"Nope", set()),
    (f"{D} --idle-timeout 0.5 --out prev.csv", 2, r"no frame carrying DAQ_Accel.Accel for 0.5 s; nothing written",
     set()),
    # replay: outputs and every log format, complete and cut short
    (f"replay log.asc {P} --out o.csv", 0, None, {"o.csv"}),
    (f"replay log.asc {P} --out log.asc", 2, r"--out log.asc is the input log.asc", set()),
    (f"replay log.asc {P} --out rig.dbc", 2, r"--out rig.dbc is the input rig.dbc", set()),
    (f"replay log.asc {P} --out sub", 2, r"is a directory", set()),
    (f"replay log.asc {P} --out -", 0, None, set()),
    (f"replay log.asc {P} --out /proc/o.csv", 2, r"cannot create a file", set()),
    (f"replay log.blf {P} --out o.csv", 0, None, {"o.csv"}),
    (f"replay log.log {P} --out o.csv", 0, None, {"o.csv"}),
    (f"replay log.trc {P} --out o.csv", 0, None, {"o.csv"}),
    (f"replay log.csv {P} --out o.csv", 0, None, {"o.csv"}),
    (f"replay trunc.asc {P} --out o.csv", 2, r"log trunc.asc is truncated", set()),
    (f"replay trunc.blf {P} --out o.csv", 2, r"log trunc.blf is truncated: \d+ bytes of the \d+ its header declares",
     set()),
    (f"replay trunc.log {P} --out o.csv", 2, r"log trunc.log is truncated: its last line is incomplete", set()),
    (f"replay trunc.trc {P} --out o.csv", 2, r"log trunc.trc is truncated", set()),
    (f"replay trunc.csv {P} --out o.csv", 2, r"log trunc.csv is truncated", set()),
    (f"replay missing.asc {P} --out o.csv", 2, r"log file not found: missing.asc", set()),
    (f"replay empty.csv {P} --out o.csv", 2, r"log empty.csv is empty", set()),
    ("replay log.asc --dbc dup.dbc --signal Accel --fs 1000 --mode 10 --out o.csv", 2,
     r"have the same frame ID", set()),
    (f"replay log.asc {P} --fs nan --out o.csv", 2, r"--fs must be a positive finite rate, got nan$", set()),
    # emulate: every numeric option, refused before the bus is opened
    ("emulate --bus virtual:bad-paths-em --scenario rig --max-ahead -1", 2, r"--max-ahead must be at least 0, got -1$",
     set()),
    ("emulate --bus virtual:bad-paths-em --input v.csv --fs 0", 2, r"--fs must be a positive finite number, got 0$",
     set()),
    ("emulate --bus virtual:bad-paths-em --input v.csv --fs nan", 2, r"--fs must be a positive", set()),
    ("emulate --bus virtual:bad-paths-em --input v.csv --fs 1000 --mode 600", 2,
     r"--mode 600 Hz is not below the Nyquist frequency 500 Hz", set()),
    ("emulate --bus virtual:bad-paths-em --input v.csv --fs 1000 --mode -1", 2, r"--mode must be a positive", set()),
    ("emulate --bus virtual:bad-paths-em --scenario rig --cycles 0", 2, r"--cycles must be a positive", set()),
    ("emulate --bus virtual:bad-paths-em --scenario rig --duration nan", 2, r"--duration must be a positive", set()),
    ("emulate --bus virtual:bad-paths-em --scenario rig --samples-per-period 1", 2,
     r"--samples-per-period must be in \[2.5, 32\], got 1$", set()),
    ("emulate --serve-slcan --scenario rig --open-timeout 0", 2, r"--open-timeout must be a positive", set()),
    ("emulate --bus virtual:bad-paths-em --input v.csv --fs 1000 --configure-timeout 0", 2,
     r"--configure-timeout must be a positive", set()),
    ("emulate --bus virtual:bad-paths-em --input c.npy --fs 1000 --mode 10", 2, r"c.npy: complex samples", set()),
    # demo
    ("demo --out v.csv", 2, r"--out v.csv exists and is not a directory", set()),
    ("demo --out /proc/x", 2, r"--out /proc/x: cannot make the directory", set()),
    ([ "demo", "--out", ""], 2, r"--out is empty", set()),
    ("demo --bus nope:x --scenario rig --duration 2 --out dd", 2, r"unknown CAN interface 'nope'", set()),
    ("demo --duration 0 --out dd", 2, r"--duration must be a positive finite number, got 0$", set()),
    ("demo --duration nan --out dd", 2, r"--duration must be a positive", set()),
    ("demo --scenario rig --duration 0.3 --out dd", 3, None, {"dd", "dd/results.csv", "dd/plot.png"}),
]


def _argv(case):
    return list(case) if isinstance(case, list) else shlex.split(case)


def _id(case):
    argv = _argv(case[0])
    return " ".join(a if a else "''" for a in argv)[:90]


@pytest.mark.parametrize("argv,rc,err,changes", CASES, ids=[_id(c) for c in CASES])
def test_command_keeps_its_promise(workdir, capsys, argv, rc, err, changes):
    if "/proc/" in " ".join(_argv(argv)) and not os.path.isdir("/proc"):
        pytest.skip("no /proc on this system: the unwritable-location cases use it")
    before = snapshot(workdir)
    try:
        got = main(_argv(argv))
    except SystemExit as exc:  # argparse's own errors
        got = exc.code
    out, stderr = capsys.readouterr()
    after = snapshot(workdir)
    assert "Traceback" not in stderr
    assert got == rc, f"exit {got}, stderr: {stderr}"
    if rc == 2:
        lines = [line for line in stderr.splitlines() if line.strip()]
        assert len(lines) == 1, f"expected one line on stderr, got: {stderr!r}"
        assert re.match(ERR, lines[0]), lines[0]
        assert re.search(err, lines[0]), lines[0]
        assert "np.float64" not in lines[0]
    changed = {k for k in set(before) | set(after) if before.get(k) != after.get(k)}
    assert changed <= set(changes), f"unexpected changes: {sorted(changed - set(changes))}"
    for name in changes:
        assert name in after, f"{name} was not written"


def test_the_table_is_large_enough():
    assert len(CASES) >= 100


# ----------------------------------------------------------------------------- what it writes
def test_replacing_keeps_the_mode_and_the_symlink(workdir, capsys):
    os.chmod("prev.csv", 0o640)
    assert main(shlex.split(f"{T} --out prev.csv")) == 0
    assert stat.S_IMODE(os.stat("prev.csv").st_mode) == 0o640
    assert open("prev.csv").readline().startswith("time_s,")
    assert main(shlex.split(f"{T} --out link.csv")) == 0
    assert os.path.islink("link.csv") and os.readlink("link.csv") == "target.csv"
    assert open("target.csv").read() == open("prev.csv").read()


def test_a_new_file_gets_the_users_umask(workdir, capsys):
    old = os.umask(0o027)
    try:
        assert main(shlex.split(f"{T} --out new.csv")) == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat("new.csv").st_mode) == 0o640


def test_standard_output_gets_the_rows_and_stderr_the_summary(workdir, capsys):
    assert main(shlex.split(f"{T} --out -")) == 0
    out, err = capsys.readouterr()
    assert out.startswith("time_s,mode,freq_hz")
    assert len(out.splitlines()) > 100
    assert "wrote" in err and "standard output" in err
    assert main(shlex.split(f"{T} --out o.csv")) == 0
    assert open("o.csv").read() == out


def test_a_fifo_is_written_into_not_replaced(workdir, capsys):
    import threading

    os.mkfifo("pipe")
    got = []
    reader = threading.Thread(target=lambda: got.append(open("pipe").read()), daemon=True)
    reader.start()
    assert main(shlex.split(f"{T} --out pipe")) == 0
    reader.join(timeout=30)
    assert stat.S_ISFIFO(os.lstat("pipe").st_mode)
    assert got and got[0].startswith("time_s,")
    assert main(shlex.split(f"{T} --out o.csv")) == 0
    assert open("o.csv").read() == got[0]


def test_no_valid_estimate_is_said(workdir, capsys):
    assert main(shlex.split("track zeros.csv --fs 1000 --mode 10 --memory 2 --out o.csv")) == 3
    out = capsys.readouterr().out
    assert "mode 0: no valid estimate (" in out
    assert "f = 10.0000 Hz" not in out  # the warm-up placeholder is not shown as a result
