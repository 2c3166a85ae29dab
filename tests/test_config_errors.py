"""Configuration errors of the bus commands (run, emulate, demo): one clear line, exit status 2.

(``track`` is covered by tests/test_cli_track.py.) The DBC is built into the package
(gateway/protocol/modal_gateway.dbc) and no command takes another one, so "a DBC without
the signal" cannot be given on the command line; message_specs() checks the built-in file's
E2E layout at import.
"""

from __future__ import annotations

import pytest

from gateway.cli import main

CASES = [
    ("run", ["--bus", "virtual:cfg-err", "--out", "{tmp}/o.csv", "--mode", "600"], "Nyquist"),
    ("run", ["--bus", "virtual:cfg-err", "--out", "{tmp}/o.csv", "--mode", "10", "--memory", "0"], "memory"),
    ("run", ["--bus", "virtual:cfg-err", "--out", "{tmp}/o.csv", "--mode", "10", "--memory", "0.001"], "memory"),
    ("run", ["--bus", "virtual:cfg-err", "--out", "{tmp}/o.csv", "--mode", "10", "--cycles", "0"], "cycles"),
    ("run", ["--bus", "nosuch:x", "--out", "{tmp}/o.csv", "--mode", "10"], "unknown CAN interface"),
    ("run", ["--bus", "virtual:cfg-err", "--out", "{tmp}/o.csv", "--mode", "10", "--publish-every", "0"],
     "publish-every"),
    ("bench-gateway", ["--publish-every", "0"], "publish-every"),
    ("run", ["--bus", "virtual", "--out", "{tmp}/o.csv", "--mode", "10"], "INTERFACE:CHANNEL"),
    ("run", ["--bus", "socketcan:no-such-can9", "--out", "{tmp}/o.csv", "--mode", "10"], "cannot open"),
    ("run", ["--bus", "virtual:cfg-err", "--out", "{tmp}/o.csv", "--fs", "1e12", "--mode", "1e-3"], "too low"),
    ("emulate", ["--bus", "virtual:cfg-err", "--scenario", "rig", "--mode", "600"], "fs/2"),
    ("emulate", ["--bus", "virtual:cfg-err", "--scenario", "rig", "--cycles", "0"], "cycles"),
    ("emulate", ["--bus", "nosuch:x", "--scenario", "rig"], "unknown CAN interface"),
    ("emulate", ["--bus", "virtual:cfg-err", "--input", "{tmp}/empty.npy", "--fs", "1000", "--mode", "10"], "cannot read"),
    ("emulate", ["--bus", "virtual:cfg-err", "--input", "{tmp}/x.csv", "--mode", "10"], "--fs"),
    ("demo", ["--bus", "nosuch:x", "--duration", "1"], "unknown CAN interface"),
    ("demo", ["--duration", "0", "--out", "{tmp}/demo"], "duration"),
]


@pytest.mark.parametrize("command,args,words", CASES, ids=[f"{c}-{w}" for c, _, w in CASES])
def test_config_error_is_one_line_exit_2(tmp_path, capsys, command, args, words):
    (tmp_path / "empty.npy").write_bytes(b"")
    (tmp_path / "x.csv").write_text("1\n2\n")
    argv = [command] + [a.replace("{tmp}", str(tmp_path)) for a in args]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"modal-gateway {command}: error: ") and words in err, err
