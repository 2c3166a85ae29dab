"""Shared test signals: exact ZOH discretisation of a 1-DOF mode under white noise."""

from __future__ import annotations

import can
import numpy as np
import pytest
import scipy.linalg
import scipy.signal


def mode_response(n: int, fs: float, f: float, zeta: float, noise: float = 0.05, seed: int = 0,
                  state=None):
    """Displacement of a 1-DOF mode driven by white noise, plus white sensor noise (fraction of std)."""
    rng = np.random.default_rng(seed)
    w = 2 * np.pi * f
    a = np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]])
    m = scipy.linalg.expm(np.block([[a, np.array([[0.0], [1.0]])], [np.zeros((1, 3))]]) / fs)
    sysd = scipy.signal.StateSpace(m[:2, :2], m[:2, 2:], np.array([[1.0, 0.0]]), np.zeros((1, 1)), dt=1 / fs)
    _, y, _ = scipy.signal.dlsim(sysd, rng.standard_normal(n), x0=state)
    y = y[:, 0]
    return y + noise * y.std() * rng.standard_normal(n)


def stepped_response(fs: float = 1000.0, seg: int = 15000, freqs=(10.0, 12.5, 11.0), zeta=0.02, seed=1):
    """Segments at different natural frequencies (forces retunes)."""
    parts = [mode_response(seg, fs, f, zeta, seed=seed + k) for k, f in enumerate(freqs)]
    return np.concatenate(parts)


@pytest.fixture(scope="session")
def rig_signal():
    return mode_response(90000, 1000.0, 10.0, 0.02, seed=3)


class RecordingBus(can.BusABC):
    """A bus double: keeps every frame sent, delivers none."""

    def __init__(self):
        super().__init__(channel="recording")
        self.sent: list[can.Message] = []

    def send(self, msg, timeout=None):
        self.sent.append(msg)

    def _recv_internal(self, timeout):
        return None, False


class TurnedClock:
    """A clock in seconds that the test turns (``clock.t``), for the nodes' timers."""

    def __init__(self, t: float = 100.0):
        self.t = t

    def __call__(self):
        return self.t


@pytest.fixture
def recording_buses():
    """A factory of RecordingBus objects, each shut down after the test."""
    made: list[RecordingBus] = []

    def make() -> RecordingBus:
        made.append(RecordingBus())
        return made[-1]

    yield make
    for bus in made:
        bus.shutdown()


def assert_result_frames_carry_row(a, b, row) -> None:
    """ModalResultA and B (signals decoded by cantools) carry ``row``: every scaled field within
    half its DBC scale step of the row's value (clamped to the signal's range), IndexTag, and
    the Status flags from the row's status (VALID unless a node-invalid bit, RETUNING)."""
    from gateway.config import NODE_INVALID_MASK, STATUS_BITS
    from gateway.protocol.codec import message_specs

    specs = message_specs()
    for frame, message, signal, column in ((a, "ModalResultA", "FreqHz", "freq_hz"),
                                           (a, "ModalResultA", "FreqSigma", "freq_sigma_hz"),
                                           (b, "ModalResultB", "Damping", "damping"),
                                           (b, "ModalResultB", "DampingSigma", "damping_sigma")):
        sig = specs[message].message.get_signal_by_name(signal)
        want = min(max(float(row[column]), sig.minimum), sig.maximum)
        got = frame.signals[signal]
        assert abs(got - want) <= sig.scale / 2 + 1e-9 * abs(want), (signal, got, want)
    assert a.signals["Mode"] == b.signals["Mode"] == int(row["mode"])
    assert a.signals["IndexTag"] == b.signals["IndexTag"]
    st = int(row["status"])
    assert bool(b.signals["Status"] & 1) == (not st & NODE_INVALID_MASK)
    assert bool(b.signals["Status"] & 2) == bool(st & STATUS_BITS["retuning"])


#: The warnings csrc/ must be clean under (firmware/Makefile's WARN, with -Wpedantic).
C_WARNINGS = ["-std=c99", "-Wall", "-Wextra", "-Wconversion", "-Wshadow", "-Wdouble-promotion", "-Wpedantic",
              "-Werror", "-O2"]


def assert_compiles_warnings_clean(tmp_path, cc: str, real: str, source: str) -> None:
    """Compile csrc/``source`` with ``cc`` (the M4 flags for arm-none-eabi-gcc) in double or
    float: no warning. Skips, saying why, when the compiler is not installed."""
    import os
    import shutil
    import subprocess

    if shutil.which(cc) is None:
        pytest.skip(f"{cc} is not installed (the firmware toolchain is in .ci/run's apt step)")
    csrc = os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir, "csrc")
    flags = [*C_WARNINGS, f"-I{csrc}"]
    if cc.startswith("arm"):
        flags += ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-ffreestanding"]
    if real == "float":
        flags.append("-DMGW_USE_FLOAT")
    job = subprocess.run([cc, *flags, "-c", os.path.join(csrc, source), "-o", str(tmp_path / "out.o")],
                         capture_output=True, text=True)
    assert job.returncode == 0, job.stderr
