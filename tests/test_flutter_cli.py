"""``modal-gateway flutter``: the monitor on a flight-test sequence (``simulate flutter-steps``).

The oracle is the wing's linear model: its exact modal parameters (the truth file), given to
the monitor as if tracked with small sigmas, and its flutter speed found by root-finding on the
eigenvalues (``meta['flutter_speed_m_s']``). That tests the monitor (test points, margin,
extrapolation, levels, output), not the estimator; how well the tracked flap mode serves it is
the open part of the flutter issue.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest

from firmware_sim.plants import simulate
from gateway.cli import main
from gateway.results import ROW_DTYPE
from gateway.sinks import CsvSink
from gateway import output

pytest.importorskip("gateway._mgw_kernel", reason="the C kernel is not built")

HEADER = ("time_s,airspeed_m_s,method,margin,margin_sigma,flutter_speed_m_s,flutter_speed_lo_m_s,"
          "flutter_speed_hi_m_s,level")


def write_truth_run(sim, directory, every=40, rel_sigma_f=1e-3, sigma_z=1e-3):
    """(results.csv, airspeed.csv) of ``sim``: the exact modal parameters as result rows."""
    t = sim.time()[::every]
    parts = []
    for m in range(sim.n_modes):
        r = np.zeros(len(t), dtype=ROW_DTYPE)
        r["time_s"], r["mode"] = t, m
        r["freq_hz"], r["damping"] = sim.truth_freq[::every, m], sim.truth_damping[::every, m]
        r["freq_sigma_hz"], r["damping_sigma"] = rel_sigma_f * r["freq_hz"], sigma_z
        r["wavelet_freq_hz"] = r["freq_hz"]
        parts.append(r)
    rows = np.concatenate(parts)
    rows = rows[np.lexsort((rows["mode"], rows["time_s"]))]
    results = directory / "results.csv"
    sink = CsvSink(output.resolve(str(results)))
    sink.write_rows(rows)
    sink.commit()
    air = directory / "airspeed.csv"
    np.savetxt(air, np.column_stack([sim.time(), sim.extra["airspeed_m_s"]]), delimiter=",", fmt="%.17g",
               header="time_s,airspeed_m_s", comments="")
    return results, air


def read_rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def wing_steps():
    return simulate("flutter-steps", seed=1)


@pytest.mark.parametrize("variant", ["default", "hump"])
def test_the_margin_predicts_the_flutter_speed_of_the_wing_model(tmp_path, variant, capsys):
    if variant == "default":
        sim = simulate("flutter-steps", seed=1)
    else:  # strip-theory variant: a hump mode, 154.35 m/s
        sim = simulate("flutter-steps", seed=1, pitch_stiffness_factor=0.5,
                       test_points=(110.0, 120.0, 130.0, 138.0, 144.0, 148.0), v_end=158.0)
    vf = sim.meta["flutter_speed_m_s"]
    results, air = write_truth_run(sim, tmp_path)
    out = tmp_path / "flutter.csv"
    assert main(["flutter", str(results), "--airspeed", str(air), "--out", str(out)]) == 0
    assert out.read_text().splitlines()[0] == HEADER
    rows = read_rows(out)
    assert [r["method"] for r in rows] == ["zw", "damping"] * 6
    zw = [r for r in rows if r["method"] == "zw"]
    assert [float(r["airspeed_m_s"]) for r in zw[:5]] == list(sim.meta["test_points_m_s"][:5])
    assert all(r["flutter_speed_m_s"] == "" for r in zw[:2])  # fewer than three points
    for r in zw[2:]:
        speed, lo, hi = (float(r[k]) for k in ("flutter_speed_m_s", "flutter_speed_lo_m_s", "flutter_speed_hi_m_s"))
        assert speed == pytest.approx(vf, rel=0.005)  # the margin is quadratic in q for a binary wing
        assert lo <= vf <= hi
    levels = [r["level"] for r in zw]
    first = levels.index("warning")
    assert float(zw[first]["airspeed_m_s"]) >= 0.85 * vf  # no false warning below 0.85 V_F
    assert set(levels[first:]) == {"warning"}
    text = capsys.readouterr().out
    assert "zw: flutter speed" in text
    # one line per test point: its airspeed, the margin with its sigma (and their ratio), each
    # method's prediction and level, as in the CSV
    lines = [line for line in text.splitlines() if line.startswith("  ") and " m/s (t = " in line]
    assert len(lines) == len(zw)
    for line, r in zip(lines, zw):
        f, s_ = float(r["margin"]), float(r["margin_sigma"])
        assert line.startswith(f"  {float(r['airspeed_m_s']):g} m/s (t = {float(r['time_s']):g} s): "
                               f"margin {f:.4g} +- {s_:.2g} ({100 * s_ / abs(f):.0f} %);")
        assert line.endswith(f"[{next(d['level'] for d in rows if d['method'] == 'damping' and d['time_s'] == r['time_s'])}]")
        assert f"zw {'no prediction' if r['flutter_speed_m_s'] == '' else format(float(r['flutter_speed_m_s']), '.1f')}" in line


def test_each_row_uses_only_the_data_up_to_its_time(tmp_path, wing_steps):
    results, air = write_truth_run(wing_steps, tmp_path)
    full = tmp_path / "full.csv"
    assert main(["flutter", str(results), "--airspeed", str(air), "--out", str(full)]) == 0
    rows = read_rows(full)
    # the run cut just after the fourth test point: the same first rows
    cut_at = float(rows[6]["time_s"]) + 1.0
    lines = results.read_text().splitlines()
    kept = [lines[0]] + [x for x in lines[1:] if float(x.split(",")[0]) <= cut_at]
    short = tmp_path / "short.csv"
    short.write_text("\n".join(kept) + "\n")
    part = tmp_path / "part.csv"
    assert main(["flutter", str(short), "--airspeed", str(air), "--out", str(part)]) == 0
    assert read_rows(part) == rows[:8]


def test_dynamic_pressure_is_read_with_the_density(tmp_path, wing_steps):
    results, air = write_truth_run(wing_steps, tmp_path)
    t, v = np.loadtxt(air, delimiter=",", skiprows=1, unpack=True)
    q_file = tmp_path / "q.csv"
    np.savetxt(q_file, np.column_stack([t, 0.5 * 0.9 * v ** 2]), delimiter=",", fmt="%.17g",
               header="time_s,dynamic_pressure_pa", comments="")
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["flutter", str(results), "--airspeed", str(air), "--out", str(a), "--density", "0.9"]) == 0
    assert main(["flutter", str(results), "--airspeed", str(q_file), "--out", str(b), "--density", "0.9"]) == 0
    ra, rb = read_rows(a), read_rows(b)
    for x, y in zip(ra, rb):
        assert float(x["airspeed_m_s"]) == pytest.approx(float(y["airspeed_m_s"]), rel=1e-12)
        if x["flutter_speed_m_s"]:
            assert float(x["flutter_speed_m_s"]) == pytest.approx(float(y["flutter_speed_m_s"]), rel=1e-9)


def _bad_air(tmp_path, kind, air):
    t, v = np.loadtxt(air, delimiter=",", skiprows=1, unpack=True)
    path = tmp_path / f"air-{kind}.csv"
    if kind == "short":
        t, v = t[: len(t) // 2], v[: len(v) // 2]
    elif kind == "backwards":
        t = t.copy()
        t[100] = t[99]
    np.savetxt(path, np.column_stack([t, v]), delimiter=",", fmt="%.17g", header="time_s,airspeed_m_s",
               comments="")
    return path


@pytest.mark.parametrize("case, message", [
    ("short", "--airspeed covers"),
    ("backwards", "line 102: time does not increase"),
    ("pair", "--pair: mode 2 was not tracked"),
    ("few", "2 test points"),
    ("header", "the header must name time_s"),
])
def test_bad_input_is_one_line_exit_2_and_no_output(tmp_path, wing_steps, capsys, case, message):
    results, air = write_truth_run(wing_steps, tmp_path)
    args = [str(results), "--airspeed", str(air)]
    if case in ("short", "backwards"):
        args[2] = str(_bad_air(tmp_path, case, air))
    elif case == "pair":
        args += ["--pair", "0,2"]
    elif case == "few":
        args += ["--dwell", "39"]  # only the dwells of 40 s count, and the last is cut by the ramp
        lines = results.read_text().splitlines()
        (tmp_path / "few.csv").write_text("\n".join([lines[0]] + [x for x in lines[1:]
                                                                   if float(x.split(",")[0]) < 100]) + "\n")
        args[0] = str(tmp_path / "few.csv")
    elif case == "header":
        bad = tmp_path / "noheader.csv"
        bad.write_text("t,v\n0,1\n1,1\n")
        args[2] = str(bad)
    out = tmp_path / "flutter.csv"
    assert main(["flutter", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_the_plot_is_drawn_before_anything_is_written(tmp_path, wing_steps, capsys):
    results, air = write_truth_run(wing_steps, tmp_path)
    out, png = tmp_path / "flutter.csv", tmp_path / "flutter.png"
    assert main(["flutter", str(results), "--airspeed", str(air), "--out", str(out), "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.exists()
    same = tmp_path / "same.png"
    for bad, message, target in ((str(tmp_path / "f.txt"), "give an image file name", tmp_path / "other.csv"),
                                 (str(same), "same file as --out", same)):
        capsys.readouterr()
        assert main(["flutter", str(results), "--airspeed", str(air), "--out", str(target), "--plot", bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err
        assert not target.exists()


def test_two_channels_give_each_mode_the_channel_with_the_smaller_damping_sigma(tmp_path, wing_steps, capsys):
    """Results of two sensors (a ``channel`` column, as ``track --channel A --channel B`` writes
    them): each channel has one mode exact (small sigmas) and the other 5 pp off with a large
    damping sigma; the monitor takes the exact one of each, so its rows are those of the exact
    single-channel run."""
    exact, air = write_truth_run(wing_steps, tmp_path)
    rows = read_rows(exact)
    with open(tmp_path / "two.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(rows[0].keys()) + ["channel"])
        for name, good in (("le", "0"), ("te", "1")):
            for r in rows:
                r = dict(r)
                if r["mode"] != good:
                    r["damping"] = repr(float(r["damping"]) + 0.05)
                    r["damping_sigma"] = "0.1"
                w.writerow(list(r.values()) + [name])
    assert main(["flutter", str(exact), "--airspeed", str(air), "--out", str(tmp_path / "one.csv")]) == 0
    assert main(["flutter", str(tmp_path / "two.csv"), "--airspeed", str(air), "--out", str(tmp_path / "fl.csv")]) == 0
    capsys.readouterr()
    assert read_rows(tmp_path / "fl.csv") == read_rows(tmp_path / "one.csv")
    assert len(read_rows(tmp_path / "fl.csv")) == 12
