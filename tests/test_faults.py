"""Fault-injection matrix over the in-process HIL loop (firmware_sim.fault_matrix).

Each cell injects one kind of fault between accelerator and gateway for 10 s of stream time
and asserts: the gateway does not crash and emits no NaN; the decoder's E2E counters equal
the Profile 11 prediction from the FaultyBus log (every corrupted or masqueraded frame a
WRONG_CRC, duplicates REPEATED, losses OK_SOME_LOST with their count or WRONG_SEQUENCE when
the counter jumped too far); every instant the gateway had no fresh sample for is flagged
invalid (and published without VALID); and two memory lengths after the faults every valid
estimate is within 1 % (frequency) and 0.5 pp (damping) of the clean run's. Cells that
cannot lose a sample (duplicates, masquerade, error frames, a pause) must reproduce the
clean results exactly. scripts/fault_matrix.py prints the table. Every cell runs twice: with
classic FilteredSample frames (one output each) and with FilteredSampleFD frames (13 outputs
each, the faults then hitting those), where the node pairs and bridges outputs in its FD window.
"""

from __future__ import annotations

import numpy as np
import pytest

from firmware_sim import fault_matrix as fm
from gateway.config import NODE_INVALID_MASK, STATUS_BITS
from gateway.protocol.codec import load_database

from hil_common import assert_loop_matches_offline

#: The cells of each frame kind (their own objects: run_cell fills in their frame windows).
CELLS = {fd: {c.name: c for c in fm.cells()} for fd in (False, True)}


@pytest.fixture(scope="module")
def results():
    return {}


def _run(results, name, fd=False):
    if (name, fd) not in results:
        results[name, fd] = fm.run_cell(CELLS[fd][name], fd=fd)
    return results[name, fd]


PARAMS = [(name, fd) for fd in (False, True) for name in CELLS[fd]]


@pytest.mark.virtual
@pytest.mark.parametrize("name,fd", PARAMS, ids=[f"{n}-{'fd' if fd else 'classic'}" for n, fd in PARAMS])
def test_fault_cell(results, name, fd):
    r = _run(results, name, fd)
    assert not r.error, r.error
    assert r.stats.configured  # the start-up handshake, before the faults
    assert not r.nan
    rows = r.rows
    assert len(rows) > 0
    # E2E counters: exactly what the injected faults predict.
    assert r.e2e_match, (r.e2e, r.expected_e2e, r.injected)
    inj = r.injected
    # A masqueraded frame (its ID's last bit flipped) under an ID of the DBC fails that
    # message's CRC; under one the DBC does not have (FilteredSampleFD 0x210 -> 0x211) it is
    # an unknown ID, as an error frame is.
    known = {m.frame_id for m in load_database().messages}
    stray = sum(1 for m in r.received if not m.is_error_frame and m.arbitration_id not in known)
    # CRC-8 0x1D over 80 bits catches every 1- and 2-bit error; 3+ bits escape ~0.5 %
    # (computed by the model above; none in this seed's 2..4-bit cell).
    assert r.e2e["wrong_crc"] == inj.get("corrupted", 0) + inj.get("masqueraded", 0) - stray
    assert r.e2e["repeated"] == inj.get("duplicated", 0)
    assert r.stats.error_frames == inj.get("error_frames", 0)
    assert r.frame_errors.get("unknown_id", 0) == inj.get("error_frames", 0) + stray
    # Never NaN; times increase per mode (also across a resync).
    assert np.all(np.diff(rows["time_s"]) > 0)
    # No fresh sample -> invalid, and published without VALID.
    bridged = (rows["status"] & STATUS_BITS["bridged"]) != 0
    assert bridged.sum() == r.stats.samples_bridged
    invalid = (rows["status"] & NODE_INVALID_MASK) != 0
    assert np.all(invalid[bridged])
    assert r.published_invalid == invalid.sum() + r.stats.stale_events
    # Recovered: within tolerance of the clean run two memory lengths after the faults.
    assert r.max_df <= fm.FREQ_TOL and r.max_dz <= fm.DAMPING_TOL, (r.max_df, r.max_dz)
    if r.stats.resyncs == 0:
        assert len(rows) == r.instants  # every instant has a row: measured or bridged
    if r.cell.identical:
        assert_loop_matches_offline(rows, r.clean)


@pytest.mark.virtual
def test_loss_is_bridged_or_resynchronised(results):
    lossy = _run(results, "loss 20 %")
    assert lossy.stats.samples_bridged > 0 and lossy.stats.resyncs == 0
    assert lossy.e2e["ok_some_lost"] > 0 and lossy.e2e["wrong_sequence"] > 0
    long_burst = _run(results, "burst 100 (resync)")
    assert long_burst.stats.resyncs == 1
    assert ((long_burst.rows["status"] & STATUS_BITS["resync"]) != 0).sum() == 1


@pytest.mark.virtual
def test_stale_sender_is_flagged(results):
    r = _run(results, "stale 3 s")
    assert r.stats.stale_events == 1 and r.e2e["no_new_data"] >= 1


@pytest.mark.virtual
@pytest.mark.parametrize("fd", [False, True], ids=["classic", "fd"])
def test_restarted_accelerator_resynchronises(results, fd):
    r = _run(results, "accelerator restart", fd)
    assert not r.error and not r.nan and r.e2e_match
    assert r.stats.resyncs == 1
    rows = r.rows
    # The restarted stream's first filtered frame is WRONG_SEQUENCE (its counter starts afresh)
    # but intact, and used: every instant has a row (before, that frame was dropped: one row,
    # or 13 with FD frames, and the rows after it as many instants behind the stream).
    assert r.e2e["wrong_sequence"] >= 1
    assert len(rows) == r.instants
    resync = np.flatnonzero(rows["status"] & STATUS_BITS["resync"])
    assert len(resync) == 1
    # The new estimator warms up (invalid) before it reports again.
    assert rows["status"][resync[0]] & STATUS_BITS["warmup"]
    # Times continue: the row after the restart is one decimated period after the last one.
    t = rows["time_s"]
    d = fm.simulate()[1][0].decimation / fm.FS
    assert abs(t[resync[0]] - t[resync[0] - 1] - d) < 1e-9


def test_faulty_bus_counts_exactly():
    import can

    from firmware_sim.faulty_bus import FaultConfig, FaultyBus

    a = can.Bus(interface="virtual", channel="faulty-bus-unit")
    b = can.Bus(interface="virtual", channel="faulty-bus-unit")
    cfg = FaultConfig(drop_rate=0.1, duplicate_rate=0.1, reorder_rate=0.1, bitflip_rate=0.1,
                      masquerade_rate=0.05, delay_rate=0.05, delay_s=0.01, error_frame_rate=0.02,
                      burst_at=(500,), burst_length=50)
    fb = FaultyBus(b, rx=cfg, seed=3, record=True)
    try:
        for i in range(1000):
            payload = (i * 0x9E3779B97F4A7C15 % 2**64).to_bytes(8, "little")  # far apart: a flip is unique
            a.send(can.Message(arbitration_id=0x200, data=payload, is_extended_id=False))
        got = []
        while (m := fb.recv(0.2)) is not None:
            got.append(m)
    finally:
        fb.shutdown()
        a.shutdown()
    st = fb.stats["rx"]
    assert st["burst_dropped"] == 50
    assert len(got) == 1000 - st["dropped"] - st["burst_dropped"] + st["masqueraded"] \
        + st["duplicated"] + st["error_frames"]
    assert sum(m.is_error_frame for m in got) == st["error_frames"]
    assert sum(m.arbitration_id == 0x201 for m in got) == st["masqueraded"]
    originals = {bytes(m.data) for m in fb.rx.offered_log}
    corrupted = [m for m in got if not m.is_error_frame and bytes(m.data) not in originals]
    assert len(corrupted) == st["corrupted"]


def test_run_reports_the_instants_it_predicted_and_the_outputs_it_did_not_use(monkeypatch, tmp_path, capsys):
    """`run` says what the bus cost: lost instants predicted, resyncs, outputs not used (late
    or repeated, and new-filter outputs no transition took), and nothing of it on a clean run."""
    import gateway.node
    from gateway.cli import main
    from gateway.node import GatewayNode, GatewayStats

    got = {}

    class Probe(GatewayNode):
        def run(self, *args, **kwargs):
            return got["stats"]

    monkeypatch.setattr(gateway.node, "GatewayNode", Probe)
    args = ["run", "--bus", "virtual:test-fault-report", "--mode", "10", "--fs", "1000"]
    got["stats"] = GatewayStats(samples_bridged=26, gaps=2, resyncs=1, late_samples=3, pending_unused=4,
                                end_of_stream=True)
    assert main(args + ["--out", str(tmp_path / "lossy.csv")]) == 0
    out = capsys.readouterr()
    assert ("gateway: 26 lost instants predicted in 2 gaps, 1 resyncs; not used: 3 repeated or overtaken "
            "outputs, 4 new-filter outputs no transition took") in out.out + out.err
    got["stats"] = GatewayStats(end_of_stream=True)
    assert main(args + ["--out", str(tmp_path / "clean.csv")]) == 0
    out = capsys.readouterr()
    assert "lost instants predicted" not in out.out + out.err
