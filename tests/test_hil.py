"""Hardware-in-the-loop: the accelerator emulator and the gateway over real python-can buses.

Each bus has its marker. The loop must reproduce the offline ``track`` results within the
payload quantisation (see hil_common) and lose no frame.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import threading

import numpy as np
import pytest

from firmware_sim import scenarios
from firmware_sim.hil_loop import run_loop
from gateway.config import TrackerConfig
from gateway.kernel import ModeEstimator
from gateway.protocol import Decoder, message_specs
from gateway.results import merge, read_results

from hil_common import LOCKSTEP, assert_loop_matches_offline, offline_rows, run_pair

#: Resolution of TuneRequest.FreqHz (the DBC's factor).
TUNE_FREQ_STEP = message_specs()["TuneRequest"].message.get_signal_by_name("FreqHz").scale
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def scenario(name="rig-ramp", seconds=60.0):
    sc, sim, f0s = scenarios.simulate(name, duration=seconds)
    configs = [TrackerConfig(fs=sim.fs, f0=f0, memory=sc.memory, cycles=sc.cycles) for f0 in f0s]
    return sim, f0s, configs


@pytest.mark.virtual
@pytest.mark.parametrize("name", ["rig-ramp", "flutter"])
def test_virtual_loop_matches_offline(name):
    sim, f0s, configs = scenario(name, 60.0 if name == "rig-ramp" else 120.0)
    node, accel = run_loop(f"virtual:hil-{name}-{os.getpid()}", sim.signal, sim.fs, configs)
    offline = offline_rows(sim.signal, sim.fs, configs)
    assert_loop_matches_offline(merge([node.rows()]), offline)
    e2e = node.stats.e2e
    assert e2e["lost"] == 0 and e2e["errors"] == 0 and e2e["ok"] == node.stats.frames
    if name == "rig-ramp":
        assert node.stats.retunes >= 2
        assert node.stats.retunes == accel.stats.tunes_applied + accel.stats.rescans_moved


@pytest.mark.virtual
@pytest.mark.parametrize("seed,fd", [(0, False), (1, True)])
def test_virtual_loop_reacquires_by_the_accelerators_scan_as_offline(seed, fd):
    """Jumps of 30-60 % every 1-2 s: the node's re-acquisitions ask the accelerator's scan of
    its raw input (RescanRequest), which moves the filter at once and sends its history; the
    rows are the offline tracker's, which scans its own raw input (hil_common, after_scans).
    Without the scan (``--no-rescan`` offline) the centres are elsewhere: the scan decides."""
    from dataclasses import replace

    from firmware_sim.plants import simulate

    sim = simulate("rig-jumps", duration=20.0, seed=seed)
    config = TrackerConfig(fs=sim.fs, f0=26.0, memory=0.25, cycles=3.0)
    node, accel = run_loop(f"virtual:hil-rescan-{seed}-{os.getpid()}", sim.signal, sim.fs, [config], fd=fd)
    loop = merge([node.rows()])
    assert_loop_matches_offline(loop, offline_rows(sim.signal, sim.fs, [config]), after_scans=True)
    assert accel.stats.rescans_moved >= 5 and node.stats.transitions_lost == 0
    assert node.stats.e2e["lost"] == 0 and node.stats.e2e["errors"] == 0
    guide = offline_rows(sim.signal, sim.fs, [replace(config, rescan=False)])
    assert np.abs(loop["wavelet_freq_hz"] - guide["wavelet_freq_hz"]).max() > 1.0


@pytest.mark.virtual
@pytest.mark.parametrize("answer", ["refused", "silent"])
def test_an_accelerator_that_does_not_scan_gets_the_ordinary_retune(monkeypatch, answer):
    """An accelerator that refuses RescanRequests (or, an older one, ignores them): each
    re-acquisition falls back on the ordinary TuneRequest to the guide's frequency (at once,
    or after the request's retries), and the mode is still followed across the jumps."""
    from firmware_sim.accelerator import AcceleratorNode
    from firmware_sim.plants import simulate
    from gateway.protocol import RescanOutcome

    def refuse(self, signals):
        if answer == "refused":
            self.bus.send(self.encoder.rescan_result(int(signals["Mode"]), int(signals["RequestId"]),
                                                     RescanOutcome.REFUSED, float(signals["FreqHz"])))

    monkeypatch.setattr(AcceleratorNode, "_on_rescan_request", refuse)
    sim = simulate("rig-jumps", duration=12.0, seed=0)
    config = TrackerConfig(fs=sim.fs, f0=26.0, memory=0.25, cycles=3.0)
    node, accel = run_loop(f"virtual:hil-norescan-{answer}-{os.getpid()}", sim.signal, sim.fs, [config])
    s = node.stats
    assert s.rescan_requests >= 3 and s.rescan_fallbacks == s.rescan_requests and s.rescans_kept == 0
    assert s.tune_retries == (0 if answer == "refused" else 3 * s.rescan_requests)
    assert accel.stats.tunes_applied >= s.rescan_fallbacks and s.transitions_lost == 0
    loop = merge([node.rows()])
    truth = np.interp(loop["time_s"], sim.time(), sim.truth_freq[:, 0])
    error = np.median(np.abs(loop["wavelet_freq_hz"] / truth - 1))
    # a refusal retunes at once; silence costs the request's four ack timeouts (100 instants,
    # 0.48 s here) per re-acquisition, a good part of a 1-2 s dwell
    assert error < (0.1 if answer == "refused" else 0.4)


def _lossy_rig_jumps(sim_seed, bus_seed, max_ahead, fd=False):
    """rig-jumps (26 Hz start, 0.25 s memory) through the accelerator node and the gateway node
    on a virtual bus that loses 5 % of the gateway's frames both ways; (rows, gateway stats,
    accelerator node, simulation)."""
    import can

    from firmware_sim.accelerator import Accelerator, AcceleratorNode, signal_blocks
    from firmware_sim.faulty_bus import FaultConfig, FaultyBus
    from firmware_sim.plants import simulate
    from gateway.node import GatewayNode

    sim = simulate("rig-jumps", duration=20.0, seed=sim_seed)
    config = TrackerConfig(fs=sim.fs, f0=26.0, memory=0.25, cycles=3.0)
    channel = f"hil-lossy-{max_ahead}-{fd}-{os.getpid()}"
    bus_accel = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    inner = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    bus = FaultyBus(inner, rx=FaultConfig(drop_rate=0.05), tx=FaultConfig(drop_rate=0.05), seed=bus_seed)
    accel = AcceleratorNode(bus_accel, Accelerator(sim.fs, [26.0]), source=signal_blocks(sim.signal, config.decimation),
                            max_ahead=max_ahead, ahead_timeout=0.05, fd=fd)
    thread = threading.Thread(target=accel.run, daemon=True)
    node = GatewayNode(bus, [config], idle_timeout=5.0)
    try:
        thread.start()
        node.run(max_seconds=120.0)
        thread.join(timeout=30.0)
    finally:
        accel.stop()
        bus.shutdown()
        bus_accel.shutdown()
    return merge([node.rows()]), node.stats, accel, sim


def _centre_error(rows, sim):
    truth = np.interp(rows["time_s"], sim.time(), sim.truth_freq[:, 0])
    return np.median(np.abs(rows["wavelet_freq_hz"] / truth - 1))


@pytest.mark.virtual
def test_reacquisitions_on_a_lossy_bus_lose_no_instant_and_keep_the_mode():
    """rig-jumps with 5 % of the frames lost both ways (RescanRequests, RescanResults, TuneAcks,
    pending and history outputs among them): the gateway gives a row for every decimated
    instant the accelerator sent (bridged or measured), its transitions complete in step with
    the accelerator's, and it follows the jumps."""
    rows, s, accel, sim = _lossy_rig_jumps(3, 5, max_ahead=0)
    # a row for every instant the accelerator sent, in order
    assert len(rows) == accel._sent_instants[0] and np.all(np.diff(rows["time_s"]) > 0)
    assert np.all(np.isfinite(rows["freq_hz"])) and s.samples_bridged > 100
    # lost outputs during a transition are predicted, so node and accelerator swap together:
    # the requests are answered and complete (before: 3 of 584 retunes, 503 abandoned)
    assert s.rescan_requests >= 5 and accel.stats.rescans_moved >= 5
    assert s.tunes_abandoned <= 1 and s.transitions_lost <= 2 and accel.stats.tunes_rejected <= 1
    assert _centre_error(rows, sim) < 0.05


@pytest.mark.virtual
@pytest.mark.parametrize("fd", [False, True])
def test_reacquisitions_on_a_lossy_bus_with_the_accelerator_streaming_ahead(fd):
    """rig-jumps with 5 % of the frames lost both ways and the accelerator 20 instants ahead of
    the gateway (not lockstep): resent requests get their first answer again (not rejected as
    busy), a history whose first frame is lost is placed by its TuneAck, one that never comes
    ends in a late swap on the new filter's outputs, and FD outputs pair across frames: no
    transition is lost (before these, 1-5 per seed of 6 with FD), and the filter follows."""
    rows, s, accel, sim = _lossy_rig_jumps(0, 0, max_ahead=20, fd=fd)
    # every instant but a lost tail (no later output to bridge it from), in order
    assert accel._sent_instants[0] - 26 <= len(rows) <= accel._sent_instants[0]
    assert np.all(np.diff(rows["time_s"]) > 0) and s.samples_bridged > 100
    assert s.rescan_requests >= 5 and accel.stats.rescans_moved >= 5
    assert s.transitions_lost == 0 and accel.stats.tunes_rejected <= 1
    assert _centre_error(rows, sim) < 0.05


@pytest.mark.virtual
def test_virtual_loop_with_fd_frames_matches_offline():
    """FilteredSampleFD frames (one per filter) reproduce the classic-frame loop."""
    sim, f0s, configs = scenario("rig-ramp", 50.0)
    node, accel = run_loop(f"virtual:hil-fd-{os.getpid()}", sim.signal, sim.fs, configs, fd=True)
    assert_loop_matches_offline(merge([node.rows()]), offline_rows(sim.signal, sim.fs, configs))
    assert node.stats.retunes >= 1 and node.stats.e2e["lost"] == 0 and node.stats.transitions_lost == 0


@pytest.mark.virtual
def test_fd_loop_with_the_accelerator_streaming_ahead_completes_its_transitions():
    """Not in lockstep (as on a real bus), the accelerator fills each FilteredSampleFD frame
    with 13 outputs of one filter, so during a transition an instant's active and pending
    outputs come up to a frame apart, in either order: the node pairs them, and its retunes
    complete as the accelerator's do (before: 1 of 357 requests completed on this run, 169
    transitions lost)."""
    sim, f0s, configs = scenario("rig-ramp", 100.0)
    # 20 instants ahead: every FD frame full (13 outputs), the TuneAck within the gateway's
    # 25-instant timeout (an accelerator further ahead than the timeout gets resends)
    node, accel = run_loop(f"virtual:hil-fd-ahead-{os.getpid()}", sim.signal, sim.fs, configs, fd=True,
                           max_ahead=20)
    rows = merge([node.rows()])
    s = node.stats
    assert len(rows) == accel._sent_instants[0] and s.e2e["lost"] == 0
    assert s.transitions_lost == 0 and s.tunes_abandoned == 0 and s.retunes >= 5
    assert s.retunes == accel.stats.tunes_applied + accel.stats.rescans_moved
    truth = np.interp(rows["time_s"], sim.time(), sim.truth_freq[:, 0])
    assert np.median(np.abs(rows["wavelet_freq_hz"] / truth - 1)) < 0.05


@pytest.mark.virtual
def test_gateway_on_decoded_frames_is_bit_identical_to_kernel():
    """Replaying the decoded filtered samples into the kernel directly gives the same bits."""
    sim, f0s, configs = scenario("rig-ramp", 50.0)
    frames = []
    node, _ = run_loop(f"virtual:hil-bits-{os.getpid()}", sim.signal, sim.fs, configs,
                       listener=frames.append)
    decoder = Decoder()
    by_index: dict[int, dict[bool, float]] = {}
    order: list[int] = []
    for msg in frames:
        frame = decoder.decode(msg)
        if frame.ok and frame.name == "FilteredSample" and frame.mode == 0:
            pending = bool(frame.signals["Pending"])
            for index, value in frame.samples:
                if index not in by_index:
                    by_index[index] = {}
                    order.append(index)
                by_index[index][pending] = value
    kernel = ModeEstimator(configs[0])
    replay = []
    for i in order:
        action, est = kernel.update(by_index[i][False], by_index[i].get(True))
        if action == 1:  # the node requests the retune at the bus's 1e-4 Hz resolution
            kernel.retarget(round(kernel.pending_freq_hz / TUNE_FREQ_STEP) * TUNE_FREQ_STEP)
        replay.append(est)
    rows = node.rows()
    assert len(replay) == len(rows) and node.stats.retunes >= 1
    got = np.array([(r["freq_hz"], r["damping"], r["freq_sigma_hz"], r["damping_sigma"],
                     r["wavelet_freq_hz"]) for r in rows])
    want = np.array([e[:5] for e in replay])
    assert np.array_equal(got, want)
    assert [int(r["status"]) for r in rows] == [e[5] for e in replay]


def _check_two_process_result(out_csv, stdout, name="rig-ramp", seconds=40.0):
    sim, f0s, configs = scenario(name, seconds)
    offline = offline_rows(sim.signal, sim.fs, configs)
    assert_loop_matches_offline(read_results(str(out_csv)), offline)
    assert "lost 0" in stdout and "wrong_crc 0" in stdout and "errors 0" in stdout


@pytest.mark.slcan
def test_slcan_two_processes(tmp_path):
    out = tmp_path / "slcan.csv"
    err = []
    stdout = run_pair(
        ["--serve-slcan", "--scenario", "rig-ramp", "--duration", "40", *LOCKSTEP],
        ["--bus", "slcan:{PORT}", "--mode", "10", "--memory", "6", "--out", str(out), "--progress"],
        stderr=err)
    _check_two_process_result(out, stdout)
    # --progress: status lines (stderr is a pipe here: one line per report) with bounds
    lines = [line for line in err[0].splitlines() if line.startswith("t = ")]
    assert lines and all("lost 0" in line for line in lines), err[0]
    assert " Hz " in lines[-1] and "±" in lines[-1] and lines[-1].count("m0 ") == 1


@pytest.mark.slcan
def test_slcan_accelerator_configured_by_the_gateway(tmp_path):
    """emulate --input without --mode waits for the gateway's start-up configuration."""
    sim, _, _ = scenario("rig-ramp", 30.0)
    signal = tmp_path / "x.npy"
    np.save(signal, sim.signal)
    out = tmp_path / "configured.csv"
    stdout = run_pair(
        ["--serve-slcan", "--input", str(signal), "--fs", str(sim.fs), *LOCKSTEP],
        ["--bus", "slcan:{PORT}", "--mode", "10", "--memory", "6", "--fs", str(sim.fs), "--out", str(out)])
    configs = [TrackerConfig(fs=sim.fs, f0=10.0, memory=6.0)]
    assert_loop_matches_offline(read_results(str(out)), offline_rows(sim.signal, sim.fs, configs))
    assert "lost 0" in stdout and "wrong_crc 0" in stdout and "errors 0" in stdout


@pytest.mark.slcan
def test_slcan_two_processes_reacquire_by_the_accelerators_scan(tmp_path):
    """`emulate` and `run` as two processes over SLCAN on a structure whose frequency jumps:
    the re-acquisitions go through RescanRequest / RescanResult, both report them, and the
    results are `track`'s (hil_common, after_scans)."""
    from firmware_sim.plants import simulate

    sim = simulate("rig-jumps", duration=15.0, seed=2)
    signal = tmp_path / "jumps.npy"
    np.save(signal, sim.signal)
    out = tmp_path / "jumps.csv"
    err = []
    stdout = run_pair(
        ["--serve-slcan", "--input", str(signal), "--fs", str(sim.fs), "--mode", "26", *LOCKSTEP],
        ["--bus", "slcan:{PORT}", "--mode", "26", "--memory", "0.25", "--fs", str(sim.fs), "--out", str(out)],
        stderr=err)
    config = TrackerConfig(fs=sim.fs, f0=26.0, memory=0.25)
    assert_loop_matches_offline(read_results(str(out)), offline_rows(sim.signal, sim.fs, [config]), after_scans=True)
    assert "lost 0" in stdout and "errors 0" in stdout
    report = [line for line in (stdout + err[0]).splitlines() if "re-acquisitions asked" in line]
    assert report and " 0 unanswered" in report[0] and " 0 transitions lost" in report[0], stdout + err[0]


def _can_unshare() -> str | None:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "needs unshare and ip (util-linux, iproute2)"
    probe = subprocess.run(["unshare", "-n", "true"], capture_output=True)
    if probe.returncode != 0:
        return f"cannot create a private network namespace: {probe.stderr.decode().strip()}"
    if importlib.util.find_spec("msgpack") is None:
        return "python-can's udp_multicast interface needs msgpack"
    return None


@pytest.mark.udp_multicast
def test_udp_multicast_two_processes_in_private_namespace(tmp_path):
    reason = _can_unshare()
    if reason:
        pytest.skip(reason)
    out = tmp_path / "udp.csv"
    group = "239.74.163.2"
    # Everything runs inside one private network namespace: only its loopback exists.
    script = f"""
set -e
ip link set lo up
ip link set lo multicast on
ip route add 224.0.0.0/4 dev lo
{sys.executable} -m gateway run --bus udp_multicast:{group} --mode 10 --memory 6 --out {out} \
    --idle-timeout 60 > {tmp_path}/run.out 2> {tmp_path}/run.err &
gw=$!
sleep 2
{sys.executable} -m gateway emulate --bus udp_multicast:{group} --scenario rig-ramp --duration 40 \
    {" ".join(LOCKSTEP)} 2> {tmp_path}/emulate.err
wait $gw
"""
    proc = subprocess.run(["unshare", "-n", "sh", "-c", script], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    stdout = (tmp_path / "run.out").read_text() if (tmp_path / "run.out").exists() else ""
    assert proc.returncode == 0, (proc.stderr, (tmp_path / "run.err").read_text() if (tmp_path / "run.err").exists() else "")
    emulated = (tmp_path / "emulate.err").read_text()
    assert " 0 flow stalls" in emulated, emulated
    _check_two_process_result(out, stdout)


def _vcan_up() -> bool:
    return os.path.exists("/sys/class/net/vcan0")


@pytest.mark.vcan
@pytest.mark.skipif(not _vcan_up(), reason="no vcan0 on this kernel; `make test-vcan` runs this test in a VM")
def test_vcan_two_processes(tmp_path):
    out = tmp_path / "vcan.csv"
    stdout = run_pair(
        ["--bus", "socketcan:vcan0", "--scenario", "rig-ramp", "--duration", "40", *LOCKSTEP],
        ["--bus", "socketcan:vcan0", "--mode", "10", "--memory", "6", "--out", str(out)],
        start_gateway_first=True)
    _check_two_process_result(out, stdout)
