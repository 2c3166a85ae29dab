"""cffi builders (API mode, out of line) for the C kernel in ``csrc/``.

``pip install .`` runs these through the ``cffi_modules`` of ``setup.py`` and places two
extensions inside the package: ``gateway._mgw_kernel`` (double, the default) and
``gateway._mgw_kernel_f32`` (the single-precision firmware build, for comparison), and the
C frame codec as ``gateway.protocol._mgw_frames`` (CRCs and the per-frame hot paths).
"""

from __future__ import annotations

import os

from cffi import FFI

HERE = os.path.dirname(os.path.abspath(__file__))
CSRC = os.path.relpath(os.path.join(HERE, os.pardir, "csrc"))
SOURCES = ["mgw_wavelet.c", "mgw_ar2.c", "mgw_modal.c", "mgw_mode.c", "mgw_tracker.c"]

CDEF = """
typedef REAL mgw_real;

#define MGW_EST_RIV ...
#define MGW_EST_LS ...
#define MGW_MAX_TAPS ...
#define MGW_MAX_HIST ...
#define MGW_ACT_NONE ...
#define MGW_ACT_START ...
#define MGW_ACT_SWAP ...

typedef struct {
    mgw_real fs;
    mgw_real f0;
    mgw_real cycles;
    mgw_real memory_s;
    mgw_real tolerance;
    mgw_real min_retune_s;
    mgw_real samples_per_period;
    int estimator;
    int adapt;
} mgw_mode_config;

typedef struct {
    uint64_t index;
    mgw_real freq_hz;
    mgw_real damping;
    mgw_real freq_sigma_hz;
    mgw_real damping_sigma;
    mgw_real wavelet_freq_hz;
    uint32_t status;
} mgw_estimate;

typedef struct {
    mgw_real taps[...];
    uint32_t len;
    uint32_t half;
    mgw_real fw;
    ...;
} mgw_wavelet;

typedef struct {
    mgw_real lambda;
    uint32_t q;
    mgw_real theta[2];
    mgw_real cov[3];
    ...;
} mgw_ar2;

typedef struct {
    mgw_mode_config cfg;
    uint32_t decim;
    mgw_real td;
    mgw_real fw;
    mgw_real fw_min;
    mgw_real fw_max;
    mgw_ar2 est;
    int pending;
    mgw_real fw_pending;
    uint32_t q_pending;
    uint32_t pcount;
    uint32_t retunes;
    ...;
} mgw_mode;

typedef struct {
    mgw_mode mode;
    mgw_wavelet filt[2];
    uint32_t active;
    int pending;
    uint64_t index;
    ...;
} mgw_tracker;

void mgw_mode_config_default(mgw_mode_config *cfg, mgw_real fs, mgw_real f0);
int mgw_mode_init(mgw_mode *m, const mgw_mode_config *cfg);
uint32_t mgw_mode_ma_order(const mgw_mode *m, mgw_real fw);
int mgw_mode_update(mgw_mode *m, mgw_real y, mgw_real y_pending, int has_pending,
                    mgw_estimate *out);
int mgw_mode_retarget(mgw_mode *m, mgw_real fw);
void mgw_mode_cancel_retune(mgw_mode *m);
void mgw_mode_flag(mgw_mode *m, uint32_t bits);

int mgw_wavelet_design(mgw_wavelet *w, mgw_real fs, mgw_real fw, mgw_real cycles);
uint32_t mgw_wavelet_half_length(mgw_real fs, mgw_real fw, mgw_real cycles);
mgw_real mgw_wavelet_bandwidth(mgw_real cycles);

int mgw_tracker_init(mgw_tracker *t, const mgw_mode_config *cfg);
size_t mgw_tracker_max_estimates(const mgw_tracker *t, size_t n);
size_t mgw_tracker_process(mgw_tracker *t, const mgw_real *x, size_t n, mgw_estimate *out,
                           size_t cap, size_t *consumed);
"""


def make_builder(module: str, real: str, macros: list[tuple[str, str | None]]) -> FFI:
    ffi = FFI()
    ffi.cdef(CDEF.replace("REAL", real))
    ffi.set_source(
        module,
        '#include "mgw_tracker.h"\n',
        sources=[os.path.join(CSRC, name) for name in SOURCES],
        include_dirs=[CSRC],
        define_macros=macros,
        extra_compile_args=["-std=c99", "-O3", "-funroll-loops", "-fno-math-errno"],
        libraries=["m"],
    )
    return ffi


FRAMES_CDEF = """
#define MGW_FRAME_OK ...
#define MGW_FRAME_CLAMPED ...
#define MGW_FRAME_WRONG_LENGTH ...
#define MGW_FRAME_WRONG_CRC ...
#define MGW_FRAME_BAD_VALUE ...
typedef struct { float value; uint16_t sample_index; uint8_t mode; uint8_t tune_id;
                 uint8_t pending; } mgw_filtered_sample;
typedef struct { double freq_hz; double freq_sigma; double damping; double damping_sigma;
                 uint8_t mode; uint8_t index_tag; uint8_t status; } mgw_modal_result;
int mgw_unpack_filtered_sample(const uint8_t in[8], uint8_t dlc, uint8_t mode,
                               mgw_filtered_sample *msg, uint8_t *counter);
int mgw_pack_modal_result(const mgw_modal_result *msg, uint8_t counter_a, uint8_t counter_b,
                          uint8_t out_a[8], uint8_t out_b[8]);
uint8_t mgw_e2e_p11_crc(const uint8_t *data, size_t len, uint16_t data_id);
uint16_t mgw_e2e_p05_crc(const uint8_t *data, size_t len, uint16_t data_id);
"""


def make_frames_builder() -> FFI:
    """The C frame codec (csrc/mgw_frames.c, double build) for the protocol's hot paths."""
    ffi = FFI()
    ffi.cdef(FRAMES_CDEF)
    ffi.set_source(
        "gateway.protocol._mgw_frames",
        '#include "mgw_frames.h"\n',
        sources=[os.path.join(CSRC, "mgw_frames.c")],
        include_dirs=[CSRC],
        extra_compile_args=["-std=c99", "-O2", "-fno-math-errno"],
        libraries=["m"],
    )
    return ffi


ffibuilder = make_builder("gateway._mgw_kernel", "double", [])
ffibuilder_frames = make_frames_builder()
ffibuilder_f32 = make_builder("gateway._mgw_kernel_f32", "float", [("MGW_USE_FLOAT", None)])

if __name__ == "__main__":  # pragma: no cover
    ffibuilder.compile(verbose=True)
    ffibuilder_f32.compile(verbose=True)
    ffibuilder_frames.compile(verbose=True)
