"""``modal-gateway demo`` (the main job) on its default flight-test scenario: the HIL loop's
results and plot, then the flutter monitor's rows, report and plot; the simulated wing's
exact flutter speed is the oracle for the monitor's printed errors."""

from __future__ import annotations

import csv
import re

from firmware_sim.plants import wing
from gateway.cli import main
from gateway.flutter import FLUTTER_COLUMNS


def test_demo_flies_the_test_points_and_reports_the_predicted_flutter_speed(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out), "--duration", "210"])  # 30 s dwells
    assert rc in (0, 3)
    text = capsys.readouterr().out
    for name in ("results.csv", "plot.png", "flutter.csv", "flutter.png"):
        assert (out / name).stat().st_size > 0, name
    vf = wing.flutter_point()[0]
    assert f"true flutter speed {vf:.1f} m/s" in text
    with open(out / "flutter.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0].keys()) == FLUTTER_COLUMNS
    points = sorted({round(float(r["airspeed_m_s"]), 1) for r in rows})  # the last dwell runs into the ramp
    assert points == [140.0, 150.0, 160.0, 170.0, 175.0, 178.0]
    # each printed prediction's error is the one of its row against the true flutter speed
    for r in rows:
        if r["flutter_speed_m_s"]:
            err = 100 * (float(r["flutter_speed_m_s"]) - vf) / vf
            assert f"{r['method']} {float(r['flutter_speed_m_s']):.1f} m/s ({err:+.1f} %" in text
    assert re.search(r"first zw warning: (at \d+\.\d m/s|none)", text)
