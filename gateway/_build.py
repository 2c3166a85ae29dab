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
SOURCES = ["mgw_wavelet.c", "mgw_ar2.c", "mgw_modal.c", "mgw_mode.c", "mgw_rescan.c", "mgw_tracker.c", "mgw_flutter.c", "mgw_flutter_monitor.c",
           "mgw_pair.c", "mgw_scan.c", "mgw_separation.c"]
#: The frame codec: its API, the E2E half, and the bit layout generated from the DBC
#: (csrc/mgw_dbc.c, scripts/generate_frames_c.py).
FRAMES_SOURCES = ["mgw_frames.c", "mgw_e2e.c", "mgw_dbc.c"]
#: Extra compiler flags from the environment, after the builders' own (``MGW_EXTRA_CFLAGS=-O1``
#: builds faster for ``make mutation``; without -ffast-math the results are the same bits).
EXTRA_CFLAGS = os.environ.get("MGW_EXTRA_CFLAGS", "").split()

CDEF = """
typedef REAL mgw_real;

#define MGW_EST_RIV ...
#define MGW_EST_LS ...
#define MGW_MAX_TAPS ...
#define MGW_MAX_HIST ...
#define MGW_ACT_NONE ...
#define MGW_ACT_START ...
#define MGW_ACT_SWAP ...
#define MGW_ST_WARMUP ...
#define MGW_ST_NO_EXCITATION ...
#define MGW_ST_REAL_POLES ...
#define MGW_ST_UNSTABLE ...
#define MGW_ST_RETUNING ...
#define MGW_ST_RETUNED ...
#define MGW_ST_CLAMPED ...
#define MGW_ST_BAD_INPUT ...
#define MGW_ST_HELD ...
#define MGW_ST_COV_FALLBACK ...
#define MGW_ST_INVALID_MASK ...
#define MGW_OK ...
#define MGW_ERR_NULL ...
#define MGW_ERR_FS ...
#define MGW_ERR_FREQ ...
#define MGW_ERR_CYCLES ...
#define MGW_ERR_MEMORY ...
#define MGW_ERR_TOLERANCE ...
#define MGW_ERR_TAPS ...
#define MGW_ERR_ESTIMATOR ...
#define MGW_ERR_SPP ...
#define MGW_ERR_INTERVAL ...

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
    int rescan;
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
    mgw_real phist[...];
    int reacquiring;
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
void mgw_mode_reject_reacquisition(mgw_mode *m);
int mgw_mode_retune_now(mgw_mode *m, const mgw_real *hist, uint32_t n);
void mgw_mode_flag(mgw_mode *m, uint32_t bits);

typedef struct {
    mgw_real freq_hz;
    mgw_real damping;
    mgw_real freq_sigma_hz;
    mgw_real damping_sigma;
} mgw_modal;
uint32_t mgw_modal_estimate(const mgw_real theta[2], const mgw_real cov[3], mgw_real td,
                            mgw_modal *out);

typedef struct {
    mgw_real fs;
    mgw_real f_lo;
    mgw_real f_hi;
    mgw_real memory_s;
    mgw_real samples_per_period;
    uint32_t lag;
    uint32_t instruments;
} mgw_pair_config;
typedef struct {
    uint64_t index;
    mgw_real freq_hz[2];
    mgw_real damping[2];
    mgw_real freq_sigma_hz[2];
    mgw_real damping_sigma[2];
    uint32_t status[2];
} mgw_pair_estimate;
typedef struct {
    uint32_t decim;
    mgw_real td;
    mgw_real theta[4];
    mgw_real cov[16];
    ...;
} mgw_pair;
#define MGW_PAIR_MAX_LAG ...
#define MGW_PAIR_MAX_INST ...
void mgw_pair_config_default(mgw_pair_config *cfg, mgw_real fs, mgw_real f_lo, mgw_real f_hi);
int mgw_pair_init(mgw_pair *p, const mgw_pair_config *cfg);
size_t mgw_pair_max_estimates(const mgw_pair *p, size_t n);
size_t mgw_pair_process(mgw_pair *p, const mgw_real *x, size_t n, mgw_pair_estimate *out,
                        size_t cap, size_t *consumed);

int mgw_wavelet_design(mgw_wavelet *w, mgw_real fs, mgw_real fw, mgw_real cycles);
typedef struct {
    mgw_real buf[...];
    uint32_t pos;
    ...;
} mgw_ring;
void mgw_ring_reset(mgw_ring *r);
uint32_t mgw_ring_append(mgw_ring *r, const mgw_real *x, uint32_t n);
mgw_real mgw_wavelet_apply(const mgw_wavelet *w, const mgw_ring *r);
mgw_real mgw_wavelet_apply_back(const mgw_wavelet *w, const mgw_ring *r, uint32_t back);
uint32_t mgw_rescan_instants(mgw_real fs, mgw_real cycles, uint32_t decim, mgw_real lo,
                             uint32_t wanted);
mgw_real mgw_rescan(const mgw_ring *r, mgw_wavelet *scratch, mgw_real fs, mgw_real cycles,
                    uint32_t decim, uint32_t wanted, mgw_real td, mgw_real fw, mgw_real target,
                    mgw_real fmin, mgw_real fmax);
uint32_t mgw_wavelet_half_length(mgw_real fs, mgw_real fw, mgw_real cycles);
mgw_real mgw_wavelet_bandwidth(mgw_real cycles);

double mgw_config_spp_min(void);
double mgw_config_spp_max(void);
double mgw_config_retune_interval_memories(void);

int mgw_tracker_init(mgw_tracker *t, const mgw_mode_config *cfg);
size_t mgw_tracker_max_estimates(const mgw_tracker *t, size_t n);
size_t mgw_tracker_process(mgw_tracker *t, const mgw_real *x, size_t n, mgw_estimate *out,
                           size_t cap, size_t *consumed);
#define MGW_FLUTTER_OK ...
#define MGW_FLUTTER_UNDEFINED ...
#define MGW_FLUTTER_ERR_NULL ...
#define MGW_FLUTTER_ERR_INPUT ...
typedef struct {
    mgw_real freq_hz;
    mgw_real damping;
    mgw_real var_f;
    mgw_real cov_fz;
    mgw_real var_z;
} mgw_flutter_mode;
int mgw_flutter_margin(const mgw_flutter_mode *a, const mgw_flutter_mode *b, mgw_real *margin,
                       mgw_real *sigma);
#define MGW_FLUTTER_MAX_POINTS ...
typedef struct {
    mgw_real x;
    mgw_real y;
    mgw_real sigma;
} mgw_flutter_point;
typedef struct {
    mgw_real root;
    mgw_real lo;
    mgw_real hi;
    mgw_real c[3];
    mgw_real x_last;
    mgw_real x_span;
    mgw_real chi2;
} mgw_flutter_prediction;
int mgw_flutter_extrapolate(const mgw_flutter_point *pts, uint32_t n, mgw_flutter_prediction *out);

#define MGW_SCAN_BINS_PER_OCTAVE ...
#define MGW_SCAN_MAX_BINS ...
#define MGW_SCAN_ERR_REQUEST ...
#define MGW_SCAN_ERR_BINS ...
typedef struct {
    mgw_real lo_hz;
    mgw_real hi_hz;
    mgw_real seconds;
} mgw_scan_band;
typedef struct {
    mgw_real freq_hz;
    mgw_real contrast;
    mgw_real envelope;
    mgw_real power;
    uint32_t bin;
    int line;
    int chosen;
} mgw_scan_peak;
uint32_t mgw_scan_bin_count(mgw_real lo_hz, mgw_real hi_hz);
mgw_real mgw_scan_bin_freq(mgw_real lo_hz, mgw_real k);
int mgw_scan_peaks(const mgw_scan_band *band, const mgw_real *power, const mgw_real *envelope, uint32_t n,
                   mgw_scan_peak *out, uint32_t cap, uint32_t *found);
double mgw_scan_constant(int which);
uint32_t mgw_scan_choose(mgw_scan_peak *peaks, uint32_t n, uint32_t most);
typedef struct {
    mgw_real freq_hz;
    mgw_real power;
} mgw_line;
mgw_real mgw_separation_needed(mgw_real f_hz, mgw_real power, const mgw_line *others, uint32_t n,
                               mgw_real leak);
mgw_real mgw_separation_largest(const mgw_mode_config *cfg, mgw_real upto, mgw_mode *scratch);
mgw_real mgw_separation_cycles(const mgw_mode_config *cfg, mgw_real power, const mgw_line *lines,
                               uint32_t n_lines, const mgw_line *harmonics, uint32_t n_harmonics,
                               mgw_mode *scratch);
double mgw_separation_constant(int which);
#define MGW_MONITOR_ZW ...
#define MGW_MONITOR_DAMPING ...
#define MGW_LEVEL_NONE ...
#define MGW_LEVEL_ADVISORY ...
#define MGW_LEVEL_WARNING ...
#define MGW_MONITOR_MAX_POINTS ...
#define MGW_MONITOR_MAX_OUT ...
#define MGW_MONITOR_MAX_SENSORS ...
#define MGW_MONITOR_OK ...
#define MGW_MONITOR_ERR_NULL ...
#define MGW_MONITOR_ERR_CONFIG ...
#define MGW_MONITOR_ERR_INPUT ...
typedef struct {
    mgw_real dwell_s;
    mgw_real density;
    mgw_real steady_fraction;
    mgw_real steady_abs;
    uint8_t methods;
    uint8_t sensors;
} mgw_flutter_monitor_config;
typedef struct {
    mgw_real time_s;
    mgw_real airspeed;
    mgw_real margin;
    mgw_real margin_sigma;
    mgw_real speed;
    mgw_real speed_lo;
    mgw_real speed_hi;
    uint32_t points;
    uint8_t method;
    uint8_t level;
} mgw_flutter_update;
typedef struct {
    uint32_t dwells;
    uint32_t skipped;
    uint32_t points;
    uint32_t dropped;
    uint32_t late;
    uint32_t rejected;
} mgw_flutter_monitor_stats;
typedef struct {
    mgw_real time_s;
    mgw_real airspeed;
    mgw_flutter_mode modes[2];
} mgw_flutter_test_point;
typedef struct {
    mgw_flutter_monitor_config cfg;
    mgw_flutter_test_point points[...];
    uint32_t n_points;
    uint32_t first;
    mgw_flutter_update out[...];
    uint32_t n_out;
    mgw_flutter_monitor_stats stats;
    ...;
} mgw_flutter_monitor;
void mgw_flutter_monitor_config_default(mgw_flutter_monitor_config *cfg);
int mgw_flutter_monitor_init(mgw_flutter_monitor *mon, const mgw_flutter_monitor_config *cfg);
int mgw_flutter_monitor_estimate(mgw_flutter_monitor *mon, uint32_t which, mgw_real time_s,
                                 const mgw_flutter_mode *est);
int mgw_flutter_monitor_estimate_sensor(mgw_flutter_monitor *mon, uint32_t which, uint32_t sensor,
                                        mgw_real time_s, const mgw_flutter_mode *est);
int mgw_flutter_monitor_airspeed(mgw_flutter_monitor *mon, mgw_real time_s, mgw_real airspeed);
int mgw_flutter_monitor_finish(mgw_flutter_monitor *mon, mgw_real t_end);
"""


#: One mode's whole gateway logic (csrc/mgw_channel.c), in the double build only.
CHANNEL_CDEF = """
#define MGW_CHANNEL_OK ...
#define MGW_CHANNEL_IGNORED ...
#define MGW_CHANNEL_ERR_NULL ...
#define MGW_CHANNEL_ERR_CONFIG ...
#define MGW_CHANNEL_ERR_BUFFER ...
#define MGW_CHANNEL_MAX_BRIDGE ...
#define MGW_CHANNEL_STARTUP_REQUEST_ID ...
#define MGW_ST_STALE ...
#define MGW_ST_BRIDGED ...
#define MGW_ST_RESYNC ...
#define MGW_ST_NONFINITE ...
#define MGW_ST_NODE_INVALID_MASK ...
#define MGW_FILTERED_SAMPLE_FD_SLOTS ...
typedef struct {
    uint32_t first_index;
    float samples[13];
    uint8_t mode;
    uint8_t count;
    uint8_t tune_id;
    uint8_t pending;
    uint8_t index_step;
} mgw_filtered_sample_fd;
typedef struct {
    uint32_t effective_index;
    uint8_t mode;
    uint8_t request_id;
    uint8_t ack_status;
} mgw_tune_ack;
#define MGW_RESCAN_MOVED ...
#define MGW_RESCAN_KEPT ...
#define MGW_RESCAN_REFUSED ...
typedef struct {
    mgw_real freq_hz;
    uint16_t instants;
    uint8_t mode;
    uint8_t request_id;
} mgw_rescan_request;
typedef struct {
    mgw_real freq_hz;
    uint16_t history;
    uint8_t mode;
    uint8_t request_id;
    uint8_t outcome;
} mgw_rescan_result;
typedef struct {
    mgw_mode_config mode_cfg;
    uint8_t mode;
    uint8_t publish;
    uint8_t max_retries;
    uint32_t publish_every;
    uint32_t ack_timeout;
    uint32_t max_bridge;
    uint32_t stale_after;
    uint32_t timeout_classic;
    uint32_t timeout_fd;
    uint32_t timeout_ack;
    uint8_t *request_ids;
} mgw_channel_config;
typedef struct {
    int64_t index;
    int64_t time_index;
    mgw_estimate est;
    uint8_t mode;
    uint8_t n_frames;
} mgw_channel_row;
typedef struct {
    uint16_t can_id;
    uint8_t len;
    uint8_t mode;
    uint8_t data[8];
} mgw_channel_frame;
typedef struct {
    uint64_t frames;
    uint64_t rejected_frames;
    uint64_t estimates;
    uint64_t published;
    uint32_t retunes;
    uint32_t tune_requests;
    uint32_t tune_retries;
    uint32_t tunes_abandoned;
    uint32_t transitions_lost;
    uint32_t samples_bridged;
    uint32_t gaps;
    uint32_t late_samples;
    uint32_t resyncs;
    uint32_t stale_events;
    uint32_t nonfinite;
    uint32_t frames_sent;
    uint32_t pack_failures;
    uint32_t rescan_requests;
    uint32_t rescans_kept;
    uint32_t rescan_fallbacks;
    uint32_t pending_unused;
} mgw_channel_stats;
typedef struct {
    mgw_channel_row *rows;
    mgw_channel_frame *frames;
    uint32_t rows_cap;
    uint32_t frames_cap;
    uint32_t n_rows;
    uint32_t n_frames;
} mgw_channel_out;
typedef struct {
    mgw_channel_config cfg;
    mgw_mode est;
    mgw_e2e_checker chk;
    mgw_e2e_checker chk_crc;
    mgw_e2e_checker chk_fd;
    mgw_e2e_checker chk_ack;
    mgw_channel_out out;
    mgw_channel_stats stats;
    mgw_estimate latest;
    int64_t latest_time_index;
    uint8_t stale;
    uint8_t have_latest;
    uint8_t have_rx;
    ...;
} mgw_channel;
uint32_t mgw_channel_rows_per_call(uint32_t max_bridge);
uint32_t mgw_channel_frames_per_call(uint32_t max_bridge);
void mgw_channel_config_default(mgw_channel_config *cfg, const mgw_mode_config *mode_cfg, uint8_t mode);
int mgw_channel_init(mgw_channel *ch, const mgw_channel_config *cfg, mgw_channel_row *rows,
                     uint32_t rows_cap, mgw_channel_frame *frames, uint32_t frames_cap);
int mgw_channel_filtered(mgw_channel *ch, const uint8_t *data, size_t len, uint32_t now);
int mgw_channel_filtered_fd(mgw_channel *ch, const mgw_filtered_sample_fd *fd, uint8_t counter,
                            int unpack_status, uint32_t now);
int mgw_channel_ack(mgw_channel *ch, const mgw_tune_ack *ack, uint8_t counter, int unpack_status,
                    uint32_t now);
int mgw_channel_rescan_result(mgw_channel *ch, const mgw_rescan_result *r, uint8_t counter,
                              int unpack_status, uint32_t now);
int mgw_channel_configure(mgw_channel *ch);
int mgw_channel_estimate(mgw_channel *ch, const mgw_estimate *est);
int mgw_channel_samples(mgw_channel *ch, mgw_tracker *tracker, const mgw_real *x, size_t n,
                        size_t *consumed);
int mgw_channel_stale_due(const mgw_channel *ch, uint32_t now);
int mgw_channel_mark_stale(mgw_channel *ch, int publish_mark);
int mgw_channel_bus_failed(mgw_channel *ch);
int mgw_channel_finish(mgw_channel *ch);
void mgw_channel_poll(mgw_channel *ch, uint32_t now);
void mgw_channel_e2e_totals(const mgw_channel *ch, mgw_e2e_counters *total);
#define MGW_NUM_MODES ...
#define MGW_SCANNER_OK ...
#define MGW_SCANNER_COMPLETE ...
#define MGW_SCANNER_IGNORED ...
#define MGW_SCANNER_ERR_NULL ...
#define MGW_SCANNER_ERR_CONFIG ...
#define MGW_SCANNER_ERR_TIMEOUT ...
#define MGW_ID_SCAN_REQUEST ...
#define MGW_ID_SCAN_BIN ...
typedef struct {
    mgw_scan_band band;
    uint8_t scan_id;
    uint32_t retry;
    uint32_t timeout;
} mgw_scanner_config;
typedef struct {
    uint32_t requests;
    uint32_t bins;
    uint32_t repeats;
    uint32_t rejected;
} mgw_scanner_stats;
typedef struct {
    mgw_scanner_config cfg;
    mgw_real *power;
    mgw_real *envelope;
    uint32_t n_bins;
    mgw_scan_peak *peaks;
    mgw_line *lines;
    uint32_t cap;
    uint32_t n_peaks;
    uint32_t n_mode_lines;
    mgw_scanner_stats stats;
    uint8_t request[8];
    uint8_t send;
    uint8_t counter;
    uint8_t active;
    uint8_t complete;
    ...;
} mgw_scanner;
uint32_t mgw_scanner_peaks_for(uint32_t n);
void mgw_scanner_config_default(mgw_scanner_config *cfg, mgw_real lo_hz, mgw_real hi_hz, mgw_real seconds);
int mgw_scanner_init(mgw_scanner *sc, const mgw_scanner_config *cfg, mgw_real *power, mgw_real *envelope,
                     uint32_t n_bins, mgw_scan_peak *peaks, mgw_line *lines, uint32_t cap);
int mgw_scanner_start(mgw_scanner *sc, uint32_t now);
int mgw_scanner_bin(mgw_scanner *sc, const uint8_t *data, size_t len, uint32_t now);
int mgw_scanner_tick(mgw_scanner *sc, uint32_t now);
#define MGW_GATEWAY_NOT_ROUTED ...
#define MGW_GATEWAY_ERR_REQUEST ...
#define MGW_GATEWAY_ERR_REJECTED ...
#define MGW_GATEWAY_ERR_SILENT ...
#define MGW_GATEWAY_ERR_NO_STREAM ...
#define MGW_GATEWAY_ERR_NO_SCAN ...
#define MGW_GATEWAY_ERR_NO_MODES ...
#define MGW_GATEWAY_ERR_FEW_MODES ...
#define MGW_GATEWAY_ERR_MODE ...
#define MGW_GATEWAY_ERR_PAIR ...
typedef struct {
    uint32_t n_modes;
    uint8_t configure;
    uint32_t configure_retry;
    uint32_t configure_retry_max;
    uint32_t configure_timeout;
    uint32_t heartbeat_repeat;
    uint8_t flutter;
    uint8_t flutter_pair[2];
    uint8_t flutter_on_pair;
    mgw_flutter_monitor_config flutter_cfg;
    uint8_t pair;
    mgw_pair_config pair_cfg;
    uint8_t acquire;
    uint8_t separate;
    uint8_t pair_from_scan;
} mgw_gateway_config;
typedef struct {
    uint32_t rejected_frames;
    uint32_t heartbeats;
    uint32_t configure_requests;
    uint32_t configure_retries;
    uint32_t configure_unanswered;
    uint8_t configured;
    uint32_t airspeeds;
    uint32_t flutter_updates;
    uint32_t flutter_frames;
    uint32_t raw_samples;
    uint32_t raw_gaps;
    uint32_t raw_restarts;
    uint32_t raw_late;
    uint32_t raw_early;
    uint8_t acquired;
} mgw_gateway_stats;
typedef struct {
    mgw_channel_row *rows;
    mgw_channel_frame *frames;
    uint32_t rows_cap;
    uint32_t frames_cap;
    uint32_t n_rows;
    uint32_t n_frames;
    uint32_t n_marked;
    mgw_flutter_update flutter[...];
    uint32_t n_flutter;
} mgw_gateway_out;
typedef struct {
    mgw_gateway_config cfg;
    mgw_channel *channels;
    mgw_gateway_out out;
    mgw_gateway_stats stats;
    mgw_e2e_checker crc_fd;
    mgw_e2e_checker crc_ack;
    mgw_e2e_checker chk_fc;
    mgw_flutter_monitor flutter;
    uint32_t host_errors;
    uint32_t sends;
    uint32_t unacked;
    mgw_scanner *scanner;
    uint32_t max_modes;
    uint16_t mode_peak[16];
    uint16_t pair_peak[2];
    uint8_t acquiring;
    int fail_code;
    int fail_mode;
    uint8_t fail_status;
    uint8_t starting;
    uint8_t request_ids;
    ...;
} mgw_gateway;
uint32_t mgw_gateway_rows_per_call(uint32_t max_bridge, uint32_t n);
uint32_t mgw_gateway_frames_per_call(uint32_t max_bridge, uint32_t n);
void mgw_gateway_config_default(mgw_gateway_config *cfg, uint32_t n_modes);
int mgw_gateway_init(mgw_gateway *gw, const mgw_gateway_config *cfg, mgw_channel *channels,
                     const mgw_channel_config *channel_cfgs, mgw_channel_row *rows, uint32_t rows_cap,
                     mgw_channel_frame *frames, uint32_t frames_cap);
int mgw_gateway_init_scan(mgw_gateway *gw, mgw_scanner *scanner);
int mgw_gateway_start(mgw_gateway *gw, uint32_t now);
int mgw_gateway_receive(mgw_gateway *gw, uint32_t can_id, const uint8_t *data, size_t len, uint32_t now);
int mgw_gateway_tick(mgw_gateway *gw, uint32_t now);
int mgw_gateway_bus_off(mgw_gateway *gw, uint32_t now);
int mgw_gateway_bus_failed(mgw_gateway *gw);
int mgw_gateway_finish(mgw_gateway *gw);
void mgw_gateway_e2e_totals(const mgw_gateway *gw, mgw_e2e_counters *total);
uint32_t mgw_gateway_error_count(const mgw_gateway *gw);
int mgw_unpack_filtered_sample_fd(const uint8_t in[64], uint8_t len, mgw_filtered_sample_fd *msg,
                                  uint8_t *counter);
int mgw_unpack_tune_ack(const uint8_t in[8], uint8_t dlc, mgw_tune_ack *msg, uint8_t *counter);
int mgw_pack_rescan_request(const mgw_rescan_request *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_rescan_request(const uint8_t in[8], uint8_t dlc, mgw_rescan_request *msg,
                              uint8_t *counter);
int mgw_pack_rescan_result(const mgw_rescan_result *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_rescan_result(const uint8_t in[8], uint8_t dlc, mgw_rescan_result *msg,
                             uint8_t *counter);
"""


def make_builder(module: str, real: str, macros: list[tuple[str, str | None]],
                 frames: FFI | None = None) -> FFI:
    """The kernel in ``real``; with ``frames`` (the frames module's FFI) also mgw_channel."""
    ffi = FFI()
    sources = list(SOURCES)
    header = ('#include "mgw_tracker.h"\n'
              '#include "mgw_rescan.h"\n'
              '#include "mgw_flutter.h"\n'
              '#include "mgw_flutter_monitor.h"\n'
              '#include "mgw_pair.h"\n'
              '#include "mgw_scan.h"\n'
              '#include "mgw_separation.h"\n'
              # the float limits of mgw_config.h, which cffi cannot read as constants
              "static double mgw_config_spp_min(void) { return (double)MGW_SPP_MIN; }\n"
              "static double mgw_config_spp_max(void) { return (double)MGW_SPP_MAX; }\n"
              "static double mgw_config_retune_interval_memories(void) "
              "{ return (double)MGW_RETUNE_INTERVAL_MEMORIES; }\n"
              # mgw_scan.h's float constants, 0..5: cycles, support, prominence, contrast,
              # least averages, line envelope
              "static double mgw_scan_constant(int which) { switch (which) {"
              " case 0: return (double)MGW_SCAN_CYCLES; case 1: return (double)MGW_SCAN_SUPPORT;"
              " case 2: return (double)MGW_SCAN_PROMINENCE_SIGMAS; case 3: return (double)MGW_SCAN_CONTRAST;"
              " case 4: return (double)MGW_SCAN_MIN_AVERAGES; case 5: return (double)MGW_SCAN_LINE_ENVELOPE;"
              " default: return 0.0; } }\n"
              # mgw_separation.h's: 0 leak, 1 line leak, 2 room
              "static double mgw_separation_constant(int which) { switch (which) {"
              " case 0: return (double)MGW_SEPARATION_LEAK; case 1: return (double)MGW_SEPARATION_LINE_LEAK;"
              " case 2: return (double)MGW_SEPARATION_ROOM; default: return 0.0; } }\n")
    if frames is not None:
        ffi.include(frames)
    ffi.cdef(CDEF.replace("typedef REAL mgw_real;", f"typedef {real} mgw_real;"))
    if frames is not None:
        ffi.cdef(CHANNEL_CDEF)
        sources += [*FRAMES_SOURCES, "mgw_channel.c", "mgw_scanner.c", "mgw_gateway.c"]
        header += ('#include "mgw_gateway.h"\n'
                   "static uint32_t mgw_channel_rows_per_call(uint32_t b) { return MGW_CHANNEL_ROWS_PER_CALL(b); }\n"
                   "static uint32_t mgw_channel_frames_per_call(uint32_t b) { return MGW_CHANNEL_FRAMES_PER_CALL(b); }\n"
                   "static uint32_t mgw_scanner_peaks_for(uint32_t n) { return MGW_SCANNER_PEAKS(n); }\n"
                   "static uint32_t mgw_gateway_rows_per_call(uint32_t b, uint32_t n) "
                   "{ return MGW_GATEWAY_ROWS_PER_CALL(b, n); }\n"
                   "static uint32_t mgw_gateway_frames_per_call(uint32_t b, uint32_t n) "
                   "{ return MGW_GATEWAY_FRAMES_PER_CALL(b, n); }\n")
    ffi.set_source(
        module,
        header,
        sources=[os.path.join(CSRC, name) for name in sources],
        include_dirs=[CSRC],
        define_macros=macros,
        extra_compile_args=["-std=c99", "-O3", "-funroll-loops", "-fno-math-errno", *EXTRA_CFLAGS],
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
#define MGW_E2E_P11 ...
#define MGW_E2E_P05 ...
#define MGW_E2E_NONE ...
#define MGW_E2E_OK ...
#define MGW_E2E_REPEATED ...
#define MGW_E2E_OK_SOME_LOST ...
#define MGW_E2E_WRONG_SEQUENCE ...
#define MGW_E2E_WRONG_CRC ...
#define MGW_E2E_NO_NEW_DATA ...
typedef struct { uint32_t ok; uint32_t repeated; uint32_t ok_some_lost; uint32_t wrong_sequence;
                 uint32_t wrong_crc; uint32_t no_new_data; uint32_t lost; } mgw_e2e_counters;
typedef struct { mgw_e2e_counters counters; uint32_t timeout; uint32_t deadline; uint16_t data_id;
                 uint8_t profile; uint8_t max_delta; uint8_t last_counter; uint8_t synced;
                 uint8_t armed; } mgw_e2e_checker;
int mgw_e2e_init(mgw_e2e_checker *chk, uint16_t data_id, uint8_t profile,
                 uint8_t max_delta_counter, uint32_t timeout);
int mgw_e2e_check(mgw_e2e_checker *chk, const uint8_t *data, size_t len, uint32_t now,
                  uint8_t *lost);
int mgw_e2e_check_counter(mgw_e2e_checker *chk, uint8_t counter, uint32_t now, uint8_t *lost);
int mgw_e2e_record_wrong_crc(mgw_e2e_checker *chk);
int mgw_e2e_poll(mgw_e2e_checker *chk, uint32_t now);
int mgw_unpack_filtered_sample(const uint8_t in[8], uint8_t dlc, uint8_t mode,
                               mgw_filtered_sample *msg, uint8_t *counter);
int mgw_pack_modal_result(const mgw_modal_result *msg, uint8_t counter_a, uint8_t counter_b,
                          uint8_t out_a[8], uint8_t out_b[8]);
uint8_t mgw_e2e_p11_crc(const uint8_t *data, size_t len, uint16_t data_id);
uint16_t mgw_e2e_p05_crc(const uint8_t *data, size_t len, uint16_t data_id);
"""


def make_frames_builder() -> FFI:
    """The C frame codec (csrc/mgw_frames.c and its two halves, double build) for the
    protocol's hot paths."""
    ffi = FFI()
    ffi.cdef(FRAMES_CDEF)
    ffi.set_source(
        "gateway.protocol._mgw_frames",
        '#include "mgw_frames.h"\n',
        sources=[os.path.join(CSRC, name) for name in FRAMES_SOURCES],
        include_dirs=[CSRC],
        extra_compile_args=["-std=c99", "-O2", "-fno-math-errno", *EXTRA_CFLAGS],
        libraries=["m"],
    )
    return ffi


ffibuilder_frames = make_frames_builder()
#: The host's limits: twice csrc/mgw_config.h's default estimator history (an embedded default,
#: 4.3 kB per mode in float), so that a host can separate close modes with filters of up to
#: about 64 cycles at 32 decimated samples per period (a close pair such as simulate chain's
#: 11.3 / 12.1 Hz needs 35 at 12 Hz; gateway/separation.py). The numpy reference mirrors it.
HOST_LIMITS = [("MGW_MAX_HIST", "512u")]
ffibuilder = make_builder("gateway._mgw_kernel", "double", [("MGW_FIR_CLONES", None), *HOST_LIMITS],
                          frames=ffibuilder_frames)
ffibuilder_f32 = make_builder("gateway._mgw_kernel_f32", "float",
                              [("MGW_USE_FLOAT", None), ("MGW_FIR_CLONES", None), *HOST_LIMITS])

if __name__ == "__main__":  # pragma: no cover
    ffibuilder.compile(verbose=True)
    ffibuilder_f32.compile(verbose=True)
    ffibuilder_frames.compile(verbose=True)
