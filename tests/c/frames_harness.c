/**
 * @file frames_harness.c
 * @brief Test shim for tests/test_c_frames.py: the layout of the csrc/mgw_frames.h structures,
 * so that the test can check its cffi declarations against the compiler's.
 *
 * Built together with csrc/mgw_frames.c, mgw_e2e.c and the generated mgw_dbc.c into a shared
 * library that the test loads with cffi in ABI mode (cffi.FFI().dlopen); everything else the
 * test calls is the public API.
 */
#include <stddef.h>
#include <string.h>

#include "mgw_frames.h"

long h_layout(const char *type, const char *field);
size_t h_real_size(void);

typedef struct {
    const char *type;
    const char *field; /* NULL: the size of the type */
    size_t value;
} layout_entry;

#define SIZE(t) {#t, NULL, sizeof(t)}
#define FIELD(t, f) {#t, #f, offsetof(t, f)}

static const layout_entry layout[] = {
    SIZE(mgw_tune_request),
    FIELD(mgw_tune_request, freq_hz),
    FIELD(mgw_tune_request, cycles),
    FIELD(mgw_tune_request, mode),
    FIELD(mgw_tune_request, request_id),
    SIZE(mgw_tune_ack),
    FIELD(mgw_tune_ack, effective_index),
    FIELD(mgw_tune_ack, mode),
    FIELD(mgw_tune_ack, request_id),
    FIELD(mgw_tune_ack, ack_status),
    SIZE(mgw_raw_sample),
    FIELD(mgw_raw_sample, sample_index),
    FIELD(mgw_raw_sample, value),
    SIZE(mgw_filtered_sample),
    FIELD(mgw_filtered_sample, value),
    FIELD(mgw_filtered_sample, sample_index),
    FIELD(mgw_filtered_sample, mode),
    FIELD(mgw_filtered_sample, tune_id),
    FIELD(mgw_filtered_sample, pending),
    SIZE(mgw_modal_result_a),
    FIELD(mgw_modal_result_a, freq_hz),
    FIELD(mgw_modal_result_a, freq_sigma),
    FIELD(mgw_modal_result_a, mode),
    FIELD(mgw_modal_result_a, index_tag),
    SIZE(mgw_modal_result_b),
    FIELD(mgw_modal_result_b, damping),
    FIELD(mgw_modal_result_b, damping_sigma),
    FIELD(mgw_modal_result_b, mode),
    FIELD(mgw_modal_result_b, index_tag),
    FIELD(mgw_modal_result_b, status),
    SIZE(mgw_modal_result),
    FIELD(mgw_modal_result, freq_hz),
    FIELD(mgw_modal_result, freq_sigma),
    FIELD(mgw_modal_result, damping),
    FIELD(mgw_modal_result, damping_sigma),
    FIELD(mgw_modal_result, mode),
    FIELD(mgw_modal_result, index_tag),
    FIELD(mgw_modal_result, status),
    SIZE(mgw_heartbeat),
    FIELD(mgw_heartbeat, frames_sent),
    FIELD(mgw_heartbeat, e2e_errors),
    FIELD(mgw_heartbeat, node),
    FIELD(mgw_heartbeat, end_of_stream),
    SIZE(mgw_scan_request),
    FIELD(mgw_scan_request, lo_hz),
    FIELD(mgw_scan_request, hi_hz),
    FIELD(mgw_scan_request, seconds),
    FIELD(mgw_scan_request, scan_id),
    SIZE(mgw_rescan_request),
    FIELD(mgw_rescan_request, freq_hz),
    FIELD(mgw_rescan_request, instants),
    FIELD(mgw_rescan_request, mode),
    FIELD(mgw_rescan_request, request_id),
    SIZE(mgw_rescan_result),
    FIELD(mgw_rescan_result, freq_hz),
    FIELD(mgw_rescan_result, history),
    FIELD(mgw_rescan_result, mode),
    FIELD(mgw_rescan_result, request_id),
    FIELD(mgw_rescan_result, outcome),
    SIZE(mgw_scan_bin),
    FIELD(mgw_scan_bin, power),
    FIELD(mgw_scan_bin, envelope),
    FIELD(mgw_scan_bin, bin),
    FIELD(mgw_scan_bin, last),
    SIZE(mgw_flight_condition),
    FIELD(mgw_flight_condition, airspeed),
    FIELD(mgw_flight_condition, sample_index),
    SIZE(mgw_flutter_report),
    FIELD(mgw_flutter_report, margin),
    FIELD(mgw_flutter_report, margin_sigma),
    FIELD(mgw_flutter_report, speed),
    FIELD(mgw_flutter_report, speed_lo),
    FIELD(mgw_flutter_report, speed_hi),
    FIELD(mgw_flutter_report, method),
    FIELD(mgw_flutter_report, level),
    SIZE(mgw_flutter_warning),
    FIELD(mgw_flutter_warning, speed),
    FIELD(mgw_flutter_warning, speed_lo),
    FIELD(mgw_flutter_warning, speed_hi),
    FIELD(mgw_flutter_warning, method),
    FIELD(mgw_flutter_warning, level),
    SIZE(mgw_flutter_margin_msg),
    FIELD(mgw_flutter_margin_msg, margin),
    FIELD(mgw_flutter_margin_msg, sigma_ratio),
    FIELD(mgw_flutter_margin_msg, method),
    FIELD(mgw_flutter_margin_msg, margin_valid),
    SIZE(mgw_raw_sample_fd),
    FIELD(mgw_raw_sample_fd, first_index),
    FIELD(mgw_raw_sample_fd, samples),
    FIELD(mgw_raw_sample_fd, count),
    SIZE(mgw_filtered_sample_fd),
    FIELD(mgw_filtered_sample_fd, first_index),
    FIELD(mgw_filtered_sample_fd, samples),
    FIELD(mgw_filtered_sample_fd, mode),
    FIELD(mgw_filtered_sample_fd, count),
    FIELD(mgw_filtered_sample_fd, tune_id),
    FIELD(mgw_filtered_sample_fd, pending),
    FIELD(mgw_filtered_sample_fd, index_step),
    SIZE(mgw_frame_info),
    FIELD(mgw_frame_info, can_id),
    FIELD(mgw_frame_info, data_id),
    FIELD(mgw_frame_info, cycle_ms),
    FIELD(mgw_frame_info, length),
    FIELD(mgw_frame_info, profile),
    FIELD(mgw_frame_info, max_delta_counter),
    FIELD(mgw_frame_info, is_fd),
    SIZE(mgw_e2e_counters),
    FIELD(mgw_e2e_counters, ok),
    FIELD(mgw_e2e_counters, repeated),
    FIELD(mgw_e2e_counters, ok_some_lost),
    FIELD(mgw_e2e_counters, wrong_sequence),
    FIELD(mgw_e2e_counters, wrong_crc),
    FIELD(mgw_e2e_counters, no_new_data),
    FIELD(mgw_e2e_counters, lost),
    SIZE(mgw_e2e_checker),
    FIELD(mgw_e2e_checker, counters),
    FIELD(mgw_e2e_checker, timeout),
    FIELD(mgw_e2e_checker, deadline),
    FIELD(mgw_e2e_checker, data_id),
    FIELD(mgw_e2e_checker, profile),
    FIELD(mgw_e2e_checker, max_delta),
    FIELD(mgw_e2e_checker, last_counter),
    FIELD(mgw_e2e_checker, synced),
    FIELD(mgw_e2e_checker, armed),
};

/* sizeof(type) (field NULL) or offsetof(type, field); -1 for a name the table lacks. */
long h_layout(const char *type, const char *field)
{
    size_t k;
    for (k = 0u; k < sizeof layout / sizeof layout[0]; k++) {
        const layout_entry *e = &layout[k];
        if (strcmp(e->type, type) != 0) {
            continue;
        }
        if ((field == NULL && e->field == NULL) ||
            (field != NULL && e->field != NULL && strcmp(e->field, field) == 0)) {
            return (long)e->value;
        }
    }
    return -1L;
}

size_t h_real_size(void)
{
    return sizeof(mgw_real);
}
