"""The C frames (csrc/mgw_frames.[ch]) against cantools and gateway.protocol, frame by frame.

csrc/mgw_frames.c (with mgw_e2e.c and the generated mgw_dbc.c it stands on) and the shim
tests/c/frames_harness.c are compiled with gcc (the kernel's
warning flags plus -Werror) into a shared library in tmp_path, in double and in float
(-DMGW_USE_FLOAT), and loaded with cffi in ABI mode. For every message of the DBC:

* pack == gateway.protocol.Encoder (cantools encode plus the E2E CRC and counter), byte for
  byte, for random and edge values (minimum, maximum, the cantools range slack, half steps,
  zero, -0.0, negative, +-inf, NaN, every float32 class); the C pack refuses (BAD_VALUE)
  exactly what the Encoder refuses (ValueError) and clamps exactly what it clamps;
* unpack == gateway.protocol.Decoder on the Encoder's frames and on random frames with a valid
  CRC: the same verdict (OK, WRONG_LENGTH, WRONG_CRC, BAD_VALUE), counter and values: integers
  exact, float32 signals bit for bit, scaled signals exactly cantools' raw * scale (double
  build) or that double rounded to float (float build), so within half a scale step wherever
  a float resolves the step;
* every single-bit flip is WRONG_CRC (and every double-bit flip of a classic frame); every
  other length is WRONG_LENGTH; a frame under another mode's or node's ID is WRONG_CRC;
* counter sequences through mgw_e2e_checker give the statuses, lost counts, counters and
  NO_NEW_DATA timeouts of gateway.protocol.E2EChecker.

Skipped, with the reason, without gcc; the Cortex-M4 compile check without arm-none-eabi-gcc.
"""

from __future__ import annotations

import itertools
import math
import os
import random
import re
import shutil
import struct
import subprocess
from dataclasses import dataclass
from typing import Any, Callable

import can
import pytest
from cantools.database.errors import EncodeError

from gateway.protocol import (
    PROFILE_05,
    PROFILE_11,
    Decoder,
    E2EChecker,
    E2EStatus,
    Encoder,
    FrameError,
    crc8_sae_j1850,
    load_database,
    message_specs,
)

cffi = pytest.importorskip("cffi")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CSRC = os.path.join(ROOT, "csrc")
TESTS_C = os.path.join(ROOT, "tests", "c")
FIRMWARE = os.path.join(ROOT, "firmware")
# the library: the API, the E2E half and the layout generated from the DBC
LIB_SOURCES = [os.path.join(CSRC, name) for name in ("mgw_frames.c", "mgw_e2e.c", "mgw_dbc.c")]
# the test shims: layout table, and the digest workout shared with the M4 image
HARNESS = os.path.join(TESTS_C, "frames_harness.c")
VECTORS = os.path.join(TESTS_C, "frames_vectors.c")
SOURCES = [*LIB_SOURCES, HARNESS, VECTORS]
HEADERS = [os.path.join(CSRC, "mgw_frames.h"), os.path.join(CSRC, "mgw_e2e.h")]

WARN = ["-std=c99", "-Wall", "-Wextra", "-Wconversion", "-Wshadow", "-Wdouble-promotion",
        "-Werror"]
ARM = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-ffreestanding"]

# The declarations a Python binding of csrc/mgw_frames.h needs (REAL: double, or float for
# -DMGW_USE_FLOAT); test_cdef_layout_matches_the_compiler checks them against gcc.
CDEF = """
typedef REAL mgw_real;

typedef struct { mgw_real freq_hz; mgw_real cycles; uint8_t mode; uint8_t request_id; }
    mgw_tune_request;
typedef struct { uint32_t effective_index; uint8_t mode; uint8_t request_id; uint8_t ack_status; }
    mgw_tune_ack;
typedef struct { uint32_t sample_index; float value; } mgw_raw_sample;
typedef struct { float value; uint16_t sample_index; uint8_t mode; uint8_t tune_id;
                 uint8_t pending; } mgw_filtered_sample;
typedef struct { mgw_real freq_hz; mgw_real freq_sigma; uint8_t mode; uint8_t index_tag; }
    mgw_modal_result_a;
typedef struct { mgw_real damping; mgw_real damping_sigma; uint8_t mode; uint8_t index_tag;
                 uint8_t status; } mgw_modal_result_b;
typedef struct { mgw_real freq_hz; mgw_real freq_sigma; mgw_real damping; mgw_real damping_sigma;
                 uint8_t mode; uint8_t index_tag; uint8_t status; } mgw_modal_result;
typedef struct { uint32_t frames_sent; uint32_t e2e_errors; uint8_t node; uint8_t end_of_stream; }
    mgw_heartbeat;
typedef struct { mgw_real airspeed; uint32_t sample_index; } mgw_flight_condition;
typedef struct { mgw_real lo_hz; mgw_real hi_hz; mgw_real seconds; uint8_t scan_id; } mgw_scan_request;
typedef struct { float power; mgw_real envelope; uint16_t bin; uint8_t last; } mgw_scan_bin;
typedef struct { mgw_real freq_hz; uint16_t instants; uint8_t mode; uint8_t request_id; }
    mgw_rescan_request;
typedef struct { mgw_real freq_hz; uint16_t history; uint8_t mode; uint8_t request_id;
                 uint8_t outcome; } mgw_rescan_result;
typedef struct { mgw_real margin; mgw_real margin_sigma; mgw_real speed; mgw_real speed_lo;
                 mgw_real speed_hi; uint8_t method; uint8_t level; } mgw_flutter_report;
typedef struct { mgw_real speed, speed_lo, speed_hi; uint8_t method, level; } mgw_flutter_warning;
typedef struct { mgw_real margin; mgw_real sigma_ratio; uint8_t method, margin_valid; }
    mgw_flutter_margin_msg;
typedef struct { uint32_t first_index; float samples[14]; uint8_t count; } mgw_raw_sample_fd;
typedef struct { uint32_t first_index; float samples[13]; uint8_t mode; uint8_t count;
                 uint8_t tune_id; uint8_t pending; uint8_t index_step; } mgw_filtered_sample_fd;
typedef struct { uint16_t can_id; uint16_t data_id; uint16_t cycle_ms; uint8_t length;
                 uint8_t profile; uint8_t max_delta_counter; uint8_t is_fd; } mgw_frame_info;
typedef struct { uint32_t ok; uint32_t repeated; uint32_t ok_some_lost; uint32_t wrong_sequence;
                 uint32_t wrong_crc; uint32_t no_new_data; uint32_t lost; } mgw_e2e_counters;
typedef struct { mgw_e2e_counters counters; uint32_t timeout; uint32_t deadline; uint16_t data_id;
                 uint8_t profile; uint8_t max_delta; uint8_t last_counter; uint8_t synced;
                 uint8_t armed; } mgw_e2e_checker;

int mgw_frame_classify(uint32_t can_id, int is_extended, uint8_t *sub);
int mgw_frame_info_get(int msg, uint8_t sub, mgw_frame_info *info);

int mgw_pack_tune_request(const mgw_tune_request *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_tune_request(const uint8_t in[8], uint8_t dlc, mgw_tune_request *msg,
                            uint8_t *counter);
int mgw_pack_tune_ack(const mgw_tune_ack *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_tune_ack(const uint8_t in[8], uint8_t dlc, mgw_tune_ack *msg, uint8_t *counter);
int mgw_pack_raw_sample(const mgw_raw_sample *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_raw_sample(const uint8_t in[8], uint8_t dlc, mgw_raw_sample *msg,
                          uint8_t *counter);
int mgw_pack_filtered_sample(const mgw_filtered_sample *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_filtered_sample(const uint8_t in[8], uint8_t dlc, uint8_t mode,
                               mgw_filtered_sample *msg, uint8_t *counter);
int mgw_pack_modal_result_a(const mgw_modal_result_a *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_modal_result_a(const uint8_t in[8], uint8_t dlc, mgw_modal_result_a *msg,
                              uint8_t *counter);
int mgw_pack_modal_result_b(const mgw_modal_result_b *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_modal_result_b(const uint8_t in[8], uint8_t dlc, mgw_modal_result_b *msg,
                              uint8_t *counter);
int mgw_pack_modal_result(const mgw_modal_result *msg, uint8_t counter_a, uint8_t counter_b,
                          uint8_t out_a[8], uint8_t out_b[8]);
int mgw_pack_heartbeat(const mgw_heartbeat *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_heartbeat(const uint8_t in[8], uint8_t dlc, uint8_t node, mgw_heartbeat *msg,
                         uint8_t *counter);
int mgw_pack_scan_request(const mgw_scan_request *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_scan_request(const uint8_t in[8], uint8_t dlc, mgw_scan_request *msg, uint8_t *counter);
int mgw_pack_scan_bin(const mgw_scan_bin *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_scan_bin(const uint8_t in[8], uint8_t dlc, mgw_scan_bin *msg, uint8_t *counter);
int mgw_pack_rescan_request(const mgw_rescan_request *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_rescan_request(const uint8_t in[8], uint8_t dlc, mgw_rescan_request *msg,
                              uint8_t *counter);
int mgw_pack_rescan_result(const mgw_rescan_result *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_rescan_result(const uint8_t in[8], uint8_t dlc, mgw_rescan_result *msg,
                             uint8_t *counter);
int mgw_pack_flight_condition(const mgw_flight_condition *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_flight_condition(const uint8_t in[8], uint8_t dlc, mgw_flight_condition *msg,
                                uint8_t *counter);
int mgw_pack_flutter_report(const mgw_flutter_report *msg, uint8_t counter_w, uint8_t counter_m,
                            uint8_t out_w[8], uint8_t out_m[8]);
int mgw_unpack_flutter_warning(const uint8_t in[8], uint8_t dlc, mgw_flutter_warning *msg,
                               uint8_t *counter);
int mgw_unpack_flutter_margin(const uint8_t in[8], uint8_t dlc, mgw_flutter_margin_msg *msg,
                              uint8_t *counter);
int mgw_pack_raw_sample_fd(const mgw_raw_sample_fd *msg, uint8_t counter, uint8_t out[64]);
int mgw_unpack_raw_sample_fd(const uint8_t in[64], uint8_t len, mgw_raw_sample_fd *msg,
                             uint8_t *counter);
int mgw_pack_filtered_sample_fd(const mgw_filtered_sample_fd *msg, uint8_t counter,
                                uint8_t out[64]);
int mgw_unpack_filtered_sample_fd(const uint8_t in[64], uint8_t len, mgw_filtered_sample_fd *msg,
                                  uint8_t *counter);

uint8_t mgw_crc8_sae_j1850(const uint8_t *data, size_t len);
uint8_t mgw_e2e_p11_crc(const uint8_t *data, size_t len, uint16_t data_id);
uint16_t mgw_e2e_p05_crc(const uint8_t *data, size_t len, uint16_t data_id);

int mgw_e2e_init(mgw_e2e_checker *chk, uint16_t data_id, uint8_t profile,
                 uint8_t max_delta_counter, uint32_t timeout);
int mgw_e2e_init_msg(mgw_e2e_checker *chk, int msg, uint8_t sub, uint32_t timeout);
int mgw_e2e_check(mgw_e2e_checker *chk, const uint8_t *data, size_t len, uint32_t now,
                  uint8_t *lost);
int mgw_e2e_check_counter(mgw_e2e_checker *chk, uint8_t counter, uint32_t now, uint8_t *lost);
int mgw_e2e_record_wrong_crc(mgw_e2e_checker *chk);
int mgw_e2e_poll(mgw_e2e_checker *chk, uint32_t now);
uint32_t mgw_e2e_errors(const mgw_e2e_counters *counters);
"""

HARNESS_CDEF = """
long h_layout(const char *type, const char *field);
size_t h_real_size(void);
uint32_t frames_vector_digest(int kind, uint32_t n, uint32_t seed);
"""

STRUCTS = ["mgw_tune_request", "mgw_tune_ack", "mgw_raw_sample", "mgw_filtered_sample",
           "mgw_modal_result_a", "mgw_modal_result_b", "mgw_modal_result", "mgw_heartbeat",
           "mgw_flight_condition", "mgw_scan_request", "mgw_scan_bin", "mgw_rescan_request",
           "mgw_rescan_result", "mgw_flutter_report", "mgw_flutter_warning",
           "mgw_flutter_margin_msg", "mgw_raw_sample_fd", "mgw_filtered_sample_fd",
           "mgw_frame_info", "mgw_e2e_counters", "mgw_e2e_checker"]


def header_constants() -> dict[str, float]:
    """The integer and floating ``#define MGW_... value`` lines of mgw_frames.h and mgw_e2e.h."""
    text = ""
    for header in HEADERS:
        with open(header) as f:
            text += f.read()
    out: dict[str, Any] = {}
    for name, value in re.findall(r"^#define (MGW_\w+) (-?(?:0x[0-9A-Fa-f]+|\d+))u?\b", text, re.M):
        out[name] = int(value, 0)
    for name, value in re.findall(r"^#define (MGW_\w+) (\d+\.\d*(?:e-?\d+)?|\d+e-?\d+)\b", text,
                                  re.M):
        out[name] = float(value)
    return out


K = header_constants()


@dataclass
class CLib:
    ffi: Any
    lib: Any
    precision: str

    def real(self, value: float) -> float:
        """``value`` as the library's mgw_real holds it."""
        return value if self.precision == "double" else f32(value)


def f32(value: float) -> float:
    """``value`` rounded to IEEE 754 float32 (inf beyond its range, as a C cast)."""
    if math.isfinite(value) and abs(value) >= 3.4028235677973366e38:
        return math.copysign(math.inf, value)
    return struct.unpack("<f", struct.pack("<f", value))[0]


def compile_cmd(compiler: str, out: str, precision: str, extra: list[str],
                sources: list[str] = SOURCES) -> list[str]:
    defines = ["-DMGW_USE_FLOAT"] if precision == "float" else []
    return [compiler, *WARN, *extra, *defines, f"-I{CSRC}", f"-I{TESTS_C}", *sources, "-o", out]


@pytest.fixture(scope="module", params=["double", "float"])
def c(request, tmp_path_factory) -> CLib:
    if shutil.which("gcc") is None:
        pytest.skip("gcc not found on PATH: this test compiles csrc/mgw_frames.c into a "
                    "shared library")
    precision = request.param
    out = str(tmp_path_factory.mktemp(f"frames_{precision}") / "libmgw_frames.so")
    cmd = compile_cmd("gcc", out, precision, ["-O2", "-fno-math-errno", "-fPIC", "-shared"])
    built = subprocess.run([*cmd, "-lm"], capture_output=True, text=True, timeout=120)
    assert built.returncode == 0, f"{' '.join(cmd)}\n{built.stderr}"
    ffi = cffi.FFI()
    ffi.cdef(CDEF.replace("REAL", precision) + HARNESS_CDEF)
    lib = ffi.dlopen(out)
    assert lib.h_real_size() == (8 if precision == "double" else 4)
    return CLib(ffi, lib, precision)


# --- layout, tables, constants ---------------------------------------------------------------


def test_cdef_layout_matches_the_compiler(c):
    for name in STRUCTS:
        assert c.ffi.sizeof(name) == c.lib.h_layout(name.encode(), c.ffi.NULL), name
        for field, _ in c.ffi.typeof(name).fields:
            assert c.ffi.offsetof(name, field) == c.lib.h_layout(name.encode(), field.encode()), \
                f"{name}.{field}"


FAMILY_KIND = {("TuneRequest", False): "MGW_MSG_TUNE_REQUEST",
               ("TuneAck", False): "MGW_MSG_TUNE_ACK",
               ("ScanRequest", False): "MGW_MSG_SCAN_REQUEST",
               ("ScanBin", False): "MGW_MSG_SCAN_BIN",
               ("RescanRequest", False): "MGW_MSG_RESCAN_REQUEST",
               ("RescanResult", False): "MGW_MSG_RESCAN_RESULT",
               ("RawSample", False): "MGW_MSG_RAW_SAMPLE",
               ("RawSample", True): "MGW_MSG_RAW_SAMPLE_FD",
               ("FilteredSample", False): "MGW_MSG_FILTERED_SAMPLE",
               ("FilteredSample", True): "MGW_MSG_FILTERED_SAMPLE_FD",
               ("ModalResultA", False): "MGW_MSG_MODAL_RESULT_A",
               ("ModalResultB", False): "MGW_MSG_MODAL_RESULT_B",
               ("Heartbeat", False): "MGW_MSG_HEARTBEAT",
               ("FlightCondition", False): "MGW_MSG_FLIGHT_CONDITION",
               ("FlutterWarning", False): "MGW_MSG_FLUTTER_WARNING",
               ("FlutterMargin", False): "MGW_MSG_FLUTTER_MARGIN"}


def test_frame_table_matches_the_dbc(c):
    """IDs, Data IDs, lengths, profiles, counter tolerance and cycle times, from the DBC."""
    sub = c.ffi.new("uint8_t *")
    info = c.ffi.new("mgw_frame_info *")
    known = set()
    for spec in message_specs().values():
        msg = spec.message
        kind = K[FAMILY_KIND[(spec.family, msg.is_fd)]]
        per_mode_id = spec.family == "FilteredSample" and not msg.is_fd
        expected_sub = spec.mode if per_mode_id else (spec.node or 0)
        assert c.lib.mgw_frame_classify(msg.frame_id, 0, sub) == kind, spec.name
        assert sub[0] == expected_sub, spec.name
        assert c.lib.mgw_frame_classify(msg.frame_id, 1, sub) == K["MGW_MSG_NONE"]
        assert c.lib.mgw_frame_info_get(kind, expected_sub, info) == K["MGW_FRAME_OK"]
        cycle_ms = round(spec.cycle_time * 1000) if spec.cycle_time else 0
        profile = K["MGW_E2E_P11"] if spec.profile is PROFILE_11 else K["MGW_E2E_P05"]
        assert (info.can_id, info.data_id, info.length, info.profile, info.max_delta_counter,
                info.cycle_ms, bool(info.is_fd)) == (
            msg.frame_id, spec.data_id, msg.length, profile, spec.max_delta_counter, cycle_ms,
            msg.is_fd), spec.name
        known.add(msg.frame_id)
    for can_id in range(0x800):
        if can_id not in known:
            assert c.lib.mgw_frame_classify(can_id, 0, sub) == K["MGW_MSG_NONE"], hex(can_id)
    # no (kind, sub) pair beyond the DBC's messages (sub is ignored where the ID has none)
    kinds = {k for k in K if k.startswith("MGW_MSG_")} - {"MGW_MSG_NONE"}
    assert set(FAMILY_KIND.values()) == kinds  # every kind of the header is a DBC family
    ids = set()
    for kind in range(-1, max(K[k] for k in FAMILY_KIND.values()) + 4):
        for s in range(256):
            if c.lib.mgw_frame_info_get(kind, s, info) == K["MGW_FRAME_OK"]:
                ids.add(info.can_id)
    assert ids == known


SCALED = {"FreqHz": "MGW_FREQ_HZ", "Cycles": "MGW_CYCLES", "FreqSigma": "MGW_FREQ_SIGMA",
          "Damping": "MGW_DAMPING", "DampingSigma": "MGW_DAMPING_SIGMA",
          "Airspeed": "MGW_AIRSPEED", "FlutterSpeed": "MGW_FLUTTER_SPEED",
          "FlutterSpeedLo": "MGW_FLUTTER_SPEED", "FlutterSpeedHi": "MGW_FLUTTER_SPEED",
          "MarginSigmaRatio": "MGW_SIGMA_RATIO", "LoHz": "MGW_SCAN", "HiHz": "MGW_SCAN",
          "Seconds": "MGW_SCAN", "Envelope": "MGW_ENVELOPE"}
# Scaled signals whose raw 65535 is NotAvailable (DBC value table; beyond the DBC maximum): the
# Decoder gives raw * scale, the C unpack this value.
NOT_AVAILABLE = {"FlutterSpeed": math.nan, "FlutterSpeedLo": math.nan,
                 "FlutterSpeedHi": math.inf, "MarginSigmaRatio": math.nan}


def test_dbc_layout_is_what_the_c_assumes():
    """Intel byte order only, offsets 0, the scales and ranges of the header's constants."""
    for msg in load_database().messages:
        for sig in msg.signals:
            assert sig.byte_order == "little_endian", f"{msg.name}.{sig.name}: Motorola signal"
            assert sig.offset == 0, f"{msg.name}.{sig.name}"
            if sig.is_float:
                assert sig.length == 32 and (sig.name in ("Value", "Margin", "Power")
                                             or sig.name.startswith("Sample"))
            elif sig.scale != 1:
                prefix = SCALED[sig.name]
                assert (sig.scale, sig.minimum, sig.maximum) == (
                    K[f"{prefix}_SCALE"], 0, K[f"{prefix}_MAX"]), f"{msg.name}.{sig.name}"
            na = {int(k) for k, v in (sig.choices or {}).items() if str(v) == "NotAvailable"}
            if na or sig.name in NOT_AVAILABLE:  # raw 65535, just above the DBC maximum
                assert (sig.name in NOT_AVAILABLE, na, sig.length, sig.is_signed) == (
                    True, {K["MGW_NOT_AVAILABLE_RAW"]}, 16, False), f"{msg.name}.{sig.name}"
                assert round(sig.maximum / sig.scale) == K["MGW_NOT_AVAILABLE_RAW"] - 1, sig.name
    choices = load_database().get_message_by_name("TuneAck").get_signal_by_name("AckStatus").choices
    assert {int(k): str(v) for k, v in choices.items()} == {
        K["MGW_ACK_APPLIED"]: "Applied", K["MGW_ACK_REJECTED_OUT_OF_RANGE"]: "RejectedOutOfRange",
        K["MGW_ACK_REJECTED_BUSY"]: "RejectedBusy"}


# --- CRCs ------------------------------------------------------------------------------------


def test_crc_check_values_and_published_vectors(c):
    buf = c.ffi.new("uint8_t[]", b"123456789")
    assert c.lib.mgw_crc8_sae_j1850(buf, 9) == 0x4B == crc8_sae_j1850(b"123456789")
    for counter, crc in ((0, 0xCC), (1, 0x91)):
        data = bytearray(8)
        data[1] = counter
        assert c.lib.mgw_e2e_p11_crc(bytes(data), 8, 0x123) == crc
    for counter, crc in ((0, b"\x1c\xca"), (1, b"\xcf\x8d")):
        data = bytearray(8)
        data[2] = counter
        assert c.lib.mgw_e2e_p05_crc(bytes(data), 8, 0x1234).to_bytes(2, "little") == crc


def test_crcs_match_independent_implementations_on_random_frames(c):
    """Against crccheck (CRC-8/SAE-J1850) and cantools' AUTOSAR Profile 5 CRC, never the
    profiles' ``crc`` (which runs this same C code when it is built). Random frames of up to
    64 bytes index every entry of the C nibble tables (checked below)."""
    from cantools.autosar.end_to_end import compute_profile5_crc
    from crccheck.crc import Crc8SaeJ1850

    rng = random.Random(11)
    nibbles = set()
    for _ in range(500):
        data = rng.randbytes(rng.choice([2, 3, 4, 8, 8, 9, 63, 64, 64]))
        data_id = rng.randrange(0x10000)
        assert c.lib.mgw_crc8_sae_j1850(data, len(data)) == Crc8SaeJ1850.calc(data)
        p11 = Crc8SaeJ1850.calc(bytes((data_id & 0xFF, data_id >> 8)) + data[1:], initvalue=0x00) ^ 0xFF
        assert c.lib.mgw_e2e_p11_crc(data, len(data), data_id) == p11
        if len(data) >= 4:
            assert c.lib.mgw_e2e_p05_crc(data, len(data), data_id) == compute_profile5_crc(data, data_id)
            nibbles.update(b >> 4 for b in data)
    assert nibbles == set(range(16))


# --- message descriptions --------------------------------------------------------------------

FLOAT32_EDGES = [0.0, -0.0, 1.0, -1.0, 1.5e-45, -1.5e-45, 1.17549435e-38, 3.4028234663852886e38,
                 -3.4028234663852886e38, math.inf, -math.inf, math.nan, 0.1, -123456.789]


def random_float32(rng: random.Random) -> float:
    """Any float32 class: a random bit pattern, an edge value, or an ordinary number."""
    r = rng.random()
    if r < 0.3:
        return struct.unpack("<f", rng.randbytes(4))[0]
    if r < 0.5:
        return rng.choice(FLOAT32_EDGES)
    return f32(rng.gauss(0.0, 10.0 ** rng.randint(-6, 6)))


def scaled_value(rng: random.Random, prefix: str) -> float:
    """Random and edge values for a scaled signal: in range, at and around the limits
    (cantools accepts up to |scale| * 1e-6 beyond), half steps, negative, +-inf, NaN."""
    scale, top = K[f"{prefix}_SCALE"], K[f"{prefix}_MAX"]
    r = rng.random()
    if r < 0.45:
        return rng.uniform(0.0, top)
    if r < 0.65:  # exactly between two steps: round half to even decides
        return (rng.randrange(int(round(top / scale))) + 0.5) * scale
    if r < 0.75:
        return rng.randrange(int(round(top / scale)) + 1) * scale
    return rng.choice([0.0, -0.0, top, top + scale * 1e-6, top + scale * 1.1e-6, top + scale,
                       -scale * 1e-6, -scale * 1.1e-6, -scale * 0.4, -1.0, 1e-300, top * 2,
                       1e30, -1e30, math.inf, -math.inf, math.nan, scale * 0.5, scale * 1.5])


def scan_request_values(rng: random.Random) -> dict:
    """Three scaled fields: one of them (at random) with edge values, the others in range."""
    values = {"scan_id": rng.randrange(256)}
    edge = rng.choice(["lo_hz", "hi_hz", "seconds"])
    for name in ("lo_hz", "hi_hz", "seconds"):
        values[name] = scaled_value(rng, "MGW_SCAN") if name == edge else rng.uniform(0.0, K["MGW_SCAN_MAX"])
    return values


def scan_bin_values(rng: random.Random) -> dict:
    """One field (at random) with edge values, the others ordinary."""
    values = {"bin": rng.randrange(512), "last": rng.choice([0, 1]), "envelope": rng.uniform(0.0, K["MGW_ENVELOPE_MAX"]),
              "power": f32(abs(rng.gauss(0.0, 10.0 ** rng.randint(-9, 3))))}
    edge = rng.choice(["bin", "last", "envelope", "power"])
    values[edge] = {"bin": lambda: rng.choice([0, 511, 512, 65535]), "last": lambda: rng.randrange(256),
                    "envelope": lambda: scaled_value(rng, "MGW_ENVELOPE"), "power": lambda: random_float32(rng)}[edge]()
    return values


def mode_value(rng: random.Random) -> int:
    return rng.randrange(16) if rng.random() < 0.95 else rng.randrange(16, 256)


@dataclass
class Message:
    """How one DBC message family maps onto the C API and onto the Python Encoder."""

    name: str
    ctype: str
    length: int
    fields: dict[str, str]  # DBC signal -> C field ("samples" for SampleNN)
    gen: Callable[[random.Random], dict]  # random C field values
    c_pack: Callable  # (c, struct, counters) -> (status, [bytes])
    py_pack: Callable  # (encoder, struct) -> [can.Message], raises ValueError
    keys: Callable  # struct -> [Encoder stream key] (one per frame)
    c_unpack: Callable  # (c, data, dlc, dbc name, struct, counter ptr) -> status

    @property
    def fd(self) -> bool:
        return self.length == 64


def fill(c: CLib, ctype: str, values: dict):
    s = c.ffi.new(f"{ctype} *")
    for field, value in values.items():
        if field == "samples":
            for k, v in enumerate(value):
                s.samples[k] = v
        else:
            setattr(s, field, value)
    return s


def single(fn_name):
    def pack(c, s, counters):
        out = c.ffi.new("uint8_t[64]")
        status = getattr(c.lib, fn_name)(s, counters[0], out)
        length = 64 if "fd" in fn_name else 8
        return status, [bytes(c.ffi.buffer(out, length))]
    return pack


def modal_pack(c, s, counters):
    out_a, out_b = c.ffi.new("uint8_t[8]"), c.ffi.new("uint8_t[8]")
    status = c.lib.mgw_pack_modal_result(s, counters[0], counters[1], out_a, out_b)
    frames = [bytes(c.ffi.buffer(out_a)), bytes(c.ffi.buffer(out_b))]
    # the per-message functions give the same two frames
    a = fill(c, "mgw_modal_result_a", {"mode": s.mode, "index_tag": s.index_tag,
                                        "freq_hz": s.freq_hz, "freq_sigma": s.freq_sigma})
    b = fill(c, "mgw_modal_result_b", {"mode": s.mode, "index_tag": s.index_tag,
                                        "damping": s.damping, "damping_sigma": s.damping_sigma,
                                        "status": s.status})
    sa = c.lib.mgw_pack_modal_result_a(a, counters[0], out_a)
    if sa == K["MGW_FRAME_CLAMPED"]:
        b.status |= K["MGW_RESULT_FREQ_CLAMPED"]
    sb = c.lib.mgw_pack_modal_result_b(b, counters[1], out_b)
    if status >= 0:
        assert [bytes(c.ffi.buffer(out_a)), bytes(c.ffi.buffer(out_b))] == frames
        clamped = K["MGW_FRAME_CLAMPED"] in (sa, sb)
        assert status == (K["MGW_FRAME_CLAMPED"] if clamped else K["MGW_FRAME_OK"])
    else:
        assert sa < 0 or sb < 0
    return status, frames


def fd_samples(rng: random.Random, slots: int) -> tuple[int, list[float]]:
    count = rng.choice([1, slots, *range(1, slots + 1)]) if rng.random() < 0.95 else \
        rng.choice([0, slots + 1, 15])
    # valid samples mostly finite; the padding slots hold junk the pack must not send
    values = [random_float32(rng) if rng.random() < 0.1 else f32(rng.uniform(-1e3, 1e3))
              for _ in range(slots)]
    return count, values


def sample_list(s, count: int) -> list[float]:
    """The first ``count`` samples of an FD structure (zeros beyond its slots)."""
    return [s.samples[k] if k < len(s.samples) else 0.0 for k in range(count)]


def flutter_pack(c, s, counters):
    """mgw_pack_flutter_report; all-or-nothing: a refused report leaves both buffers alone."""
    out_w, out_m = c.ffi.new("uint8_t[8]", b"\xaa" * 8), c.ffi.new("uint8_t[8]", b"\xbb" * 8)
    status = c.lib.mgw_pack_flutter_report(s, counters[0], counters[1], out_w, out_m)
    frames = [bytes(c.ffi.buffer(out_w)), bytes(c.ffi.buffer(out_m))]
    if status < 0:
        assert frames == [b"\xaa" * 8, b"\xbb" * 8]
    return status, frames


def speed_value(rng: random.Random) -> float:
    """A FlutterSpeed/Lo/Hi: the scaled-signal cases (negative: refused; NaN, +inf: NotAvailable;
    above 655.34: clamped), more often around the clamp and the NotAvailable raw 65535."""
    if rng.random() < 0.15:
        top = K["MGW_FLUTTER_SPEED_MAX"]
        return rng.choice([top, math.nextafter(top, math.inf), math.nextafter(top, 0.0), 655.345,
                           655.3449999, 655.35, 655.355, 700.0, math.nan, math.inf, -0.0, 5e-324])
    return scaled_value(rng, "MGW_FLUTTER_SPEED")


def margin_value(rng: random.Random) -> float:
    """A margin: any float32 class, zeros, NaN (no margin), beyond float32 (refused), below its
    smallest subnormal (nonzero, sent as 0), powers of two, and doubles that Margin rounds."""
    r = rng.random()
    if r < 0.35:
        return random_float32(rng)
    if r < 0.55:
        big = 3.4028234663852886e38
        return rng.choice([0.0, -0.0, math.nan, math.nan, 1e-46, -1e-46, big, -big,
                           math.nextafter(big, math.inf), -math.nextafter(big, math.inf), 1e39,
                           -1e300, 1e-300, 1.0, -2.0, 0.25, 1024.0, -0.5])
    return rng.gauss(0.0, 10.0 ** rng.randint(-8, 8))


def margin_sigma_value(rng: random.Random, margin: float) -> float:
    """A margin's sigma: ratios sigma / |margin| in range, about half steps, at and above the
    65.534 clamp; 0, -0.0, NaN (not available), +inf, negative (refused)."""
    m = abs(margin) if math.isfinite(margin) else 1.0
    step = K["MGW_SIGMA_RATIO_SCALE"]
    r = rng.random()
    if r < 0.45:
        return rng.uniform(0.0, K["MGW_SIGMA_RATIO_MAX"]) * m
    if r < 0.65:
        return (rng.randrange(int(round(K["MGW_SIGMA_RATIO_MAX"] / step))) + 0.5) * step * m
    return rng.choice([0.0, -0.0, math.nan, math.inf, -math.inf, -1e-9, -1.0, 65.534 * m,
                       65.5345 * m, 65.535 * m, 100.0 * m, 1e300, 5e-324])


def flutter_report_values(rng: random.Random) -> dict:
    margin = margin_value(rng)
    none = rng.random() < 0.1  # no prediction: what the monitor sends before it has one
    return {"method": rng.choice([0, 1, 0, 1, 0, 1, 2, 3, 255, rng.randrange(256)])
            if rng.random() < 0.2 else rng.randrange(2),
            "level": rng.choice([0, 1, 2, 3, 4, 255, rng.randrange(256)])
            if rng.random() < 0.2 else rng.randrange(3),
            "margin": margin, "margin_sigma": margin_sigma_value(rng, margin),
            "speed": math.nan if none else speed_value(rng),
            "speed_lo": math.nan if none else speed_value(rng),
            "speed_hi": math.inf if none else speed_value(rng)}


def heartbeat_name(node: int) -> str:
    return {1: "Heartbeat_DAQ", 2: "Heartbeat_ACCEL", 3: "Heartbeat_GATEWAY"}.get(node, "?")


MESSAGES = [
    Message(
        "TuneRequest", "mgw_tune_request", 8,
        {"Mode": "mode", "RequestId": "request_id", "FreqHz": "freq_hz", "Cycles": "cycles"},
        lambda r: {"mode": mode_value(r), "request_id": r.randrange(256),
                   "freq_hz": scaled_value(r, "MGW_FREQ_HZ"),
                   "cycles": scaled_value(r, "MGW_CYCLES")},
        single("mgw_pack_tune_request"),
        lambda e, s: [e.tune_request(s.mode, s.freq_hz, s.cycles, s.request_id)],
        lambda s: [("TuneRequest", s.mode)],
        lambda c, d, n, name, s, k: c.lib.mgw_unpack_tune_request(d, n, s, k)),
    Message(
        "TuneAck", "mgw_tune_ack", 8,
        {"Mode": "mode", "RequestId": "request_id", "EffectiveIndex": "effective_index",
         "AckStatus": "ack_status"},
        lambda r: {"mode": mode_value(r), "request_id": r.randrange(256),
                   "effective_index": r.choice([0, 2**32 - 1, r.randrange(2**32)]),
                   "ack_status": r.randrange(3) if r.random() < 0.8 else
                   r.choice([3, 4, 15, 16, 255, r.randrange(256)])},
        single("mgw_pack_tune_ack"),
        lambda e, s: [e.tune_ack(s.mode, s.request_id, s.effective_index, s.ack_status)],
        lambda s: [("TuneAck", s.mode)],
        lambda c, d, n, name, s, k: c.lib.mgw_unpack_tune_ack(d, n, s, k)),
    Message(
        "RescanRequest", "mgw_rescan_request", 8,
        {"Mode": "mode", "RequestId": "request_id", "FreqHz": "freq_hz", "Instants": "instants"},
        lambda r: {"mode": mode_value(r), "request_id": r.randrange(256),
                   "freq_hz": scaled_value(r, "MGW_FREQ_HZ"),
                   "instants": r.choice([3, 65535, r.randrange(3, 65536)]) if r.random() < 0.8
                   else r.choice([0, 1, 2])},
        single("mgw_pack_rescan_request"),
        lambda e, s: [e.rescan_request(s.mode, s.freq_hz, s.instants, s.request_id)],
        lambda s: [("RescanRequest", s.mode)],
        lambda c, d, n, name, s, k: c.lib.mgw_unpack_rescan_request(d, n, s, k)),
    Message(
        "RescanResult", "mgw_rescan_result", 8,
        {"Mode": "mode", "RequestId": "request_id", "FreqHz": "freq_hz", "Outcome": "outcome",
         "History": "history"},
        lambda r: {"mode": mode_value(r), "request_id": r.randrange(256),
                   "freq_hz": scaled_value(r, "MGW_FREQ_HZ"),
                   "outcome": r.randrange(3) if r.random() < 0.9 else r.choice([3, 15, 16, 255]),
                   "history": r.choice([0, 256, r.randrange(257)]) if r.random() < 0.9
                   else r.choice([257, 511, 512, 65535])},
        single("mgw_pack_rescan_result"),
        lambda e, s: [e.rescan_result(s.mode, s.request_id, s.outcome, s.freq_hz, s.history)],
        lambda s: [("RescanResult", s.mode)],
        lambda c, d, n, name, s, k: c.lib.mgw_unpack_rescan_result(d, n, s, k)),
    Message(
        "RawSample", "mgw_raw_sample", 8,
        {"SampleIndex": "sample_index", "Value": "value"},
        lambda r: {"sample_index": r.choice([0, 2**20 - 1, 2**20, 2**32 - 1, r.randrange(2**32)]),
                   "value": random_float32(r)},
        single("mgw_pack_raw_sample"),
        lambda e, s: [e.raw_sample(s.sample_index, s.value)],
        lambda s: [("RawSample", None)],
        lambda c, d, n, name, s, k: c.lib.mgw_unpack_raw_sample(d, n, s, k)),
    Message(
        "FilteredSample", "mgw_filtered_sample", 8,
        {"Mode": "mode", "TuneId": "tune_id", "Pending": "pending", "SampleIndex": "sample_index",
         "Value": "value"},
        lambda r: {"mode": mode_value(r), "tune_id": r.randrange(256),
                   "pending": r.choice([0, 1, r.randrange(256)]),
                   "sample_index": r.randrange(2**16), "value": random_float32(r)},
        single("mgw_pack_filtered_sample"),
        lambda e, s: [e.filtered_sample(s.mode, s.sample_index, s.value, s.tune_id, s.pending)],
        lambda s: [(f"FilteredSample_M{s.mode:02d}", s.mode)],
        lambda c, d, n, name, s, k: c.lib.mgw_unpack_filtered_sample(d, n, int(name[-2:]), s, k)),
    Message(
        "ModalResult", "mgw_modal_result", 8,  # A and B; unpacked through MODAL_A/MODAL_B
        {},
        lambda r: {"mode": mode_value(r), "index_tag": r.randrange(256), "status": r.randrange(256),
                   "freq_hz": scaled_value(r, "MGW_FREQ_HZ"),
                   "freq_sigma": scaled_value(r, "MGW_FREQ_SIGMA"),
                   "damping": scaled_value(r, "MGW_DAMPING"),
                   "damping_sigma": scaled_value(r, "MGW_DAMPING_SIGMA")},
        modal_pack,
        lambda e, s: e.modal_result(s.mode, s.freq_hz, s.damping, s.freq_sigma, s.damping_sigma,
                                    s.status, index=s.index_tag),
        lambda s: [("ModalResultA", s.mode), ("ModalResultB", s.mode)],
        None),
    Message(
        "ModalResultA", "mgw_modal_result_a", 8,
        {"Mode": "mode", "IndexTag": "index_tag", "FreqHz": "freq_hz", "FreqSigma": "freq_sigma"},
        None, None, None, None,
        lambda c, d, n, name, s, k: c.lib.mgw_unpack_modal_result_a(d, n, s, k)),
    Message(
        "ModalResultB", "mgw_modal_result_b", 8,
        {"Mode": "mode", "IndexTag": "index_tag", "Damping": "damping",
         "DampingSigma": "damping_sigma", "Status": "status"},
        None, None, None, None,
        lambda c, d, n, name, s, k: c.lib.mgw_unpack_modal_result_b(d, n, s, k)),
    Message(
        "Heartbeat", "mgw_heartbeat", 8,
        {"Node": "node", "EndOfStream": "end_of_stream", "FramesSent": "frames_sent",
         "E2EErrors": "e2e_errors"},
        lambda r: {"node": r.choice([1, 2, 3, 1, 2, 3, 0, 4, r.randrange(256)]),
                   "end_of_stream": r.choice([0, 1, r.randrange(256)]),
                   "frames_sent": r.choice([0, 2**32 - 1, r.randrange(2**32)]),
                   "e2e_errors": r.choice([0, 65535, 65536, 2**32 - 1, r.randrange(70000),
                                           r.randrange(2**32)])},
        single("mgw_pack_heartbeat"),
        lambda e, s: [e.status(s.node, s.frames_sent, s.e2e_errors, s.end_of_stream)],
        lambda s: [(heartbeat_name(s.node), None)],
        lambda c, d, n, name, s, k: c.lib.mgw_unpack_heartbeat(
            d, n, {"Heartbeat_DAQ": 1, "Heartbeat_ACCEL": 2, "Heartbeat_GATEWAY": 3}[name], s, k)),
    Message(
        "ScanRequest", "mgw_scan_request", 8,
        {"ScanId": "scan_id", "LoHz": "lo_hz", "HiHz": "hi_hz", "Seconds": "seconds"},
        scan_request_values,
        single("mgw_pack_scan_request"),
        lambda e, s: [e.scan_request(s.scan_id, s.lo_hz, s.hi_hz, s.seconds)],
        lambda s: [("ScanRequest", None)],
        lambda c, d, n, name, s, k: c.lib.mgw_unpack_scan_request(d, n, s, k)),
    Message(
        "ScanBin", "mgw_scan_bin", 8,
        {"Bin": "bin", "Last": "last", "Envelope": "envelope", "Power": "power"},
        scan_bin_values,
        single("mgw_pack_scan_bin"),
        lambda e, s: [e.scan_bin(s.bin, s.power, s.envelope, s.last)],
        lambda s: [("ScanBin", None)],
        lambda c, d, n, name, s, k: c.lib.mgw_unpack_scan_bin(d, n, s, k)),
    Message(
        "FlightCondition", "mgw_flight_condition", 8,
        {"Airspeed": "airspeed", "SampleIndex": "sample_index"},
        lambda r: {"airspeed": scaled_value(r, "MGW_AIRSPEED"),
                   "sample_index": r.choice([0, 2**20, 2**32 - 1, r.randrange(2**32)])},
        single("mgw_pack_flight_condition"),
        lambda e, s: [e.flight_condition(s.sample_index, s.airspeed)],
        lambda s: [("FlightCondition", None)],
        lambda c, d, n, name, s, k: c.lib.mgw_unpack_flight_condition(d, n, s, k)),
    Message(
        "FlutterReport", "mgw_flutter_report", 8,  # both frames; unpacked as WARNING / MARGIN
        {},
        flutter_report_values,
        flutter_pack,
        lambda e, s: e.flutter_report(s.method, s.level, s.margin, s.margin_sigma, s.speed,
                                      s.speed_lo, s.speed_hi),
        lambda s: [("FlutterWarning", None), ("FlutterMargin", None)],
        None),
    Message(
        "FlutterWarning", "mgw_flutter_warning", 8,
        {"Method": "method", "Level": "level", "FlutterSpeed": "speed",
         "FlutterSpeedLo": "speed_lo", "FlutterSpeedHi": "speed_hi"},
        None, None, None, None,
        lambda c, d, n, name, s, k: c.lib.mgw_unpack_flutter_warning(d, n, s, k)),
    Message(
        "FlutterMargin", "mgw_flutter_margin_msg", 8,
        {"Method": "method", "MarginValid": "margin_valid", "Margin": "margin",
         "MarginSigmaRatio": "sigma_ratio"},
        None, None, None, None,
        lambda c, d, n, name, s, k: c.lib.mgw_unpack_flutter_margin(d, n, s, k)),
    Message(
        "RawSampleFD", "mgw_raw_sample_fd", 64,
        {"Count": "count", "FirstIndex": "first_index", "Sample": "samples"},
        lambda r: dict(zip(("count", "samples"), fd_samples(r, 14)),
                       first_index=r.choice([0, 2**32 - 1, r.randrange(2**32)])),
        single("mgw_pack_raw_sample_fd"),
        lambda e, s: [e.raw_samples_fd(s.first_index, sample_list(s, s.count))],
        lambda s: [("RawSampleFD", None)],
        lambda c, d, n, name, s, k: c.lib.mgw_unpack_raw_sample_fd(d, n, s, k)),
    Message(
        "FilteredSampleFD", "mgw_filtered_sample_fd", 64,
        {"Mode": "mode", "Count": "count", "TuneId": "tune_id", "Pending": "pending",
         "IndexStep": "index_step", "FirstIndex": "first_index", "Sample": "samples"},
        lambda r: dict(zip(("count", "samples"), fd_samples(r, 13)), mode=mode_value(r),
                       tune_id=r.randrange(256), pending=r.choice([0, 1, r.randrange(256)]),
                       index_step=r.choice([1, 255, r.randrange(256), r.randrange(1, 256)]),
                       first_index=r.randrange(2**32)),
        single("mgw_pack_filtered_sample_fd"),
        lambda e, s: [e.filtered_samples_fd(s.mode, s.first_index, sample_list(s, s.count),
                                            s.tune_id, s.index_step, s.pending)],
        lambda s: [("FilteredSampleFD", s.mode)],
        lambda c, d, n, name, s, k: c.lib.mgw_unpack_filtered_sample_fd(d, n, s, k)),
]
BY_NAME = {m.name: m for m in MESSAGES}
PACKED = [m for m in MESSAGES if m.gen is not None]


def unpacker_for(dbc_name: str) -> Message:
    """The C description of DBC message ``dbc_name``."""
    if dbc_name.startswith("FilteredSample_M"):
        return BY_NAME["FilteredSample"]
    if dbc_name.startswith("Heartbeat_"):
        return BY_NAME["Heartbeat"]
    return BY_NAME[dbc_name]


FRAME_STATUS = {None: "MGW_FRAME_OK", FrameError.WRONG_LENGTH: "MGW_FRAME_WRONG_LENGTH",
                FrameError.WRONG_CRC: "MGW_FRAME_WRONG_CRC",
                FrameError.BAD_VALUE: "MGW_FRAME_BAD_VALUE"}


# --- pack ------------------------------------------------------------------------------------

N_PACK = 300


def pack_cases(c: CLib, m: Message, seed: int):
    """(struct, C status, C frames, Encoder frames or None) for N_PACK cases of ``m``, with
    the alive counters running per stream as the Encoder's do."""
    rng = random.Random(seed)
    enc = Encoder()
    counters: dict = {}
    for _ in range(N_PACK):
        s = fill(c, m.ctype, m.gen(rng))
        keys = m.keys(s)
        modulus = 256 if m.fd else 15
        status, frames = m.c_pack(c, s, [counters.get(k, 0) for k in keys])
        try:
            expected = m.py_pack(enc, s)  # the values as the struct holds them
        except ValueError:
            expected = None
        if expected is not None:
            for k in keys:
                counters[k] = (counters.get(k, 0) + 1) % modulus
        yield s, status, frames, expected


@pytest.mark.parametrize("name", [m.name for m in PACKED])
def test_pack_matches_the_encoder(c, name):
    m = BY_NAME[name]
    ok = {K["MGW_FRAME_OK"], K["MGW_FRAME_CLAMPED"]}
    outcomes = set()
    for s, status, frames, expected in pack_cases(c, m, seed=seed_of(name)):
        if expected is None:
            assert status == K["MGW_FRAME_BAD_VALUE"], (name, describe(c, m, s))
            outcomes.add("rejected")
            continue
        assert status in ok, (name, status, describe(c, m, s))
        assert frames == [bytes(msg.data) for msg in expected], (name, describe(c, m, s))
        sub = c.ffi.new("uint8_t *")
        for msg in expected:  # the Encoder's ID is the one the C table gives
            kind = c.lib.mgw_frame_classify(msg.arbitration_id, 0, sub)
            assert kind != K["MGW_MSG_NONE"]
            raw = load_database().decode_message(msg.arbitration_id, msg.data,
                                                 decode_choices=False, scaling=False)
            for sig in NOT_AVAILABLE.keys() & raw.keys():  # NotAvailable and the clamp, sent
                if raw[sig] >= K["MGW_NOT_AVAILABLE_RAW"] - 1:
                    outcomes.add(f"{sig}={raw[sig]}")
            if raw.get("MarginValid") == 0:
                outcomes.add("no margin")
        outcomes.add("clamped" if status == K["MGW_FRAME_CLAMPED"] else "ok")
    assert {"ok", "rejected"} <= outcomes, outcomes
    if name == "ModalResult":
        assert "clamped" in outcomes
    if name == "FlutterReport":
        assert {f"{sig}={raw}" for sig in NOT_AVAILABLE
                for raw in (K["MGW_NOT_AVAILABLE_RAW"], K["MGW_NOT_AVAILABLE_RAW"] - 1)} | {
            "no margin"} <= outcomes, outcomes


def seed_of(name: str) -> int:
    return sum(map(ord, name))


def describe(c: CLib, m: Message, s) -> dict:
    out = {}
    for field, _ in c.ffi.typeof(m.ctype).fields:
        value = getattr(s, field)
        out[field] = list(value) if field == "samples" else value
    return out


def test_pack_refuses_counters_out_of_range_and_null(c):
    out = c.ffi.new("uint8_t[64]")
    req = fill(c, "mgw_tune_request", {"mode": 1, "freq_hz": 10.0, "cycles": 3.0})
    assert c.lib.mgw_pack_tune_request(req, 14, out) == K["MGW_FRAME_OK"]
    for counter in (15, 16, 255):
        assert c.lib.mgw_pack_tune_request(req, counter, out) == K["MGW_FRAME_BAD_VALUE"]
    assert c.lib.mgw_pack_tune_request(c.ffi.NULL, 0, out) == K["MGW_FRAME_ERR_NULL"]
    assert c.lib.mgw_pack_tune_request(req, 0, c.ffi.NULL) == K["MGW_FRAME_ERR_NULL"]
    fc = fill(c, "mgw_flight_condition", {"airspeed": 80.0, "sample_index": 7})
    assert c.lib.mgw_pack_flight_condition(fc, 14, out) == K["MGW_FRAME_OK"]
    assert c.lib.mgw_pack_flight_condition(fc, 15, out) == K["MGW_FRAME_BAD_VALUE"]
    assert c.lib.mgw_pack_flight_condition(c.ffi.NULL, 0, out) == K["MGW_FRAME_ERR_NULL"]
    assert c.lib.mgw_pack_flight_condition(fc, 0, c.ffi.NULL) == K["MGW_FRAME_ERR_NULL"]
    fr = fill(c, "mgw_flutter_report", {"margin": 1.0, "margin_sigma": 0.1, "speed": 100.0,
                                        "speed_lo": 90.0, "speed_hi": 110.0})
    out_m = c.ffi.new("uint8_t[8]")
    assert c.lib.mgw_pack_flutter_report(fr, 14, 14, out, out_m) == K["MGW_FRAME_OK"]
    for cw, cm in ((15, 0), (0, 15), (255, 255)):
        assert c.lib.mgw_pack_flutter_report(fr, cw, cm, out, out_m) == K["MGW_FRAME_BAD_VALUE"]
    for args in ((c.ffi.NULL, out, out_m), (fr, c.ffi.NULL, out_m), (fr, out, c.ffi.NULL)):
        assert c.lib.mgw_pack_flutter_report(args[0], 0, 0, args[1], args[2]) == \
            K["MGW_FRAME_ERR_NULL"]
    s = c.ffi.new("mgw_flight_condition *")
    w, mm = c.ffi.new("mgw_flutter_warning *"), c.ffi.new("mgw_flutter_margin_msg *")
    for unpack, msg in ((c.lib.mgw_unpack_flight_condition, s),
                        (c.lib.mgw_unpack_flutter_warning, w),
                        (c.lib.mgw_unpack_flutter_margin, mm)):
        assert unpack(c.ffi.NULL, 8, msg, c.ffi.NULL) == K["MGW_FRAME_ERR_NULL"]
        assert unpack(out, 8, c.ffi.NULL, c.ffi.NULL) == K["MGW_FRAME_ERR_NULL"]
    with pytest.raises(EncodeError):  # cantools' Counter range is 0..14 as well
        load_database().encode_message("TuneRequest", {"CRC": 0, "Counter": 15, "Mode": 1,
                                                       "RequestId": 0, "FreqHz": 1, "Cycles": 1})


def test_rejected_pack_writes_nothing(c):
    out = c.ffi.new("uint8_t[8]", b"\xaa" * 8)
    out_b = c.ffi.new("uint8_t[8]", b"\xbb" * 8)
    r = fill(c, "mgw_modal_result", {"mode": 1, "freq_hz": 10.0, "damping": math.nan})
    assert c.lib.mgw_pack_modal_result(r, 0, 0, out, out_b) == K["MGW_FRAME_BAD_VALUE"]
    assert bytes(c.ffi.buffer(out)) == b"\xaa" * 8 and bytes(c.ffi.buffer(out_b)) == b"\xbb" * 8
    fs = fill(c, "mgw_filtered_sample", {"mode": 2, "value": math.inf})
    assert c.lib.mgw_pack_filtered_sample(fs, 0, out) == K["MGW_FRAME_BAD_VALUE"]
    assert bytes(c.ffi.buffer(out)) == b"\xaa" * 8
    fc = fill(c, "mgw_flight_condition", {"airspeed": math.nan})
    assert c.lib.mgw_pack_flight_condition(fc, 0, out) == K["MGW_FRAME_BAD_VALUE"]
    assert bytes(c.ffi.buffer(out)) == b"\xaa" * 8
    for bad in ({"speed_hi": -1.0}, {"margin": math.inf}, {"margin_sigma": -0.5}, {"level": 3}):
        fr = fill(c, "mgw_flutter_report", {"margin": 1.0, "margin_sigma": 0.1, "speed": 100.0,
                                            "speed_lo": 90.0, "speed_hi": 110.0, **bad})
        assert c.lib.mgw_pack_flutter_report(fr, 0, 0, out, out_b) == K["MGW_FRAME_BAD_VALUE"]
        assert bytes(c.ffi.buffer(out)) == b"\xaa" * 8 and bytes(c.ffi.buffer(out_b)) == b"\xbb" * 8


def test_modal_result_clamps_and_flags_as_the_encoder(c):
    out_a, out_b = c.ffi.new("uint8_t[8]"), c.ffi.new("uint8_t[8]")
    dec = Decoder()
    cases = [(2000.0, 0.01, 0.001, 0.001, 0x04), (10.0, -1.0, 0.02, 0.001, 0x04),
             (10.0, 0.01, math.inf, 0.001, 0x08), (-math.inf, 0.01, 0.02, 7.0, 0x0C),
             (10.0, 0.01, 0.02, 0.001, 0x00)]
    for freq, sigma, damping, dsigma, flags in cases:
        r = fill(c, "mgw_modal_result", {"mode": 3, "index_tag": 7, "status": 1, "freq_hz": freq,
                                         "freq_sigma": sigma, "damping": damping,
                                         "damping_sigma": dsigma})
        status = c.lib.mgw_pack_modal_result(r, 0, 0, out_a, out_b)
        assert status == (K["MGW_FRAME_CLAMPED"] if flags else K["MGW_FRAME_OK"])
        b = dec.decode(can.Message(arbitration_id=0x301, data=bytes(out_b), is_extended_id=False))
        assert b.error is None and b.signals["Status"] == 1 | flags


FLUTTER_POLICY = [
    # (margin, sigma, speed, lo, hi) -> raw (FlutterSpeed, Lo, Hi, MarginValid, Margin, Ratio);
    # NA = NotAvailable (raw 65535)
    ((2.0, 0.5, 100.0, 90.0, 110.0), (10000, 9000, 11000, 1, 2.0, 250)),
    ((math.nan, 0.5, math.nan, math.nan, math.inf), ("NA", "NA", "NA", 0, 0.0, "NA")),
    ((-4.0, math.nan, 700.0, 655.34, math.inf), (65534, 65534, "NA", 1, -4.0, "NA")),
    ((0.0, 1.0, 655.35, 0.0, 655.345), (65534, 0, 65534, 1, 0.0, "NA")),
    ((-0.0, 1.0, -0.0, -0.0, -0.0), (0, 0, 0, 1, -0.0, "NA")),
    ((1e-3, 1.0, 1.0, 0.5, 2.0), (100, 50, 200, 1, f32(1e-3), 65534)),
    ((1.0, math.inf, 1.0, 0.5, 2.0), (100, 50, 200, 1, 1.0, 65534)),
    ((1.0, 0.0, 1.0, 0.5, 2.0), (100, 50, 200, 1, 1.0, 0)),
    ((1e-46, 1.0, 1.0, 0.5, 2.0), (100, 50, 200, 1, 0.0, 65534)),  # Margin underflows to 0
]


@pytest.mark.parametrize("case, raw", FLUTTER_POLICY)
def test_flutter_report_policy_as_the_encoder(c, case, raw):
    """NotAvailable, clamping and MarginValid as mgw_flutter_report documents them; the C pack
    gives the Encoder's bytes (None is NaN for the Encoder) and the C unpack maps raw 65535 back
    to NaN (FlutterSpeedHi: +inf), where the Decoder gives raw * scale."""
    margin, sigma, speed, lo, hi = case
    if c.precision == "float" and margin == 1e-46:
        pytest.skip("1e-46 is 0 as a float: a double-build case")
    r = fill(c, "mgw_flutter_report", {"method": 1, "level": 2, "margin": margin,
                                       "margin_sigma": sigma, "speed": speed, "speed_lo": lo,
                                       "speed_hi": hi})
    status, frames = flutter_pack(c, r, [0, 0])
    assert status == K["MGW_FRAME_OK"]
    args = [None if isinstance(v, float) and math.isnan(v) else v for v in case]
    for enc_args in (case, args):
        assert [bytes(m.data) for m in Encoder().flutter_report(1, 2, *enc_args)] == frames
    status, frames = flutter_pack(c, r, [3, 4])  # counter_w into FlutterWarning, _m into Margin
    assert status == K["MGW_FRAME_OK"]
    db = load_database()
    w = db.decode_message("FlutterWarning", frames[0], decode_choices=False, scaling=False)
    mm = db.decode_message("FlutterMargin", frames[1], decode_choices=False, scaling=False)
    na = K["MGW_NOT_AVAILABLE_RAW"]
    got = (w["FlutterSpeed"], w["FlutterSpeedLo"], w["FlutterSpeedHi"], mm["MarginValid"],
           mm["Margin"], mm["MarginSigmaRatio"])
    want = tuple(na if v == "NA" else v for v in raw)
    assert got == want and math.copysign(1.0, got[4]) == math.copysign(1.0, want[4])
    assert (w["Method"], w["Level"], mm["Method"], w["Counter"], mm["Counter"]) == (1, 2, 1, 3, 4)
    dec = Decoder()
    for data, dbc_name in zip(frames, ("FlutterWarning", "FlutterMargin")):
        assert check_unpack(c, dec, dbc_name, data) == K["MGW_FRAME_OK"]
    uw = c.ffi.new("mgw_flutter_warning *")
    assert c.lib.mgw_unpack_flutter_warning(frames[0], 8, uw, c.ffi.NULL) == K["MGW_FRAME_OK"]
    for field, value, absent in (("speed", want[0], math.nan), ("speed_lo", want[1], math.nan),
                                 ("speed_hi", want[2], math.inf)):
        got_v = getattr(uw, field)
        if value == na:
            assert math.isnan(got_v) if math.isnan(absent) else got_v == absent, field
        else:
            assert got_v == c.real(value * K["MGW_FLUTTER_SPEED_SCALE"]), field


# --- unpack ----------------------------------------------------------------------------------


def c_signals(c: CLib, m: Message, s, data: bytes) -> dict:
    """The C structure as DBC-named signals; float32 signals checked bit for bit here."""
    out = {}
    for sig, field in m.fields.items():
        if field != "samples":
            out[sig] = getattr(s, field)
            if sig == "Value":
                bits = c.ffi.cast("uint32_t *", c.ffi.addressof(s, "value"))[0]
                assert bits == int.from_bytes(data[4:8], "little")
            if sig == "Margin":  # float32 in an mgw_real: bit for bit in float, exact in double
                if c.precision == "float":
                    bits = c.ffi.cast("uint32_t *", c.ffi.addressof(s, "margin"))[0]
                    assert bits == int.from_bytes(data[2:6], "little")
                else:
                    want = struct.unpack("<f", data[2:6])[0]
                    assert (math.isnan(want) and math.isnan(s.margin)) or (
                        s.margin == want
                        and math.copysign(1.0, s.margin) == math.copysign(1.0, want))
            continue
        first = 64 if m.name == "RawSampleFD" else 96
        bits = c.ffi.cast("uint32_t *", s.samples)
        for k in range(c.ffi.typeof(s.samples).length):
            out[f"Sample{k:02d}"] = s.samples[k]
            assert bits[k] == int.from_bytes(data[first // 8 + 4 * k:first // 8 + 4 * k + 4],
                                             "little")
    return out


def same_value(c: CLib, got: float, want: float, scaled: bool) -> bool:
    if isinstance(want, float) and math.isnan(want):
        return math.isnan(got)
    if scaled:
        return got == c.real(want)
    return got == want


def check_unpack(c: CLib, dec: Decoder, dbc_name: str, data: bytes, dlc: int | None = None):
    """C unpack of ``data`` (first ``dlc`` bytes) == Decoder.decode; returns the C status."""
    spec = message_specs()[dbc_name]
    m = unpacker_for(dbc_name)
    dlc = len(data) if dlc is None else dlc
    buf = c.ffi.new("uint8_t[64]", data[:64])
    s = c.ffi.new(f"{m.ctype} *")
    counter = c.ffi.new("uint8_t *", 0xEE)
    status = m.c_unpack(c, buf, dlc, dbc_name, s, counter)
    frame = dec.decode(can.Message(arbitration_id=spec.message.frame_id, data=data[:dlc],
                                   is_extended_id=False, is_fd=spec.message.is_fd))
    assert status == K[FRAME_STATUS[frame.error]], (dbc_name, data.hex(), frame.detail)
    if frame.error in (FrameError.WRONG_LENGTH, FrameError.WRONG_CRC):
        assert counter[0] == 0xEE  # nothing written
        return status
    got = c_signals(c, m, s, data)
    assert counter[0] == frame.signals["Counter"]
    assert set(got) | {"CRC", "Counter"} == set(frame.signals), dbc_name
    raw = spec.message.decode(data[:dlc], decode_choices=False, scaling=False)
    for sig, want in frame.signals.items():
        if sig in ("CRC", "Counter"):
            continue
        if sig in NOT_AVAILABLE and raw[sig] == K["MGW_NOT_AVAILABLE_RAW"]:
            # the Decoder: raw * scale, in range (655.35, 65.535); the C: NaN or +inf
            assert want == raw[sig] * spec.message.get_signal_by_name(sig).scale, (sig, want)
            want = NOT_AVAILABLE[sig]
            assert same_value(c, got[sig], want, False), (dbc_name, sig, got[sig], want)
            continue
        assert same_value(c, got[sig], want, sig in SCALED), (dbc_name, sig, got[sig], want)
    return status


@pytest.mark.parametrize("name", [m.name for m in PACKED])
def test_unpack_of_encoder_frames_matches_the_decoder(c, name):
    m = BY_NAME[name]
    dec = Decoder()
    n = 0
    for _, _, _, expected in pack_cases(c, m, seed=seed_of(name) + 1):
        for msg in expected or ():
            dbc_name = load_database().get_message_by_frame_id(msg.arbitration_id).name
            assert check_unpack(c, dec, dbc_name, bytes(msg.data)) == K["MGW_FRAME_OK"]
            n += 1
    assert n > N_PACK // 2


def random_frame(rng: random.Random, dbc_name: str) -> bytes:
    """Random payload of message ``dbc_name``, often with a NaN/inf float, an FD Count or
    IndexStep at or beyond its limits, or counter 15; valid CRC 9 times out of 10."""
    spec = message_specs()[dbc_name]
    data = bytearray(rng.randbytes(spec.message.length))
    floats = [s for s in spec.message.signals if s.is_float]
    if floats and rng.random() < 0.3:
        sig = rng.choice(floats)
        pattern = rng.choice([0x7FC00000, 0xFFC00000, 0x7F800000, 0xFF800000, 0x7F800001,
                              0x00000001, 0x80000000])
        data[sig.start // 8:sig.start // 8 + 4] = pattern.to_bytes(4, "little")
    na = [s for s in spec.message.signals if s.name in NOT_AVAILABLE]
    if na and rng.random() < 0.5:  # NotAvailable (raw 65535) and the raw just below it
        for sig in na:
            if rng.random() < 0.5:
                raw = rng.choice([K["MGW_NOT_AVAILABLE_RAW"], K["MGW_NOT_AVAILABLE_RAW"] - 1])
                data[sig.start // 8:sig.start // 8 + 2] = raw.to_bytes(2, "little")
    if spec.message.is_fd and rng.random() < 0.5:  # small counts, so NaN slots matter
        shift = 4 if dbc_name == "FilteredSampleFD" else 0
        data[3] = (data[3] & (0x0F << (4 - shift))) | (rng.choice([0, 1, 2, 13, 14, 15]) << shift)
        if dbc_name == "FilteredSampleFD" and rng.random() < 0.3:
            data[5] = rng.choice([0, 1, 255])
    if not spec.message.is_fd and rng.random() < 0.1:
        data[1] |= 0x0F
    if rng.random() < 0.9:
        spec.profile.protect(data, spec.data_id)
    return bytes(data)


def test_unpack_of_random_frames_matches_the_decoder(c):
    rng = random.Random(5)
    dec = Decoder()
    seen = set()
    for dbc_name in message_specs():
        statuses = set()
        for _ in range(60 if dbc_name.startswith("FilteredSample_M") else 250):
            statuses.add(check_unpack(c, dec, dbc_name, random_frame(rng, dbc_name)))
        seen |= statuses
        assert K["MGW_FRAME_OK"] in statuses, dbc_name
    assert {K["MGW_FRAME_WRONG_CRC"], K["MGW_FRAME_BAD_VALUE"]} <= seen


def test_unpack_bad_values(c):
    """BAD_VALUE with a valid CRC, and the structure filled regardless (as the Decoder)."""
    dec = Decoder()
    data = bytearray(8)
    data[1] = 15  # counter 15: never sent
    PROFILE_11.protect(data, 0x5080)
    assert check_unpack(c, dec, "TuneRequest", bytes(data)) == K["MGW_FRAME_BAD_VALUE"]
    data = bytearray(8)
    data[4:8] = struct.pack("<f", math.nan)
    PROFILE_11.protect(data, 0x5203)
    assert check_unpack(c, dec, "FilteredSample_M03", bytes(data)) == K["MGW_FRAME_BAD_VALUE"]
    data = bytearray(8)
    data[7] = 9  # AckStatus 9: in the DBC range 0..15, no name: OK, as in the Decoder
    PROFILE_11.protect(data, 0x5081)
    assert check_unpack(c, dec, "TuneAck", bytes(data)) == K["MGW_FRAME_OK"]
    enc = Encoder()
    fd = bytearray(enc.raw_samples_fd(5, [1.0, 2.0]).data)
    fd[8 + 3 * 4:8 + 4 * 4] = struct.pack("<f", math.nan)  # NaN in padding slot 3: fine
    PROFILE_05.protect(fd, 0x5101)
    assert check_unpack(c, dec, "RawSampleFD", bytes(fd)) == K["MGW_FRAME_OK"]
    fd[8 + 1 * 4:8 + 2 * 4] = struct.pack("<f", math.inf)  # in valid slot 1: bad
    PROFILE_05.protect(fd, 0x5101)
    assert check_unpack(c, dec, "RawSampleFD", bytes(fd)) == K["MGW_FRAME_BAD_VALUE"]
    data = bytearray(enc.flight_condition(5, 655.35).data)
    data[1] |= 0x0F  # counter 15
    PROFILE_11.protect(data, 0x5180)
    assert check_unpack(c, dec, "FlightCondition", bytes(data)) == K["MGW_FRAME_BAD_VALUE"]
    warning, margin = (bytearray(f.data) for f in enc.flutter_report(
        0, 1, 2.0, 0.1, math.nan, math.nan, math.inf))
    assert check_unpack(c, dec, "FlutterWarning", bytes(warning)) == K["MGW_FRAME_OK"]
    assert check_unpack(c, dec, "FlutterMargin", bytes(margin)) == K["MGW_FRAME_OK"]
    for method, level, want in ((1, 2, "OK"), (2, 0, "BAD_VALUE"), (3, 2, "BAD_VALUE"),
                                (0, 3, "BAD_VALUE")):
        data = bytearray(warning)
        data[1] = (data[1] & 0x0F) | method << 4 | level << 6  # outside the DBC ranges: bad
        PROFILE_11.protect(data, 0x5302)
        assert check_unpack(c, dec, "FlutterWarning", bytes(data)) == K[f"MGW_FRAME_{want}"]
    for method, valid, value, want in ((1, 1, 3.0, "OK"), (0, 0, 3.0, "OK"),
                                       (2, 1, 3.0, "BAD_VALUE"), (1, 1, math.nan, "BAD_VALUE"),
                                       (1, 0, -math.inf, "BAD_VALUE")):
        data = bytearray(margin)
        data[1] = (data[1] & 0x0F) | method << 4 | valid << 6
        data[2:6] = struct.pack("<f", value)
        PROFILE_11.protect(data, 0x5303)
        assert check_unpack(c, dec, "FlutterMargin", bytes(data)) == K[f"MGW_FRAME_{want}"]


@pytest.mark.parametrize("dbc_name", ["TuneRequest", "TuneAck", "RawSample", "FilteredSample_M07",
                                      "ModalResultA", "ModalResultB", "Heartbeat_GATEWAY",
                                      "FlightCondition", "FlutterWarning", "FlutterMargin",
                                      "RawSampleFD", "FilteredSampleFD"])
def test_every_wrong_length_is_rejected(c, dbc_name):
    dec = Decoder()
    data = random_frame(random.Random(2), dbc_name)
    data = data + bytes(64 - len(data))
    right = message_specs()[dbc_name].message.length
    for dlc in range(65):
        status = check_unpack(c, dec, dbc_name, data, dlc)
        if dlc != right:
            assert status == K["MGW_FRAME_WRONG_LENGTH"], dlc


def valid_frames(dbc_name: str, n: int, seed: int) -> list[bytes]:
    rng = random.Random(seed)
    spec = message_specs()[dbc_name]
    out = []
    while len(out) < n:
        data = bytearray(random_frame(rng, dbc_name))
        spec.profile.protect(data, spec.data_id)
        out.append(bytes(data))
    return out


@pytest.mark.parametrize("dbc_name", list(message_specs()))
def test_every_single_bit_flip_is_wrong_crc(c, dbc_name):
    m = unpacker_for(dbc_name)
    s = c.ffi.new(f"{m.ctype} *")
    for data in valid_frames(dbc_name, 3, seed=len(dbc_name)):
        buf = c.ffi.new("uint8_t[64]", data)
        assert m.c_unpack(c, buf, len(data), dbc_name, s, c.ffi.NULL) in (
            K["MGW_FRAME_OK"], K["MGW_FRAME_BAD_VALUE"])
        for bit in range(8 * len(data)):
            flipped = bytearray(data)
            flipped[bit // 8] ^= 1 << (bit % 8)
            buf = c.ffi.new("uint8_t[64]", bytes(flipped))
            assert m.c_unpack(c, buf, len(data), dbc_name, s, c.ffi.NULL) == \
                K["MGW_FRAME_WRONG_CRC"], bit


@pytest.mark.parametrize("dbc_name", ["TuneRequest", "TuneAck", "FilteredSample_M00",
                                      "ModalResultA", "ModalResultB", "Heartbeat_GATEWAY",
                                      "FlightCondition", "FlutterWarning", "FlutterMargin"])
def test_every_double_bit_flip_of_a_classic_frame_is_wrong_crc(c, dbc_name):
    m = unpacker_for(dbc_name)
    s = c.ffi.new(f"{m.ctype} *")
    data = valid_frames(dbc_name, 1, seed=9)[0]
    buf = c.ffi.new("uint8_t[8]")
    for i, j in itertools.combinations(range(64), 2):
        flipped = bytearray(data)
        flipped[i // 8] ^= 1 << (i % 8)
        flipped[j // 8] ^= 1 << (j % 8)
        buf[0:8] = bytes(flipped)
        assert m.c_unpack(c, buf, 8, dbc_name, s, c.ffi.NULL) == K["MGW_FRAME_WRONG_CRC"], (i, j)


def test_masquerade_under_another_mode_or_node_is_wrong_crc(c):
    enc = Encoder()
    s = c.ffi.new("mgw_filtered_sample *")
    data = bytes(enc.filtered_sample(1, 100, 2.5, tune_id=3).data)
    assert c.lib.mgw_unpack_filtered_sample(data, 8, 1, s, c.ffi.NULL) == K["MGW_FRAME_OK"]
    assert s.mode == 1
    for mode in range(16):
        if mode != 1:
            assert c.lib.mgw_unpack_filtered_sample(data, 8, mode, s, c.ffi.NULL) == \
                K["MGW_FRAME_WRONG_CRC"]
    assert c.lib.mgw_unpack_filtered_sample(data, 8, 16, s, c.ffi.NULL) == K["MGW_FRAME_BAD_VALUE"]
    h = c.ffi.new("mgw_heartbeat *")
    data = bytes(enc.status("DAQ", 5, 1).data)
    assert c.lib.mgw_unpack_heartbeat(data, 8, 1, h, c.ffi.NULL) == K["MGW_FRAME_OK"]
    assert c.lib.mgw_unpack_heartbeat(data, 8, 3, h, c.ffi.NULL) == K["MGW_FRAME_WRONG_CRC"]
    assert c.lib.mgw_unpack_heartbeat(data, 8, 0, h, c.ffi.NULL) == K["MGW_FRAME_BAD_VALUE"]
    ta = c.ffi.new("mgw_tune_ack *")  # a TuneRequest is not a TuneAck
    data = bytes(enc.tune_request(1, 12.5, 3.0, 4).data)
    assert c.lib.mgw_unpack_tune_ack(data, 8, ta, c.ffi.NULL) == K["MGW_FRAME_WRONG_CRC"]
    w, m = (bytes(f.data) for f in enc.flutter_report(1, 1, 2.0, 0.1, 100.0, 90.0, 110.0))
    fw, fm = c.ffi.new("mgw_flutter_warning *"), c.ffi.new("mgw_flutter_margin_msg *")
    assert c.lib.mgw_unpack_flutter_warning(w, 8, fw, c.ffi.NULL) == K["MGW_FRAME_OK"]
    assert c.lib.mgw_unpack_flutter_margin(m, 8, fm, c.ffi.NULL) == K["MGW_FRAME_OK"]
    assert c.lib.mgw_unpack_flutter_margin(w, 8, fm, c.ffi.NULL) == K["MGW_FRAME_WRONG_CRC"]
    assert c.lib.mgw_unpack_flutter_warning(m, 8, fw, c.ffi.NULL) == K["MGW_FRAME_WRONG_CRC"]
    fc = c.ffi.new("mgw_flight_condition *")  # a RawSample is not a FlightCondition
    data = bytes(enc.raw_sample(3, 1.5).data)
    assert c.lib.mgw_unpack_flight_condition(data, 8, fc, c.ffi.NULL) == K["MGW_FRAME_WRONG_CRC"]


# --- E2E receive check -----------------------------------------------------------------------

E2E_NAMES = {E2EStatus.OK: "MGW_E2E_OK", E2EStatus.REPEATED: "MGW_E2E_REPEATED",
             E2EStatus.OK_SOME_LOST: "MGW_E2E_OK_SOME_LOST",
             E2EStatus.WRONG_SEQUENCE: "MGW_E2E_WRONG_SEQUENCE",
             E2EStatus.WRONG_CRC: "MGW_E2E_WRONG_CRC", E2EStatus.NO_NEW_DATA: "MGW_E2E_NO_NEW_DATA"}


def c_counters(chk) -> dict:
    cnt = chk.counters
    return {"ok": cnt.ok, "repeated": cnt.repeated, "ok_some_lost": cnt.ok_some_lost,
            "wrong_sequence": cnt.wrong_sequence, "wrong_crc": cnt.wrong_crc,
            "no_new_data": cnt.no_new_data, "lost": cnt.lost}


@pytest.mark.parametrize("dbc_name, max_delta", [("FilteredSample_M03", 3), ("TuneAck", 1),
                                                 ("ModalResultB", 14), ("RawSampleFD", 3),
                                                 ("FilteredSampleFD", 255),
                                                 ("FlightCondition", 3), ("FlutterWarning", 2),
                                                 ("FlutterMargin", 5)])
def test_e2e_checker_matches_python(c, dbc_name, max_delta):
    spec = message_specs()[dbc_name]
    profile = spec.profile
    modulus = profile.counter_modulus
    timeout = 7
    py = E2EChecker(spec.data_id, profile, max_delta, timeout=timeout)
    chk = c.ffi.new("mgw_e2e_checker *")
    via_unpack = c.ffi.new("mgw_e2e_checker *")  # unpack + check_counter / record_wrong_crc
    prof = K["MGW_E2E_P11"] if profile is PROFILE_11 else K["MGW_E2E_P05"]
    assert c.lib.mgw_e2e_init(chk, spec.data_id, prof, max_delta, timeout) == K["MGW_FRAME_OK"]
    assert c.lib.mgw_e2e_init(via_unpack, spec.data_id, prof, max_delta, timeout) == 0
    m = unpacker_for(dbc_name)
    s = c.ffi.new(f"{m.ctype} *")
    lost, lost2, unpacked = c.ffi.new("uint8_t *"), c.ffi.new("uint8_t *"), c.ffi.new("uint8_t *")
    rng = random.Random(max_delta)
    counter, now = 0, 1000
    seen = set()
    for _ in range(1500):
        now += rng.choice([0, 1, 1, 1, 2, 3, 6, 8, 20])
        if rng.random() < 0.15:
            want = py.poll(now=now)
            got = c.lib.mgw_e2e_poll(chk, now)
            assert got == (K["MGW_E2E_NONE"] if want is None else K[E2E_NAMES[want]])
            assert c.lib.mgw_e2e_poll(via_unpack, now) == got
            seen.add(want)
            continue
        r = rng.random()
        if r < 0.6:
            counter = (counter + 1) % modulus
        elif r < 0.7:
            pass  # repeated
        elif r < 0.9:
            counter = (counter + rng.randint(2, max_delta + 2)) % modulus
        else:
            counter = rng.randrange(16 if profile is PROFILE_11 else 256)  # 15: never sent
        data = bytearray(rng.randbytes(spec.message.length))
        if profile is PROFILE_11:
            data[1] = (data[1] & 0xF0) | counter
        else:
            data[2] = counter
        profile.protect(data, spec.data_id)
        if rng.random() < 0.05:
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        length = len(data)
        short = rng.random() < 0.02
        if short:  # the checker on its own takes any length, as E2EChecker.check
            length = rng.randrange(len(data))
        want = py.check(bytes(data[:length]), now=now)
        buf = c.ffi.new("uint8_t[64]", bytes(data))
        got = c.lib.mgw_e2e_check(chk, buf, length, now, lost)
        assert (got, lost[0]) == (K[E2E_NAMES[want.status]], want.lost), (counter, want)
        seen.add(want.status)
        if not short:
            status = m.c_unpack(c, buf, length, dbc_name, s, unpacked)
            if status == K["MGW_FRAME_WRONG_CRC"]:
                got2 = c.lib.mgw_e2e_record_wrong_crc(via_unpack)
                lost2[0] = 0
            else:
                assert status in (K["MGW_FRAME_OK"], K["MGW_FRAME_BAD_VALUE"])
                got2 = c.lib.mgw_e2e_check_counter(via_unpack, unpacked[0], now, lost2)
            assert (got2, lost2[0]) == (got, lost[0])
    assert c_counters(chk) == {k: v for k, v in py.counters.as_dict().items() if k != "errors"}
    assert c.lib.mgw_e2e_errors(c.ffi.addressof(chk, "counters")) == py.counters.errors
    assert {E2EStatus.OK, E2EStatus.REPEATED, E2EStatus.WRONG_CRC, E2EStatus.NO_NEW_DATA} <= seen
    if max_delta < modulus - 1:
        assert E2EStatus.WRONG_SEQUENCE in seen
    if max_delta > 1:
        assert E2EStatus.OK_SOME_LOST in seen


def test_e2e_init_rejects_what_python_rejects(c):
    chk = c.ffi.new("mgw_e2e_checker *")
    for profile, modulus, prof in ((PROFILE_11, 15, K["MGW_E2E_P11"]),
                                   (PROFILE_05, 256, K["MGW_E2E_P05"])):
        for max_delta in sorted({0, 1, modulus - 1, min(modulus, 255), 255}):
            try:
                E2EChecker(0x5000, profile, max_delta)
                want = K["MGW_FRAME_OK"]
            except ValueError:
                want = K["MGW_FRAME_BAD_VALUE"]
            assert c.lib.mgw_e2e_init(chk, 0x5000, prof, max_delta, 0) == want, (prof, max_delta)
    assert c.lib.mgw_e2e_init(chk, 0x5000, 7, 3, 0) == K["MGW_FRAME_BAD_VALUE"]
    assert c.lib.mgw_e2e_init(c.ffi.NULL, 0x5000, 11, 3, 0) == K["MGW_FRAME_ERR_NULL"]
    assert c.lib.mgw_e2e_init_msg(chk, K["MGW_MSG_FILTERED_SAMPLE"], 5, 50) == K["MGW_FRAME_OK"]
    assert (chk.data_id, chk.profile, chk.max_delta, chk.timeout) == (0x5205, 11, 3, 50)
    assert c.lib.mgw_e2e_init_msg(chk, K["MGW_MSG_HEARTBEAT"], 4, 0) == K["MGW_FRAME_BAD_VALUE"]
    for kind, data_id in (("MGW_MSG_FLIGHT_CONDITION", 0x5180), ("MGW_MSG_FLUTTER_WARNING", 0x5302),
                          ("MGW_MSG_FLUTTER_MARGIN", 0x5303)):
        assert c.lib.mgw_e2e_init_msg(chk, K[kind], 9, 500) == K["MGW_FRAME_OK"]  # sub ignored
        assert (chk.data_id, chk.profile, chk.max_delta, chk.timeout) == (data_id, 11, 3, 500)


def test_e2e_without_timeout_never_reports_no_new_data(c):
    chk = c.ffi.new("mgw_e2e_checker *")
    c.lib.mgw_e2e_init(chk, 0x5080, 11, 3, 0)
    data = bytearray(8)
    PROFILE_11.protect(data, 0x5080)
    assert c.lib.mgw_e2e_check(chk, bytes(data), 8, 0, c.ffi.NULL) == K["MGW_E2E_OK"]
    assert c.lib.mgw_e2e_poll(chk, 2**31) == K["MGW_E2E_NONE"]


def test_e2e_frames_too_short_for_the_profile_are_wrong_crc(c):
    """E2EProfile.crc_ok: P11 needs 2 bytes, P05 4 (cantools' Profile 5 CRC), even when the
    bytes that are there would match."""
    for profile, prof, length in ((PROFILE_11, K["MGW_E2E_P11"], 1),
                                  (PROFILE_05, K["MGW_E2E_P05"], 3)):
        for n in range(length + 2):
            data = bytearray(random.Random(n).randbytes(n))
            if profile is PROFILE_11 and n >= 1:
                data[0] = c.lib.mgw_e2e_p11_crc(bytes(data), n, 0x5100)
            if profile is PROFILE_05 and n >= 2:
                crc = c.lib.mgw_e2e_p05_crc(bytes(data), n, 0x5100)
                data[0:2] = crc.to_bytes(2, "little")
            py = E2EChecker(0x5100, profile).check(bytes(data), now=0.0)
            chk = c.ffi.new("mgw_e2e_checker *")
            c.lib.mgw_e2e_init(chk, 0x5100, prof, 3, 0)
            buf = c.ffi.new("uint8_t[8]", bytes(data))
            assert c.lib.mgw_e2e_check(chk, buf, n, 0, c.ffi.NULL) == K[E2E_NAMES[py.status]], n
            assert (py.status is E2EStatus.WRONG_CRC) == (n <= length), n


def test_e2e_timeout_across_the_tick_wrap(c):
    chk = c.ffi.new("mgw_e2e_checker *")
    c.lib.mgw_e2e_init(chk, 0x5080, 11, 3, 100)
    data = bytearray(8)
    PROFILE_11.protect(data, 0x5080)
    start = 2**32 - 30
    assert c.lib.mgw_e2e_check(chk, bytes(data), 8, start, c.ffi.NULL) == K["MGW_E2E_OK"]
    assert c.lib.mgw_e2e_poll(chk, (start + 99) % 2**32) == K["MGW_E2E_NONE"]
    assert c.lib.mgw_e2e_poll(chk, (start + 100) % 2**32) == K["MGW_E2E_NO_NEW_DATA"]
    assert c.lib.mgw_e2e_poll(chk, (start + 150) % 2**32) == K["MGW_E2E_NONE"]
    assert c.lib.mgw_e2e_poll(chk, (start + 200) % 2**32) == K["MGW_E2E_NO_NEW_DATA"]


# --- compile checks --------------------------------------------------------------------------


def compile_all(tmp_path, compiler: str, flags: list[list[str]]):
    """Compile each library file (csrc/mgw_frames.c, mgw_e2e.c and the generated mgw_dbc.c)
    alone with each flag set, in double and float, two at a time; every build must pass the
    kernel's warning flags (-Werror). The generated file is held to the same flags."""
    if shutil.which(compiler) is None:
        pytest.skip(f"{compiler} not found on PATH")
    cmds = [compile_cmd(compiler, str(tmp_path / f"frames{k}.o"), precision, [*extra, "-c"],
                        [source])
            for k, (source, extra, precision) in enumerate(
                itertools.product(LIB_SOURCES, flags, ("double", "float")))]
    for pair in range(0, len(cmds), 2):
        jobs = [(cmd, subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                       text=True)) for cmd in cmds[pair:pair + 2]]
        for cmd, job in jobs:
            _, err = job.communicate(timeout=120)
            assert job.returncode == 0, f"{' '.join(cmd)}\n{err}"


def test_host_build_is_warning_clean(tmp_path):
    # -O2 is the shared library of the fixture, built with the same flags
    compile_all(tmp_path, "gcc", [[opt] for opt in ("-O0", "-O3")])


def test_cortex_m4_build_is_warning_clean(tmp_path):
    # -O2 is the image of test_cortex_m4_image_matches_the_host, built with the same flags
    compile_all(tmp_path, "arm-none-eabi-gcc",
                [[*ARM, "-Os", "-fno-math-errno", "-ffp-contract=off"]])


def m4_problem() -> str | None:
    for tool in ("arm-none-eabi-gcc", "qemu-system-arm"):
        if shutil.which(tool) is None:
            return f"{tool} not found on PATH"
    found = subprocess.run(["arm-none-eabi-gcc", *ARM[:-1], "-print-file-name=libc_nano.a"],
                           capture_output=True, text=True).stdout.strip()
    if not os.path.isabs(found):
        return "newlib for arm-none-eabi (libnewlib-arm-none-eabi) not installed"
    return None


M4_N, M4_SEED = 1500, 12345


def test_cortex_m4_image_matches_the_host(c, tmp_path):
    """csrc/mgw_frames.c on a Cortex-M4F (QEMU mps2-an386, newlib, software double) packs,
    unpacks and checks exactly as the host library: the same digest of every kind's workout
    (tests/c/frames_vectors.c). The firmware's float build only, to keep the test short (the
    double build gives identical digests as well)."""
    if c.precision != "float":
        pytest.skip("the Cortex-M4 image is checked in the firmware's float build")
    problem = m4_problem()
    if problem:
        pytest.skip(problem)
    elf, out = str(tmp_path / "frames_m4.elf"), str(tmp_path / "frames_m4.out")
    defines = ["-DMGW_USE_FLOAT"] if c.precision == "float" else []
    cmd = ["arm-none-eabi-gcc", *ARM, *WARN, "-O2", "-fno-math-errno", "-ffp-contract=off",
           *defines, f"-DFRAMES_N={M4_N}u", f"-DFRAMES_SEED={M4_SEED}u", f"-I{CSRC}",
           f"-I{TESTS_C}", f"-I{FIRMWARE}", "-ffunction-sections", "-fdata-sections",
           *LIB_SOURCES, VECTORS,
           os.path.join(TESTS_C, "frames_m4_main.c"), os.path.join(FIRMWARE, "startup.c"),
           os.path.join(FIRMWARE, "semihost.c"), "-nostartfiles", "--specs=nano.specs",
           "--specs=nosys.specs", "-T", os.path.join(FIRMWARE, "mps2_an386.ld"),
           "-Wl,--gc-sections", "-lm", "-o", elf]
    built = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert built.returncode == 0, f"{' '.join(cmd)}\n{built.stderr}"
    run = subprocess.run(["qemu-system-arm", "-M", "mps2-an386", "-cpu", "cortex-m4", "-display",
                          "none", "-monitor", "none", "-serial", "none", "-chardev",
                          f"file,id=semihost,path={out}", "-semihosting-config",
                          "enable=on,target=native,chardev=semihost", "-kernel", elf],
                         capture_output=True, text=True, timeout=60)
    with open(out) as f:
        lines = f.read().splitlines()
    assert run.returncode == 0, f"QEMU exit {run.returncode}: {lines[-3:]} {run.stderr[-500:]}"
    host = [f"digest {k:02d} {c.lib.frames_vector_digest(k, M4_N, M4_SEED):08x}"
            for k in range(1, 12)]
    assert lines == host
