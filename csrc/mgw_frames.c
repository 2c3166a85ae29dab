/**
 * @file mgw_frames.c
 * @brief The frame API of mgw_frames.h over the generated layout (mgw_dbc.c) and E2E (mgw_e2e.c).
 *
 * No bit layout here: mgw_dbc_*_pack / _unpack (cantools generate_c_source of the DBC) move
 * the signals in and out of the bytes, and the scaled signals are decoded with the generated
 * mgw_dbc_*_decode. What stays is the policy of gateway.protocol.Encoder / Decoder: which
 * values are refused, cantools' Python rounding (half to even) and strict range check, the
 * clamping of modal results, the order of the receive checks, and the E2E CRC and counter
 * around the generated functions. tests/test_c_frames.py compares every frame with cantools
 * and gateway.protocol.
 *
 * FilteredSample_M00..M15 are one layout under 16 CAN IDs, and so are the three Heartbeats:
 * the generated functions of FilteredSample_M00 and Heartbeat_DAQ serve all of them (the CAN
 * ID enters only the E2E Data ID). scripts/generate_frames_c.py refuses to generate from a
 * DBC where that does not hold.
 */
#include "mgw_frames.h"

#include <math.h>

#define P11_COUNTER_MAX 14u /* counter 0..14; 15 is never sent */
#define FLOAT32_MAX 3.4028234663852886e38 /* the Encoder's _float32 bound */

/* --- scaled signals, as cantools ------------------------------------------------------------ */

/* The Encoder refuses NaN and +-inf (_finite), then cantools' strict check
   (Message._assert_signal_values_valid) refuses values outside
   [min - |scale| * 1e-6, max + |scale| * 1e-6]; every minimum is 0. */
static int scaled_ok(double value, double scale, double max)
{
    return isfinite(value) && !(value < 0.0 - scale * 1e-6) && !(value > max + scale * 1e-6);
}

/* cantools LinearConversion.numeric_scaled_to_raw: round((value - offset) / scale) with
   Python's round(), i.e. to nearest, ties to even, in double precision (offset is 0). The
   fraction q - floor(q) is exact, so this is correctly rounded without depending on the FPU
   rounding mode. After scaled_ok the result lies in 0 .. max / scale. (The generated
   mgw_dbc_*_encode truncate, or with --use-round round ties away from zero: not cantools'
   Python encoding.) */
static uint32_t scaled_to_raw(double value, double scale)
{
    double q = value / scale;
    double r = floor(q);
    double frac = q - r;
    if (frac > 0.5 || (frac == 0.5 && r - 2.0 * floor(0.5 * r) != 0.0)) {
        r += 1.0;
    }
    return (r > 0.0) ? (uint32_t)r : 0u;
}

/* Encoder._clamp: min(max(value, minimum), maximum) for a non-NaN value (+-inf allowed). */
static double clamp_field(double value, double max, int *clamped)
{
    double limited = value < 0.0 ? 0.0 : value;
    if (limited > max) {
        limited = max;
    }
    if (limited != value) {
        *clamped = 1;
    }
    return limited;
}

/* --- E2E around the generated unpack -------------------------------------------------------- */

/* Length, then CRC, as the Decoder checks them. */
static int p11_open(const uint8_t *in, uint8_t dlc, uint8_t length, uint16_t data_id)
{
    if (dlc != length) {
        return MGW_FRAME_WRONG_LENGTH;
    }
    return mgw_e2e_p11_crc_ok(in, length, data_id) ? MGW_FRAME_OK : MGW_FRAME_WRONG_CRC;
}

static int p05_open(const uint8_t *in, uint8_t len, uint8_t length, uint16_t data_id)
{
    if (len != length) {
        return MGW_FRAME_WRONG_LENGTH;
    }
    return mgw_e2e_p05_crc_ok(in, length, data_id) ? MGW_FRAME_OK : MGW_FRAME_WRONG_CRC;
}

/* The counter of a good frame; a 15 is outside Counter's DBC range 0..14: BAD_VALUE. */
static int p11_counter(uint8_t c, uint8_t *counter)
{
    if (counter != NULL) {
        *counter = c;
    }
    return (c > P11_COUNTER_MAX) ? MGW_FRAME_BAD_VALUE : MGW_FRAME_OK;
}

/* --- message table -------------------------------------------------------------------------- */

int mgw_frame_classify(uint32_t can_id, int is_extended, uint8_t *sub)
{
    int msg = MGW_MSG_NONE;
    uint8_t s = 0u;
    if (!is_extended) {
        if (can_id == MGW_ID_TUNE_REQUEST) {
            msg = MGW_MSG_TUNE_REQUEST;
        } else if (can_id == MGW_ID_TUNE_ACK) {
            msg = MGW_MSG_TUNE_ACK;
        } else if (can_id == MGW_ID_SCAN_REQUEST) {
            msg = MGW_MSG_SCAN_REQUEST;
        } else if (can_id == MGW_ID_SCAN_BIN) {
            msg = MGW_MSG_SCAN_BIN;
        } else if (can_id == MGW_ID_RESCAN_REQUEST) {
            msg = MGW_MSG_RESCAN_REQUEST;
        } else if (can_id == MGW_ID_RESCAN_RESULT) {
            msg = MGW_MSG_RESCAN_RESULT;
        } else if (can_id == MGW_ID_RAW_SAMPLE) {
            msg = MGW_MSG_RAW_SAMPLE;
        } else if (can_id == MGW_ID_RAW_SAMPLE_FD) {
            msg = MGW_MSG_RAW_SAMPLE_FD;
        } else if (can_id >= MGW_ID_FILTERED_SAMPLE(0) &&
                   can_id < MGW_ID_FILTERED_SAMPLE(MGW_NUM_MODES)) {
            msg = MGW_MSG_FILTERED_SAMPLE;
            s = (uint8_t)(can_id - MGW_ID_FILTERED_SAMPLE(0));
        } else if (can_id == MGW_ID_FILTERED_SAMPLE_FD) {
            msg = MGW_MSG_FILTERED_SAMPLE_FD;
        } else if (can_id == MGW_ID_MODAL_RESULT_A) {
            msg = MGW_MSG_MODAL_RESULT_A;
        } else if (can_id == MGW_ID_MODAL_RESULT_B) {
            msg = MGW_MSG_MODAL_RESULT_B;
        } else if (can_id == MGW_ID_FLIGHT_CONDITION) {
            msg = MGW_MSG_FLIGHT_CONDITION;
        } else if (can_id == MGW_ID_FLUTTER_WARNING) {
            msg = MGW_MSG_FLUTTER_WARNING;
        } else if (can_id == MGW_ID_FLUTTER_MARGIN) {
            msg = MGW_MSG_FLUTTER_MARGIN;
        } else if (can_id >= MGW_ID_HEARTBEAT(MGW_NODE_DAQ) &&
                   can_id <= MGW_ID_HEARTBEAT(MGW_NODE_GATEWAY)) {
            msg = MGW_MSG_HEARTBEAT;
            s = (uint8_t)(can_id - MGW_ID_HEARTBEAT(0));
        }
    }
    if (sub != NULL) {
        *sub = s;
    }
    return msg;
}

int mgw_frame_info_get(int msg, uint8_t sub, mgw_frame_info *info)
{
    unsigned can_id;
    unsigned cycle_ms;
    unsigned length;
    int fd = 0;
    if (info == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    switch (msg) {
    case MGW_MSG_TUNE_REQUEST: /* event-driven: no GenMsgCycleTime, no generated cycle time */
        can_id = MGW_ID_TUNE_REQUEST;
        cycle_ms = 0u;
        length = MGW_DBC_TUNE_REQUEST_LENGTH;
        break;
    case MGW_MSG_TUNE_ACK:
        can_id = MGW_ID_TUNE_ACK;
        cycle_ms = 0u;
        length = MGW_DBC_TUNE_ACK_LENGTH;
        break;
    case MGW_MSG_SCAN_REQUEST: /* event-driven: before the start-up configuration */
        can_id = MGW_ID_SCAN_REQUEST;
        cycle_ms = 0u;
        length = MGW_DBC_SCAN_REQUEST_LENGTH;
        break;
    case MGW_MSG_SCAN_BIN: /* event-driven: one per bin, answering a ScanRequest */
        can_id = MGW_ID_SCAN_BIN;
        cycle_ms = 0u;
        length = MGW_DBC_SCAN_BIN_LENGTH;
        break;
    case MGW_MSG_RESCAN_REQUEST: /* event-driven: a re-acquisition */
        can_id = MGW_ID_RESCAN_REQUEST;
        cycle_ms = 0u;
        length = MGW_DBC_RESCAN_REQUEST_LENGTH;
        break;
    case MGW_MSG_RESCAN_RESULT: /* event-driven: answering a RescanRequest */
        can_id = MGW_ID_RESCAN_RESULT;
        cycle_ms = 0u;
        length = MGW_DBC_RESCAN_RESULT_LENGTH;
        break;
    case MGW_MSG_RAW_SAMPLE:
        can_id = MGW_ID_RAW_SAMPLE;
        cycle_ms = MGW_DBC_RAW_SAMPLE_CYCLE_TIME_MS;
        length = MGW_DBC_RAW_SAMPLE_LENGTH;
        break;
    case MGW_MSG_RAW_SAMPLE_FD:
        can_id = MGW_ID_RAW_SAMPLE_FD;
        cycle_ms = MGW_DBC_RAW_SAMPLE_FD_CYCLE_TIME_MS;
        length = MGW_DBC_RAW_SAMPLE_FD_LENGTH;
        fd = 1;
        break;
    case MGW_MSG_FILTERED_SAMPLE:
        if (sub >= MGW_NUM_MODES) {
            return MGW_FRAME_BAD_VALUE;
        }
        can_id = MGW_ID_FILTERED_SAMPLE(sub);
        cycle_ms = MGW_DBC_FILTERED_SAMPLE_M00_CYCLE_TIME_MS;
        length = MGW_DBC_FILTERED_SAMPLE_M00_LENGTH;
        break;
    case MGW_MSG_FILTERED_SAMPLE_FD:
        can_id = MGW_ID_FILTERED_SAMPLE_FD;
        cycle_ms = MGW_DBC_FILTERED_SAMPLE_FD_CYCLE_TIME_MS;
        length = MGW_DBC_FILTERED_SAMPLE_FD_LENGTH;
        fd = 1;
        break;
    case MGW_MSG_MODAL_RESULT_A:
        can_id = MGW_ID_MODAL_RESULT_A;
        cycle_ms = MGW_DBC_MODAL_RESULT_A_CYCLE_TIME_MS;
        length = MGW_DBC_MODAL_RESULT_A_LENGTH;
        break;
    case MGW_MSG_MODAL_RESULT_B:
        can_id = MGW_ID_MODAL_RESULT_B;
        cycle_ms = MGW_DBC_MODAL_RESULT_B_CYCLE_TIME_MS;
        length = MGW_DBC_MODAL_RESULT_B_LENGTH;
        break;
    case MGW_MSG_FLIGHT_CONDITION:
        can_id = MGW_ID_FLIGHT_CONDITION;
        cycle_ms = MGW_DBC_FLIGHT_CONDITION_CYCLE_TIME_MS;
        length = MGW_DBC_FLIGHT_CONDITION_LENGTH;
        break;
    case MGW_MSG_FLUTTER_WARNING: /* event-driven: one per test point and method */
        can_id = MGW_ID_FLUTTER_WARNING;
        cycle_ms = 0u;
        length = MGW_DBC_FLUTTER_WARNING_LENGTH;
        break;
    case MGW_MSG_FLUTTER_MARGIN:
        can_id = MGW_ID_FLUTTER_MARGIN;
        cycle_ms = 0u;
        length = MGW_DBC_FLUTTER_MARGIN_LENGTH;
        break;
    case MGW_MSG_HEARTBEAT:
        if (sub < MGW_NODE_DAQ || sub > MGW_NODE_GATEWAY) {
            return MGW_FRAME_BAD_VALUE;
        }
        can_id = MGW_ID_HEARTBEAT(sub);
        cycle_ms = MGW_DBC_HEARTBEAT_DAQ_CYCLE_TIME_MS;
        length = MGW_DBC_HEARTBEAT_DAQ_LENGTH;
        break;
    default:
        return MGW_FRAME_BAD_VALUE;
    }
    info->can_id = (uint16_t)can_id;
    info->data_id = MGW_DATA_ID(can_id);
    info->cycle_ms = (uint16_t)cycle_ms;
    info->length = (uint8_t)length;
    info->profile = (uint8_t)(fd ? MGW_E2E_P05 : MGW_E2E_P11);
    info->max_delta_counter = 3u;
    info->is_fd = (uint8_t)fd;
    return MGW_FRAME_OK;
}

int mgw_e2e_init_msg(mgw_e2e_checker *chk, int msg, uint8_t sub, uint32_t timeout)
{
    mgw_frame_info info;
    int status = mgw_frame_info_get(msg, sub, &info);
    if (status != MGW_FRAME_OK) {
        return status;
    }
    return mgw_e2e_init(chk, info.data_id, info.profile, info.max_delta_counter, timeout);
}

/* --- TuneRequest ---------------------------------------------------------------------------- */

int mgw_pack_tune_request(const mgw_tune_request *msg, uint8_t counter, uint8_t out[8])
{
    struct mgw_dbc_tune_request_t f;
    double freq, cycles;
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    freq = (double)msg->freq_hz;
    cycles = (double)msg->cycles;
    if (counter > P11_COUNTER_MAX || msg->mode >= MGW_NUM_MODES ||
        !scaled_ok(freq, MGW_FREQ_HZ_SCALE, MGW_FREQ_HZ_MAX) ||
        !scaled_ok(cycles, MGW_CYCLES_SCALE, MGW_CYCLES_MAX)) {
        return MGW_FRAME_BAD_VALUE;
    }
    f.crc = 0u; /* mgw_e2e_p11_protect writes it */
    f.counter = counter;
    f.mode = msg->mode;
    f.request_id = msg->request_id;
    f.freq_hz = scaled_to_raw(freq, MGW_FREQ_HZ_SCALE);
    f.cycles = (uint16_t)scaled_to_raw(cycles, MGW_CYCLES_SCALE);
    (void)mgw_dbc_tune_request_pack(out, &f, MGW_DBC_TUNE_REQUEST_LENGTH);
    mgw_e2e_p11_protect(out, MGW_DBC_TUNE_REQUEST_LENGTH, MGW_DATA_ID(MGW_ID_TUNE_REQUEST));
    return MGW_FRAME_OK;
}

int mgw_unpack_tune_request(const uint8_t in[8], uint8_t dlc, mgw_tune_request *msg,
                            uint8_t *counter)
{
    struct mgw_dbc_tune_request_t f;
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DBC_TUNE_REQUEST_LENGTH, MGW_DATA_ID(MGW_ID_TUNE_REQUEST));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    (void)mgw_dbc_tune_request_unpack(&f, in, MGW_DBC_TUNE_REQUEST_LENGTH);
    msg->mode = f.mode;
    msg->request_id = f.request_id;
    msg->freq_hz = (mgw_real)mgw_dbc_tune_request_freq_hz_decode(f.freq_hz);
    msg->cycles = (mgw_real)mgw_dbc_tune_request_cycles_decode(f.cycles);
    return p11_counter(f.counter, counter);
}

/* --- TuneAck -------------------------------------------------------------------------------- */

int mgw_pack_tune_ack(const mgw_tune_ack *msg, uint8_t counter, uint8_t out[8])
{
    struct mgw_dbc_tune_ack_t f;
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    /* Encoder.tune_ack takes an AckStatus: only the named values 0..2. */
    if (counter > P11_COUNTER_MAX || msg->mode >= MGW_NUM_MODES ||
        msg->ack_status > MGW_ACK_REJECTED_BUSY) {
        return MGW_FRAME_BAD_VALUE;
    }
    f.crc = 0u;
    f.counter = counter;
    f.mode = msg->mode;
    f.request_id = msg->request_id;
    f.effective_index = msg->effective_index;
    f.ack_status = msg->ack_status;
    (void)mgw_dbc_tune_ack_pack(out, &f, MGW_DBC_TUNE_ACK_LENGTH);
    mgw_e2e_p11_protect(out, MGW_DBC_TUNE_ACK_LENGTH, MGW_DATA_ID(MGW_ID_TUNE_ACK));
    return MGW_FRAME_OK;
}

int mgw_unpack_tune_ack(const uint8_t in[8], uint8_t dlc, mgw_tune_ack *msg, uint8_t *counter)
{
    struct mgw_dbc_tune_ack_t f;
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DBC_TUNE_ACK_LENGTH, MGW_DATA_ID(MGW_ID_TUNE_ACK));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    (void)mgw_dbc_tune_ack_unpack(&f, in, MGW_DBC_TUNE_ACK_LENGTH);
    msg->mode = f.mode;
    msg->request_id = f.request_id;
    msg->effective_index = f.effective_index;
    msg->ack_status = f.ack_status; /* 3..15: in the DBC range, no name */
    return p11_counter(f.counter, counter);
}

/* --- RescanRequest, RescanResult ----------------------------------------------------------- */

int mgw_pack_rescan_request(const mgw_rescan_request *msg, uint8_t counter, uint8_t out[8])
{
    struct mgw_dbc_rescan_request_t f;
    double freq;
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    freq = (double)msg->freq_hz;
    if (counter > P11_COUNTER_MAX || msg->mode >= MGW_NUM_MODES || msg->instants < 3u ||
        !scaled_ok(freq, MGW_FREQ_HZ_SCALE, MGW_FREQ_HZ_MAX)) {
        return MGW_FRAME_BAD_VALUE;
    }
    f.crc = 0u;
    f.counter = counter;
    f.mode = msg->mode;
    f.request_id = msg->request_id;
    f.freq_hz = scaled_to_raw(freq, MGW_FREQ_HZ_SCALE);
    f.instants = msg->instants;
    (void)mgw_dbc_rescan_request_pack(out, &f, MGW_DBC_RESCAN_REQUEST_LENGTH);
    mgw_e2e_p11_protect(out, MGW_DBC_RESCAN_REQUEST_LENGTH, MGW_DATA_ID(MGW_ID_RESCAN_REQUEST));
    return MGW_FRAME_OK;
}

int mgw_unpack_rescan_request(const uint8_t in[8], uint8_t dlc, mgw_rescan_request *msg,
                              uint8_t *counter)
{
    struct mgw_dbc_rescan_request_t f;
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DBC_RESCAN_REQUEST_LENGTH, MGW_DATA_ID(MGW_ID_RESCAN_REQUEST));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    (void)mgw_dbc_rescan_request_unpack(&f, in, MGW_DBC_RESCAN_REQUEST_LENGTH);
    msg->mode = f.mode;
    msg->request_id = f.request_id;
    msg->freq_hz = (mgw_real)mgw_dbc_rescan_request_freq_hz_decode(f.freq_hz);
    msg->instants = f.instants;
    status = p11_counter(f.counter, counter);
    return (status == MGW_FRAME_OK && f.instants < 3u) ? MGW_FRAME_BAD_VALUE : status;
}

int mgw_pack_rescan_result(const mgw_rescan_result *msg, uint8_t counter, uint8_t out[8])
{
    struct mgw_dbc_rescan_result_t f;
    double freq;
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    freq = (double)msg->freq_hz;
    if (counter > P11_COUNTER_MAX || msg->mode >= MGW_NUM_MODES ||
        msg->outcome > MGW_RESCAN_REFUSED || msg->history > MGW_RESCAN_HISTORY_MAX ||
        !scaled_ok(freq, MGW_FREQ_HZ_SCALE, MGW_FREQ_HZ_MAX)) {
        return MGW_FRAME_BAD_VALUE;
    }
    f.crc = 0u;
    f.counter = counter;
    f.mode = msg->mode;
    f.request_id = msg->request_id;
    f.freq_hz = scaled_to_raw(freq, MGW_FREQ_HZ_SCALE);
    f.outcome = msg->outcome;
    f.history = msg->history;
    (void)mgw_dbc_rescan_result_pack(out, &f, MGW_DBC_RESCAN_RESULT_LENGTH);
    mgw_e2e_p11_protect(out, MGW_DBC_RESCAN_RESULT_LENGTH, MGW_DATA_ID(MGW_ID_RESCAN_RESULT));
    return MGW_FRAME_OK;
}

int mgw_unpack_rescan_result(const uint8_t in[8], uint8_t dlc, mgw_rescan_result *msg,
                             uint8_t *counter)
{
    struct mgw_dbc_rescan_result_t f;
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DBC_RESCAN_RESULT_LENGTH, MGW_DATA_ID(MGW_ID_RESCAN_RESULT));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    (void)mgw_dbc_rescan_result_unpack(&f, in, MGW_DBC_RESCAN_RESULT_LENGTH);
    msg->mode = f.mode;
    msg->request_id = f.request_id;
    msg->freq_hz = (mgw_real)mgw_dbc_rescan_result_freq_hz_decode(f.freq_hz);
    msg->outcome = f.outcome; /* 3..15: in the field, no name */
    msg->history = f.history;
    status = p11_counter(f.counter, counter);
    return (status == MGW_FRAME_OK && f.history > MGW_RESCAN_HISTORY_MAX)
               ? MGW_FRAME_BAD_VALUE
               : status;
}

/* --- RawSample ------------------------------------------------------------------------------ */

int mgw_pack_raw_sample(const mgw_raw_sample *msg, uint8_t counter, uint8_t out[8])
{
    struct mgw_dbc_raw_sample_t f;
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if (counter > P11_COUNTER_MAX || !isfinite(msg->value)) {
        return MGW_FRAME_BAD_VALUE;
    }
    f.crc = 0u;
    f.counter = counter;
    f.sample_index = msg->sample_index & 0xFFFFFu; /* the Encoder's index % 2**20 */
    f.value = msg->value;
    (void)mgw_dbc_raw_sample_pack(out, &f, MGW_DBC_RAW_SAMPLE_LENGTH);
    mgw_e2e_p11_protect(out, MGW_DBC_RAW_SAMPLE_LENGTH, MGW_DATA_ID(MGW_ID_RAW_SAMPLE));
    return MGW_FRAME_OK;
}

int mgw_unpack_raw_sample(const uint8_t in[8], uint8_t dlc, mgw_raw_sample *msg,
                          uint8_t *counter)
{
    struct mgw_dbc_raw_sample_t f;
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DBC_RAW_SAMPLE_LENGTH, MGW_DATA_ID(MGW_ID_RAW_SAMPLE));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    (void)mgw_dbc_raw_sample_unpack(&f, in, MGW_DBC_RAW_SAMPLE_LENGTH);
    msg->sample_index = f.sample_index;
    msg->value = f.value;
    status = p11_counter(f.counter, counter);
    return isfinite(msg->value) ? status : MGW_FRAME_BAD_VALUE;
}

/* --- FilteredSample_Mxx: the M00 layout under the CAN ID of the mode ------------------------ */

int mgw_pack_filtered_sample(const mgw_filtered_sample *msg, uint8_t counter, uint8_t out[8])
{
    struct mgw_dbc_filtered_sample_m00_t f;
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if (counter > P11_COUNTER_MAX || msg->mode >= MGW_NUM_MODES || !isfinite(msg->value)) {
        return MGW_FRAME_BAD_VALUE;
    }
    f.crc = 0u;
    f.counter = counter;
    f.tune_id = (uint8_t)(msg->tune_id & 7u); /* the Encoder's tune_id % 8 */
    f.pending = (uint8_t)(msg->pending != 0u);
    f.sample_index = msg->sample_index;
    f.value = msg->value;
    (void)mgw_dbc_filtered_sample_m00_pack(out, &f, MGW_DBC_FILTERED_SAMPLE_M00_LENGTH);
    mgw_e2e_p11_protect(out, MGW_DBC_FILTERED_SAMPLE_M00_LENGTH,
                        MGW_DATA_ID(MGW_ID_FILTERED_SAMPLE(msg->mode)));
    return MGW_FRAME_OK;
}

int mgw_unpack_filtered_sample(const uint8_t in[8], uint8_t dlc, uint8_t mode,
                               mgw_filtered_sample *msg, uint8_t *counter)
{
    struct mgw_dbc_filtered_sample_m00_t f;
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if (mode >= MGW_NUM_MODES) {
        return MGW_FRAME_BAD_VALUE;
    }
    status = p11_open(in, dlc, MGW_DBC_FILTERED_SAMPLE_M00_LENGTH,
                      MGW_DATA_ID(MGW_ID_FILTERED_SAMPLE(mode)));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    (void)mgw_dbc_filtered_sample_m00_unpack(&f, in, MGW_DBC_FILTERED_SAMPLE_M00_LENGTH);
    msg->mode = mode;
    msg->tune_id = f.tune_id;
    msg->pending = f.pending;
    msg->sample_index = f.sample_index;
    msg->value = f.value;
    status = p11_counter(f.counter, counter);
    return isfinite(msg->value) ? status : MGW_FRAME_BAD_VALUE;
}

/* --- ModalResultA / B ----------------------------------------------------------------------- */

int mgw_pack_modal_result_a(const mgw_modal_result_a *msg, uint8_t counter, uint8_t out[8])
{
    struct mgw_dbc_modal_result_a_t f;
    double freq, sigma;
    int clamped = 0;
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    freq = (double)msg->freq_hz;
    sigma = (double)msg->freq_sigma;
    if (counter > P11_COUNTER_MAX || msg->mode >= MGW_NUM_MODES || isnan(freq) || isnan(sigma)) {
        return MGW_FRAME_BAD_VALUE;
    }
    freq = clamp_field(freq, MGW_FREQ_HZ_MAX, &clamped);
    sigma = clamp_field(sigma, MGW_FREQ_SIGMA_MAX, &clamped);
    f.crc = 0u;
    f.counter = counter;
    f.mode = msg->mode;
    f.index_tag = msg->index_tag;
    f.freq_hz = scaled_to_raw(freq, MGW_FREQ_HZ_SCALE);
    f.freq_sigma = (uint16_t)scaled_to_raw(sigma, MGW_FREQ_SIGMA_SCALE);
    (void)mgw_dbc_modal_result_a_pack(out, &f, MGW_DBC_MODAL_RESULT_A_LENGTH);
    mgw_e2e_p11_protect(out, MGW_DBC_MODAL_RESULT_A_LENGTH, MGW_DATA_ID(MGW_ID_MODAL_RESULT_A));
    return clamped ? MGW_FRAME_CLAMPED : MGW_FRAME_OK;
}

int mgw_unpack_modal_result_a(const uint8_t in[8], uint8_t dlc, mgw_modal_result_a *msg,
                              uint8_t *counter)
{
    struct mgw_dbc_modal_result_a_t f;
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DBC_MODAL_RESULT_A_LENGTH, MGW_DATA_ID(MGW_ID_MODAL_RESULT_A));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    (void)mgw_dbc_modal_result_a_unpack(&f, in, MGW_DBC_MODAL_RESULT_A_LENGTH);
    msg->mode = f.mode;
    msg->index_tag = f.index_tag;
    msg->freq_hz = (mgw_real)mgw_dbc_modal_result_a_freq_hz_decode(f.freq_hz);
    msg->freq_sigma = (mgw_real)mgw_dbc_modal_result_a_freq_sigma_decode(f.freq_sigma);
    return p11_counter(f.counter, counter);
}

int mgw_pack_modal_result_b(const mgw_modal_result_b *msg, uint8_t counter, uint8_t out[8])
{
    struct mgw_dbc_modal_result_b_t f;
    double damping, sigma;
    int clamped = 0;
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    damping = (double)msg->damping;
    sigma = (double)msg->damping_sigma;
    if (counter > P11_COUNTER_MAX || msg->mode >= MGW_NUM_MODES || isnan(damping) ||
        isnan(sigma)) {
        return MGW_FRAME_BAD_VALUE;
    }
    damping = clamp_field(damping, MGW_DAMPING_MAX, &clamped);
    sigma = clamp_field(sigma, MGW_DAMPING_SIGMA_MAX, &clamped);
    f.crc = 0u;
    f.counter = counter;
    f.mode = msg->mode;
    f.index_tag = msg->index_tag;
    f.damping = (uint16_t)scaled_to_raw(damping, MGW_DAMPING_SCALE);
    f.damping_sigma = (uint16_t)scaled_to_raw(sigma, MGW_DAMPING_SIGMA_SCALE);
    f.status = (uint8_t)(msg->status | (clamped ? MGW_RESULT_DAMPING_CLAMPED : 0u));
    (void)mgw_dbc_modal_result_b_pack(out, &f, MGW_DBC_MODAL_RESULT_B_LENGTH);
    mgw_e2e_p11_protect(out, MGW_DBC_MODAL_RESULT_B_LENGTH, MGW_DATA_ID(MGW_ID_MODAL_RESULT_B));
    return clamped ? MGW_FRAME_CLAMPED : MGW_FRAME_OK;
}

int mgw_unpack_modal_result_b(const uint8_t in[8], uint8_t dlc, mgw_modal_result_b *msg,
                              uint8_t *counter)
{
    struct mgw_dbc_modal_result_b_t f;
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DBC_MODAL_RESULT_B_LENGTH, MGW_DATA_ID(MGW_ID_MODAL_RESULT_B));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    (void)mgw_dbc_modal_result_b_unpack(&f, in, MGW_DBC_MODAL_RESULT_B_LENGTH);
    msg->mode = f.mode;
    msg->index_tag = f.index_tag;
    msg->damping = (mgw_real)mgw_dbc_modal_result_b_damping_decode(f.damping);
    msg->damping_sigma = (mgw_real)mgw_dbc_modal_result_b_damping_sigma_decode(f.damping_sigma);
    msg->status = f.status;
    return p11_counter(f.counter, counter);
}

int mgw_pack_modal_result(const mgw_modal_result *msg, uint8_t counter_a, uint8_t counter_b,
                          uint8_t out_a[8], uint8_t out_b[8])
{
    mgw_modal_result_a a;
    mgw_modal_result_b b;
    int status_a;
    int status_b;
    if (msg == NULL || out_a == NULL || out_b == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    /* Everything the two packs could refuse, first: then neither frame is written. */
    if (counter_a > P11_COUNTER_MAX || counter_b > P11_COUNTER_MAX || msg->mode >= MGW_NUM_MODES ||
        isnan(msg->freq_hz) || isnan(msg->freq_sigma) || isnan(msg->damping) ||
        isnan(msg->damping_sigma)) {
        return MGW_FRAME_BAD_VALUE;
    }
    a.mode = msg->mode;
    a.index_tag = msg->index_tag;
    a.freq_hz = msg->freq_hz;
    a.freq_sigma = msg->freq_sigma;
    b.mode = msg->mode;
    b.index_tag = msg->index_tag;
    b.damping = msg->damping;
    b.damping_sigma = msg->damping_sigma;
    status_a = mgw_pack_modal_result_a(&a, counter_a, out_a);
    b.status = (uint8_t)(msg->status |
                         (status_a == MGW_FRAME_CLAMPED ? MGW_RESULT_FREQ_CLAMPED : 0u));
    status_b = mgw_pack_modal_result_b(&b, counter_b, out_b);
    if (status_a < 0 || status_b < 0) {
        return MGW_FRAME_BAD_VALUE; /* not reached: checked above */
    }
    return (status_a == MGW_FRAME_CLAMPED || status_b == MGW_FRAME_CLAMPED) ? MGW_FRAME_CLAMPED
                                                                          : MGW_FRAME_OK;
}

/* --- Heartbeat: the Heartbeat_DAQ layout under the CAN ID of the node ----------------------- */

int mgw_pack_heartbeat(const mgw_heartbeat *msg, uint8_t counter, uint8_t out[8])
{
    struct mgw_dbc_heartbeat_daq_t f;
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if (counter > P11_COUNTER_MAX || msg->node < MGW_NODE_DAQ || msg->node > MGW_NODE_GATEWAY) {
        return MGW_FRAME_BAD_VALUE;
    }
    f.crc = 0u;
    f.counter = counter;
    f.end_of_stream = (uint8_t)(msg->end_of_stream != 0u);
    f.frames_sent = msg->frames_sent;
    f.e2_e_errors = (uint16_t)(msg->e2e_errors > 0xFFFFu ? 0xFFFFu : msg->e2e_errors);
    (void)mgw_dbc_heartbeat_daq_pack(out, &f, MGW_DBC_HEARTBEAT_DAQ_LENGTH);
    mgw_e2e_p11_protect(out, MGW_DBC_HEARTBEAT_DAQ_LENGTH,
                        MGW_DATA_ID(MGW_ID_HEARTBEAT(msg->node)));
    return MGW_FRAME_OK;
}

int mgw_unpack_heartbeat(const uint8_t in[8], uint8_t dlc, uint8_t node, mgw_heartbeat *msg,
                         uint8_t *counter)
{
    struct mgw_dbc_heartbeat_daq_t f;
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if (node < MGW_NODE_DAQ || node > MGW_NODE_GATEWAY) {
        return MGW_FRAME_BAD_VALUE;
    }
    status = p11_open(in, dlc, MGW_DBC_HEARTBEAT_DAQ_LENGTH, MGW_DATA_ID(MGW_ID_HEARTBEAT(node)));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    (void)mgw_dbc_heartbeat_daq_unpack(&f, in, MGW_DBC_HEARTBEAT_DAQ_LENGTH);
    msg->node = node;
    msg->end_of_stream = f.end_of_stream;
    msg->frames_sent = f.frames_sent;
    msg->e2e_errors = f.e2_e_errors;
    return p11_counter(f.counter, counter);
}

/* --- ScanRequest and ScanBin ------------------------------------------------------------------ */

int mgw_pack_scan_request(const mgw_scan_request *msg, uint8_t counter, uint8_t out[8])
{
    struct mgw_dbc_scan_request_t f;
    double lo, hi, seconds;
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    lo = (double)msg->lo_hz;
    hi = (double)msg->hi_hz;
    seconds = (double)msg->seconds;
    if (counter > P11_COUNTER_MAX || !scaled_ok(lo, MGW_SCAN_SCALE, MGW_SCAN_MAX) ||
        !scaled_ok(hi, MGW_SCAN_SCALE, MGW_SCAN_MAX) || !scaled_ok(seconds, MGW_SCAN_SCALE, MGW_SCAN_MAX)) {
        return MGW_FRAME_BAD_VALUE;
    }
    f.crc = 0u;
    f.counter = counter;
    f.scan_id = (uint8_t)(msg->scan_id & 0x0Fu); /* the Encoder's scan_id % 16 */
    f.lo_hz = (uint16_t)scaled_to_raw(lo, MGW_SCAN_SCALE);
    f.hi_hz = (uint16_t)scaled_to_raw(hi, MGW_SCAN_SCALE);
    f.seconds = (uint16_t)scaled_to_raw(seconds, MGW_SCAN_SCALE);
    (void)mgw_dbc_scan_request_pack(out, &f, MGW_DBC_SCAN_REQUEST_LENGTH);
    mgw_e2e_p11_protect(out, MGW_DBC_SCAN_REQUEST_LENGTH, MGW_DATA_ID(MGW_ID_SCAN_REQUEST));
    return MGW_FRAME_OK;
}

int mgw_unpack_scan_request(const uint8_t in[8], uint8_t dlc, mgw_scan_request *msg, uint8_t *counter)
{
    struct mgw_dbc_scan_request_t f;
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DBC_SCAN_REQUEST_LENGTH, MGW_DATA_ID(MGW_ID_SCAN_REQUEST));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    (void)mgw_dbc_scan_request_unpack(&f, in, MGW_DBC_SCAN_REQUEST_LENGTH);
    msg->scan_id = f.scan_id;
    msg->lo_hz = (mgw_real)mgw_dbc_scan_request_lo_hz_decode(f.lo_hz);
    msg->hi_hz = (mgw_real)mgw_dbc_scan_request_hi_hz_decode(f.hi_hz);
    msg->seconds = (mgw_real)mgw_dbc_scan_request_seconds_decode(f.seconds);
    return p11_counter(f.counter, counter);
}

int mgw_pack_scan_bin(const mgw_scan_bin *msg, uint8_t counter, uint8_t out[8])
{
    struct mgw_dbc_scan_bin_t f;
    double envelope;
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    envelope = (double)msg->envelope;
    if (counter > P11_COUNTER_MAX || !isfinite(msg->power) || msg->bin >= MGW_SCAN_BINS ||
        !scaled_ok(envelope, MGW_ENVELOPE_SCALE, MGW_ENVELOPE_MAX)) {
        return MGW_FRAME_BAD_VALUE;
    }
    f.crc = 0u;
    f.counter = counter;
    f.last = (msg->last != 0u) ? 1u : 0u;
    f.bin = msg->bin;
    f.envelope = (uint16_t)scaled_to_raw(envelope, MGW_ENVELOPE_SCALE);
    f.power = msg->power;
    (void)mgw_dbc_scan_bin_pack(out, &f, MGW_DBC_SCAN_BIN_LENGTH);
    mgw_e2e_p11_protect(out, MGW_DBC_SCAN_BIN_LENGTH, MGW_DATA_ID(MGW_ID_SCAN_BIN));
    return MGW_FRAME_OK;
}

int mgw_unpack_scan_bin(const uint8_t in[8], uint8_t dlc, mgw_scan_bin *msg, uint8_t *counter)
{
    struct mgw_dbc_scan_bin_t f;
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DBC_SCAN_BIN_LENGTH, MGW_DATA_ID(MGW_ID_SCAN_BIN));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    (void)mgw_dbc_scan_bin_unpack(&f, in, MGW_DBC_SCAN_BIN_LENGTH);
    msg->last = f.last;
    msg->bin = f.bin;
    msg->envelope = (mgw_real)mgw_dbc_scan_bin_envelope_decode(f.envelope);
    msg->power = f.power;
    status = p11_counter(f.counter, counter);
    return isfinite(msg->power) ? status : MGW_FRAME_BAD_VALUE;
}

/* --- FlightCondition ------------------------------------------------------------------------ */

int mgw_pack_flight_condition(const mgw_flight_condition *msg, uint8_t counter, uint8_t out[8])
{
    struct mgw_dbc_flight_condition_t f;
    double airspeed;
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    airspeed = (double)msg->airspeed;
    if (counter > P11_COUNTER_MAX || !scaled_ok(airspeed, MGW_AIRSPEED_SCALE, MGW_AIRSPEED_MAX)) {
        return MGW_FRAME_BAD_VALUE;
    }
    f.crc = 0u;
    f.counter = counter;
    f.airspeed = (uint16_t)scaled_to_raw(airspeed, MGW_AIRSPEED_SCALE);
    f.sample_index = msg->sample_index;
    (void)mgw_dbc_flight_condition_pack(out, &f, MGW_DBC_FLIGHT_CONDITION_LENGTH);
    mgw_e2e_p11_protect(out, MGW_DBC_FLIGHT_CONDITION_LENGTH, MGW_DATA_ID(MGW_ID_FLIGHT_CONDITION));
    return MGW_FRAME_OK;
}

int mgw_unpack_flight_condition(const uint8_t in[8], uint8_t dlc, mgw_flight_condition *msg,
                                uint8_t *counter)
{
    struct mgw_dbc_flight_condition_t f;
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DBC_FLIGHT_CONDITION_LENGTH, MGW_DATA_ID(MGW_ID_FLIGHT_CONDITION));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    (void)mgw_dbc_flight_condition_unpack(&f, in, MGW_DBC_FLIGHT_CONDITION_LENGTH);
    msg->airspeed = (mgw_real)mgw_dbc_flight_condition_airspeed_decode(f.airspeed);
    msg->sample_index = f.sample_index;
    return p11_counter(f.counter, counter);
}

/* --- FlutterWarning and FlutterMargin ------------------------------------------------------- */

/* A speed's raw value: NotAvailable for NaN and +inf, clamped above; -1 for a negative one. */
static int32_t speed_raw(double v)
{
    if (isnan(v) || v == (double)INFINITY) {
        return (int32_t)MGW_NOT_AVAILABLE_RAW;
    }
    if (v < 0.0) {
        return -1;
    }
    return (int32_t)scaled_to_raw(v > MGW_FLUTTER_SPEED_MAX ? MGW_FLUTTER_SPEED_MAX : v, MGW_FLUTTER_SPEED_SCALE);
}

int mgw_pack_flutter_report(const mgw_flutter_report *msg, uint8_t counter_w, uint8_t counter_m,
                            uint8_t out_w[8], uint8_t out_m[8])
{
    struct mgw_dbc_flutter_warning_t w;
    struct mgw_dbc_flutter_margin_t m;
    double margin, sigma;
    int32_t speed, lo, hi;
    if (msg == NULL || out_w == NULL || out_m == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    margin = (double)msg->margin;
    sigma = (double)msg->margin_sigma;
    speed = speed_raw((double)msg->speed);
    lo = speed_raw((double)msg->speed_lo);
    hi = speed_raw((double)msg->speed_hi);
    if (counter_w > P11_COUNTER_MAX || counter_m > P11_COUNTER_MAX || msg->method > 1u || msg->level > 2u ||
        speed < 0 || lo < 0 || hi < 0 || isinf(margin) || fabs(margin) > FLOAT32_MAX || sigma < 0.0) {
        return MGW_FRAME_BAD_VALUE;
    }
    w.crc = 0u;
    w.counter = counter_w;
    w.method = msg->method;
    w.level = msg->level;
    w.flutter_speed = (uint16_t)speed;
    w.flutter_speed_lo = (uint16_t)lo;
    w.flutter_speed_hi = (uint16_t)hi;
    m.crc = 0u;
    m.counter = counter_m;
    m.method = msg->method;
    m.margin_valid = (uint8_t)!isnan(margin);
    m.margin = isnan(margin) ? 0.0f : (float)margin;
    if (isnan(margin) || isnan(sigma) || margin == 0.0) {
        m.margin_sigma_ratio = (uint16_t)MGW_NOT_AVAILABLE_RAW;
    } else {
        double ratio = sigma / fabs(margin);
        m.margin_sigma_ratio = (uint16_t)scaled_to_raw(ratio > MGW_SIGMA_RATIO_MAX ? MGW_SIGMA_RATIO_MAX : ratio,
                                                       MGW_SIGMA_RATIO_SCALE);
    }
    (void)mgw_dbc_flutter_warning_pack(out_w, &w, MGW_DBC_FLUTTER_WARNING_LENGTH);
    mgw_e2e_p11_protect(out_w, MGW_DBC_FLUTTER_WARNING_LENGTH, MGW_DATA_ID(MGW_ID_FLUTTER_WARNING));
    (void)mgw_dbc_flutter_margin_pack(out_m, &m, MGW_DBC_FLUTTER_MARGIN_LENGTH);
    mgw_e2e_p11_protect(out_m, MGW_DBC_FLUTTER_MARGIN_LENGTH, MGW_DATA_ID(MGW_ID_FLUTTER_MARGIN));
    return MGW_FRAME_OK;
}

static mgw_real speed_of_raw(uint16_t raw, mgw_real not_available)
{
    return raw == MGW_NOT_AVAILABLE_RAW ? not_available : (mgw_real)((double)raw * MGW_FLUTTER_SPEED_SCALE);
}

int mgw_unpack_flutter_warning(const uint8_t in[8], uint8_t dlc, mgw_flutter_warning *msg,
                               uint8_t *counter)
{
    struct mgw_dbc_flutter_warning_t f;
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DBC_FLUTTER_WARNING_LENGTH, MGW_DATA_ID(MGW_ID_FLUTTER_WARNING));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    (void)mgw_dbc_flutter_warning_unpack(&f, in, MGW_DBC_FLUTTER_WARNING_LENGTH);
    msg->method = f.method;
    msg->level = f.level;
    msg->speed = speed_of_raw(f.flutter_speed, (mgw_real)NAN);
    msg->speed_lo = speed_of_raw(f.flutter_speed_lo, (mgw_real)NAN);
    msg->speed_hi = speed_of_raw(f.flutter_speed_hi, (mgw_real)INFINITY);
    status = p11_counter(f.counter, counter);
    return (f.method > 1u || f.level > 2u) ? MGW_FRAME_BAD_VALUE : status; /* the DBC ranges */
}

int mgw_unpack_flutter_margin(const uint8_t in[8], uint8_t dlc, mgw_flutter_margin_msg *msg,
                              uint8_t *counter)
{
    struct mgw_dbc_flutter_margin_t f;
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DBC_FLUTTER_MARGIN_LENGTH, MGW_DATA_ID(MGW_ID_FLUTTER_MARGIN));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    (void)mgw_dbc_flutter_margin_unpack(&f, in, MGW_DBC_FLUTTER_MARGIN_LENGTH);
    msg->method = f.method;
    msg->margin_valid = f.margin_valid;
    msg->margin = (mgw_real)f.margin;
    msg->sigma_ratio = f.margin_sigma_ratio == MGW_NOT_AVAILABLE_RAW
                           ? (mgw_real)NAN
                           : (mgw_real)((double)f.margin_sigma_ratio * MGW_SIGMA_RATIO_SCALE);
    status = p11_counter(f.counter, counter);
    return (isfinite(f.margin) && f.method <= 1u) ? status : MGW_FRAME_BAD_VALUE;
}

/* --- FD sample frames ----------------------------------------------------------------------- */

/* The first `count` samples finite (the Encoder's _float32 check). */
static int samples_finite(const float *samples, unsigned count)
{
    unsigned k;
    for (k = 0u; k < count; k++) {
        if (!isfinite(samples[k])) {
            return 0;
        }
    }
    return 1;
}

/* The first `count` samples, the rest 0.0f (the Encoder's padding, all bits zero). */
static void padded_samples(float *dst, const float *samples, unsigned count, unsigned slots)
{
    unsigned k;
    for (k = 0u; k < slots; k++) {
        dst[k] = (k < count) ? samples[k] : 0.0f;
    }
}

int mgw_pack_raw_sample_fd(const mgw_raw_sample_fd *msg, uint8_t counter, uint8_t out[64])
{
    struct mgw_dbc_raw_sample_fd_t f;
    float s[MGW_RAW_SAMPLE_FD_SLOTS];
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if (msg->count < 1u || msg->count > MGW_RAW_SAMPLE_FD_SLOTS ||
        !samples_finite(msg->samples, msg->count)) {
        return MGW_FRAME_BAD_VALUE;
    }
    padded_samples(s, msg->samples, msg->count, MGW_RAW_SAMPLE_FD_SLOTS);
    f.crc = 0u; /* mgw_e2e_p05_protect writes it */
    f.counter = counter;
    f.count = msg->count;
    f.first_index = msg->first_index;
    f.sample00 = s[0];
    f.sample01 = s[1];
    f.sample02 = s[2];
    f.sample03 = s[3];
    f.sample04 = s[4];
    f.sample05 = s[5];
    f.sample06 = s[6];
    f.sample07 = s[7];
    f.sample08 = s[8];
    f.sample09 = s[9];
    f.sample10 = s[10];
    f.sample11 = s[11];
    f.sample12 = s[12];
    f.sample13 = s[13];
    (void)mgw_dbc_raw_sample_fd_pack(out, &f, MGW_DBC_RAW_SAMPLE_FD_LENGTH);
    mgw_e2e_p05_protect(out, MGW_DBC_RAW_SAMPLE_FD_LENGTH, MGW_DATA_ID(MGW_ID_RAW_SAMPLE_FD));
    return MGW_FRAME_OK;
}

int mgw_unpack_raw_sample_fd(const uint8_t in[64], uint8_t len, mgw_raw_sample_fd *msg,
                             uint8_t *counter)
{
    struct mgw_dbc_raw_sample_fd_t f;
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p05_open(in, len, MGW_DBC_RAW_SAMPLE_FD_LENGTH, MGW_DATA_ID(MGW_ID_RAW_SAMPLE_FD));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    (void)mgw_dbc_raw_sample_fd_unpack(&f, in, MGW_DBC_RAW_SAMPLE_FD_LENGTH);
    msg->count = f.count;
    msg->first_index = f.first_index;
    msg->samples[0] = f.sample00;
    msg->samples[1] = f.sample01;
    msg->samples[2] = f.sample02;
    msg->samples[3] = f.sample03;
    msg->samples[4] = f.sample04;
    msg->samples[5] = f.sample05;
    msg->samples[6] = f.sample06;
    msg->samples[7] = f.sample07;
    msg->samples[8] = f.sample08;
    msg->samples[9] = f.sample09;
    msg->samples[10] = f.sample10;
    msg->samples[11] = f.sample11;
    msg->samples[12] = f.sample12;
    msg->samples[13] = f.sample13;
    if (counter != NULL) {
        *counter = f.counter;
    }
    /* The Decoder looks at the samples before Count only (all of them when Count is 15). */
    if (msg->count < 1u || msg->count > MGW_RAW_SAMPLE_FD_SLOTS ||
        !samples_finite(msg->samples, msg->count)) {
        return MGW_FRAME_BAD_VALUE;
    }
    return MGW_FRAME_OK;
}

int mgw_pack_filtered_sample_fd(const mgw_filtered_sample_fd *msg, uint8_t counter,
                                uint8_t out[64])
{
    struct mgw_dbc_filtered_sample_fd_t f;
    float s[MGW_FILTERED_SAMPLE_FD_SLOTS];
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if (msg->mode >= MGW_NUM_MODES || msg->count < 1u ||
        msg->count > MGW_FILTERED_SAMPLE_FD_SLOTS || msg->index_step < 1u ||
        !samples_finite(msg->samples, msg->count)) {
        return MGW_FRAME_BAD_VALUE;
    }
    padded_samples(s, msg->samples, msg->count, MGW_FILTERED_SAMPLE_FD_SLOTS);
    f.crc = 0u;
    f.counter = counter;
    f.mode = msg->mode;
    f.count = msg->count;
    f.tune_id = (uint8_t)(msg->tune_id & 7u);
    f.pending = (uint8_t)(msg->pending != 0u);
    f.index_step = msg->index_step;
    f.first_index = msg->first_index;
    f.sample00 = s[0];
    f.sample01 = s[1];
    f.sample02 = s[2];
    f.sample03 = s[3];
    f.sample04 = s[4];
    f.sample05 = s[5];
    f.sample06 = s[6];
    f.sample07 = s[7];
    f.sample08 = s[8];
    f.sample09 = s[9];
    f.sample10 = s[10];
    f.sample11 = s[11];
    f.sample12 = s[12];
    (void)mgw_dbc_filtered_sample_fd_pack(out, &f, MGW_DBC_FILTERED_SAMPLE_FD_LENGTH);
    mgw_e2e_p05_protect(out, MGW_DBC_FILTERED_SAMPLE_FD_LENGTH,
                        MGW_DATA_ID(MGW_ID_FILTERED_SAMPLE_FD));
    return MGW_FRAME_OK;
}

int mgw_unpack_filtered_sample_fd(const uint8_t in[64], uint8_t len, mgw_filtered_sample_fd *msg,
                                  uint8_t *counter)
{
    struct mgw_dbc_filtered_sample_fd_t f;
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p05_open(in, len, MGW_DBC_FILTERED_SAMPLE_FD_LENGTH,
                      MGW_DATA_ID(MGW_ID_FILTERED_SAMPLE_FD));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    (void)mgw_dbc_filtered_sample_fd_unpack(&f, in, MGW_DBC_FILTERED_SAMPLE_FD_LENGTH);
    msg->mode = f.mode;
    msg->count = f.count;
    msg->tune_id = f.tune_id;
    msg->pending = f.pending;
    msg->index_step = f.index_step;
    msg->first_index = f.first_index;
    msg->samples[0] = f.sample00;
    msg->samples[1] = f.sample01;
    msg->samples[2] = f.sample02;
    msg->samples[3] = f.sample03;
    msg->samples[4] = f.sample04;
    msg->samples[5] = f.sample05;
    msg->samples[6] = f.sample06;
    msg->samples[7] = f.sample07;
    msg->samples[8] = f.sample08;
    msg->samples[9] = f.sample09;
    msg->samples[10] = f.sample10;
    msg->samples[11] = f.sample11;
    msg->samples[12] = f.sample12;
    if (counter != NULL) {
        *counter = f.counter;
    }
    /* The Decoder looks at the samples before Count only. */
    if (msg->count < 1u || msg->count > MGW_FILTERED_SAMPLE_FD_SLOTS || msg->index_step < 1u ||
        !samples_finite(msg->samples, msg->count)) {
        return MGW_FRAME_BAD_VALUE;
    }
    return MGW_FRAME_OK;
}
