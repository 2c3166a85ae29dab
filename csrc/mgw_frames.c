/**
 * @file mgw_frames.c
 * @brief Pack, unpack and E2E protection of the modal-gateway CAN frames (see mgw_frames.h).
 *
 * Written by hand from gateway/protocol/modal_gateway.dbc; tests/test_c_frames.py compares
 * every frame with cantools and gateway.protocol. Every DBC signal is Intel ('@1'), so one
 * bit-field helper pair (put_le/get_le) does all the layout; there is no Motorola signal.
 */
#include "mgw_frames.h"

#include <math.h>
#include <string.h>

/* float32 signals are moved as IEEE 754 bit patterns through memcpy. */
typedef char mgw_frames_float_is_32_bits[(sizeof(float) == 4u) ? 1 : -1];

#define P11_COUNTER_MAX 14u /* counter 0..14; 15 is never sent */
#define P05_CRC_MIN_LEN 4u  /* cantools' compute_profile5_crc needs 4 bytes */

/* --- bit fields ----------------------------------------------------------------------------- */

/* Intel byte order: bit n of the frame is bit n % 8 of byte n / 8, the signal's LSB at `start`
   (cantools' little_endian signals). `buf` starts zeroed; bits are ORed in. len <= 32. */
static void put_le(uint8_t *buf, unsigned start, unsigned len, uint32_t raw)
{
    unsigned i = 0u;
    while (i < len) {
        unsigned pos = start + i;
        unsigned shift = pos & 7u;
        unsigned n = 8u - shift;
        if (n > len - i) {
            n = len - i;
        }
        buf[pos >> 3] = (uint8_t)(buf[pos >> 3] | (((raw >> i) & ((1u << n) - 1u)) << shift));
        i += n;
    }
}

static uint32_t get_le(const uint8_t *buf, unsigned start, unsigned len)
{
    uint32_t raw = 0u;
    unsigned i = 0u;
    while (i < len) {
        unsigned pos = start + i;
        unsigned shift = pos & 7u;
        unsigned n = 8u - shift;
        if (n > len - i) {
            n = len - i;
        }
        raw |= (((uint32_t)buf[pos >> 3] >> shift) & ((1u << n) - 1u)) << i;
        i += n;
    }
    return raw;
}

static uint32_t f32_bits(float value)
{
    uint32_t bits;
    memcpy(&bits, &value, sizeof bits);
    return bits;
}

static float f32_from_bits(uint32_t bits)
{
    float value;
    memcpy(&value, &bits, sizeof value);
    return value;
}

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
   rounding mode. After scaled_ok the result lies in 0 .. max / scale. */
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

/* cantools raw_to_scaled: raw * scale + offset, in double (offset is 0). */
static mgw_real raw_to_scaled(uint32_t raw, double scale)
{
    return (mgw_real)((double)raw * scale);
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

/* --- CRCs ----------------------------------------------------------------------------------- */

/* CRC-8 poly 0x1D, MSB first, four bits at a time: entry n is n << 4 shifted through 4 steps. */
static const uint8_t crc8_nibble[16] = {0x00u, 0x1Du, 0x3Au, 0x27u, 0x74u, 0x69u, 0x4Eu, 0x53u,
                                        0xE8u, 0xF5u, 0xD2u, 0xCFu, 0x9Cu, 0x81u, 0xA6u, 0xBBu};

/* CRC-16/CCITT poly 0x1021, MSB first, four bits at a time. */
static const uint16_t crc16_nibble[16] = {0x0000u, 0x1021u, 0x2042u, 0x3063u, 0x4084u, 0x50A5u,
                                          0x60C6u, 0x70E7u, 0x8108u, 0x9129u, 0xA14Au, 0xB16Bu,
                                          0xC18Cu, 0xD1ADu, 0xE1CEu, 0xF1EFu};

static uint8_t crc8_update(uint8_t crc, uint8_t byte)
{
    unsigned reg = (unsigned)crc ^ byte;
    reg = ((reg << 4) & 0xFFu) ^ crc8_nibble[reg >> 4];
    reg = ((reg << 4) & 0xFFu) ^ crc8_nibble[reg >> 4];
    return (uint8_t)reg;
}

static uint16_t crc16_update(uint16_t crc, uint8_t byte)
{
    unsigned reg = crc;
    reg = ((reg << 4) & 0xFFFFu) ^ crc16_nibble[(reg >> 12) ^ ((unsigned)byte >> 4)];
    reg = ((reg << 4) & 0xFFFFu) ^ crc16_nibble[(reg >> 12) ^ ((unsigned)byte & 0x0Fu)];
    return (uint16_t)reg;
}

uint8_t mgw_crc8_sae_j1850(const uint8_t *data, size_t len)
{
    uint8_t crc = 0xFFu;
    size_t i;
    for (i = 0u; i < len; i++) {
        crc = crc8_update(crc, data[i]);
    }
    return (uint8_t)(crc ^ 0xFFu);
}

uint8_t mgw_e2e_p11_crc(const uint8_t *data, size_t len, uint16_t data_id)
{
    uint8_t crc = 0x00u;
    size_t i;
    crc = crc8_update(crc, (uint8_t)(data_id & 0xFFu));
    crc = crc8_update(crc, (uint8_t)(data_id >> 8));
    for (i = 1u; i < len; i++) {
        crc = crc8_update(crc, data[i]);
    }
    return crc;
}

uint16_t mgw_e2e_p05_crc(const uint8_t *data, size_t len, uint16_t data_id)
{
    uint16_t crc = 0xFFFFu;
    size_t i;
    for (i = 2u; i < len; i++) {
        crc = crc16_update(crc, data[i]);
    }
    crc = crc16_update(crc, (uint8_t)(data_id & 0xFFu));
    return crc16_update(crc, (uint8_t)(data_id >> 8));
}

/* --- frame headers -------------------------------------------------------------------------- */

/* Profile 11 header: CRC 0|8, Counter 8|4. */
static void p11_begin(uint8_t out[8], uint8_t counter)
{
    memset(out, 0, MGW_CLASSIC_LEN);
    out[1] = (uint8_t)(counter & 0x0Fu);
}

static void p11_seal(uint8_t out[8], uint16_t data_id)
{
    out[0] = mgw_e2e_p11_crc(out, MGW_CLASSIC_LEN, data_id);
}

/* Length, then CRC, as the Decoder checks them. */
static int p11_open(const uint8_t *in, uint8_t dlc, uint16_t data_id)
{
    if (dlc != MGW_CLASSIC_LEN) {
        return MGW_FRAME_WRONG_LENGTH;
    }
    if (in[0] != mgw_e2e_p11_crc(in, MGW_CLASSIC_LEN, data_id)) {
        return MGW_FRAME_WRONG_CRC;
    }
    return MGW_FRAME_OK;
}

/* The counter of a good frame; a 15 is outside Counter's DBC range 0..14: BAD_VALUE. */
static int p11_counter(const uint8_t *in, uint8_t *counter)
{
    uint8_t c = (uint8_t)(in[1] & 0x0Fu);
    if (counter != NULL) {
        *counter = c;
    }
    return (c > P11_COUNTER_MAX) ? MGW_FRAME_BAD_VALUE : MGW_FRAME_OK;
}

/* Profile 5 header: CRC 0|16 little-endian, Counter 16|8. */
static void p05_begin(uint8_t out[64], uint8_t counter)
{
    memset(out, 0, MGW_FD_LEN);
    out[2] = counter;
}

static void p05_seal(uint8_t out[64], uint16_t data_id)
{
    uint16_t crc = mgw_e2e_p05_crc(out, MGW_FD_LEN, data_id);
    out[0] = (uint8_t)(crc & 0xFFu);
    out[1] = (uint8_t)(crc >> 8);
}

static int p05_open(const uint8_t *in, uint8_t len, uint16_t data_id)
{
    uint16_t crc;
    if (len != MGW_FD_LEN) {
        return MGW_FRAME_WRONG_LENGTH;
    }
    crc = mgw_e2e_p05_crc(in, MGW_FD_LEN, data_id);
    if (in[0] != (uint8_t)(crc & 0xFFu) || in[1] != (uint8_t)(crc >> 8)) {
        return MGW_FRAME_WRONG_CRC;
    }
    return MGW_FRAME_OK;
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
    uint16_t cycle_ms;
    int fd = 0;
    if (info == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    switch (msg) {
    case MGW_MSG_TUNE_REQUEST:
        can_id = MGW_ID_TUNE_REQUEST;
        cycle_ms = 0u;
        break;
    case MGW_MSG_TUNE_ACK:
        can_id = MGW_ID_TUNE_ACK;
        cycle_ms = 0u;
        break;
    case MGW_MSG_RAW_SAMPLE:
        can_id = MGW_ID_RAW_SAMPLE;
        cycle_ms = 1u;
        break;
    case MGW_MSG_RAW_SAMPLE_FD:
        can_id = MGW_ID_RAW_SAMPLE_FD;
        cycle_ms = 14u;
        fd = 1;
        break;
    case MGW_MSG_FILTERED_SAMPLE:
        if (sub >= MGW_NUM_MODES) {
            return MGW_FRAME_BAD_VALUE;
        }
        can_id = MGW_ID_FILTERED_SAMPLE(sub);
        cycle_ms = 10u;
        break;
    case MGW_MSG_FILTERED_SAMPLE_FD:
        can_id = MGW_ID_FILTERED_SAMPLE_FD;
        cycle_ms = 130u;
        fd = 1;
        break;
    case MGW_MSG_MODAL_RESULT_A:
        can_id = MGW_ID_MODAL_RESULT_A;
        cycle_ms = 10u;
        break;
    case MGW_MSG_MODAL_RESULT_B:
        can_id = MGW_ID_MODAL_RESULT_B;
        cycle_ms = 10u;
        break;
    case MGW_MSG_HEARTBEAT:
        if (sub < MGW_NODE_DAQ || sub > MGW_NODE_GATEWAY) {
            return MGW_FRAME_BAD_VALUE;
        }
        can_id = MGW_ID_HEARTBEAT(sub);
        cycle_ms = 100u;
        break;
    default:
        return MGW_FRAME_BAD_VALUE;
    }
    info->can_id = (uint16_t)can_id;
    info->data_id = MGW_DATA_ID(can_id);
    info->cycle_ms = cycle_ms;
    info->length = (uint8_t)(fd ? MGW_FD_LEN : MGW_CLASSIC_LEN);
    info->profile = (uint8_t)(fd ? MGW_E2E_P05 : MGW_E2E_P11);
    info->max_delta_counter = 3u;
    info->is_fd = (uint8_t)fd;
    return MGW_FRAME_OK;
}

/* --- TuneRequest ---------------------------------------------------------------------------- */

int mgw_pack_tune_request(const mgw_tune_request *msg, uint8_t counter, uint8_t out[8])
{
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
    p11_begin(out, counter);
    put_le(out, 12u, 4u, msg->mode);
    put_le(out, 16u, 8u, msg->request_id);
    put_le(out, 24u, 24u, scaled_to_raw(freq, MGW_FREQ_HZ_SCALE));
    put_le(out, 48u, 16u, scaled_to_raw(cycles, MGW_CYCLES_SCALE));
    p11_seal(out, MGW_DATA_ID(MGW_ID_TUNE_REQUEST));
    return MGW_FRAME_OK;
}

int mgw_unpack_tune_request(const uint8_t in[8], uint8_t dlc, mgw_tune_request *msg,
                            uint8_t *counter)
{
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DATA_ID(MGW_ID_TUNE_REQUEST));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    msg->mode = (uint8_t)get_le(in, 12u, 4u);
    msg->request_id = (uint8_t)get_le(in, 16u, 8u);
    msg->freq_hz = raw_to_scaled(get_le(in, 24u, 24u), MGW_FREQ_HZ_SCALE);
    msg->cycles = raw_to_scaled(get_le(in, 48u, 16u), MGW_CYCLES_SCALE);
    return p11_counter(in, counter);
}

/* --- TuneAck -------------------------------------------------------------------------------- */

int mgw_pack_tune_ack(const mgw_tune_ack *msg, uint8_t counter, uint8_t out[8])
{
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    /* Encoder.tune_ack takes an AckStatus: only the named values 0..2. */
    if (counter > P11_COUNTER_MAX || msg->mode >= MGW_NUM_MODES ||
        msg->ack_status > MGW_ACK_REJECTED_BUSY) {
        return MGW_FRAME_BAD_VALUE;
    }
    p11_begin(out, counter);
    put_le(out, 12u, 4u, msg->mode);
    put_le(out, 16u, 8u, msg->request_id);
    put_le(out, 24u, 32u, msg->effective_index);
    put_le(out, 56u, 4u, msg->ack_status);
    p11_seal(out, MGW_DATA_ID(MGW_ID_TUNE_ACK));
    return MGW_FRAME_OK;
}

int mgw_unpack_tune_ack(const uint8_t in[8], uint8_t dlc, mgw_tune_ack *msg, uint8_t *counter)
{
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DATA_ID(MGW_ID_TUNE_ACK));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    msg->mode = (uint8_t)get_le(in, 12u, 4u);
    msg->request_id = (uint8_t)get_le(in, 16u, 8u);
    msg->effective_index = get_le(in, 24u, 32u);
    msg->ack_status = (uint8_t)get_le(in, 56u, 4u); /* 3..15: in the DBC range, no name */
    return p11_counter(in, counter);
}

/* --- RawSample ------------------------------------------------------------------------------ */

int mgw_pack_raw_sample(const mgw_raw_sample *msg, uint8_t counter, uint8_t out[8])
{
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if (counter > P11_COUNTER_MAX || !isfinite(msg->value)) {
        return MGW_FRAME_BAD_VALUE;
    }
    p11_begin(out, counter);
    put_le(out, 12u, 20u, msg->sample_index & 0xFFFFFu);
    put_le(out, 32u, 32u, f32_bits(msg->value));
    p11_seal(out, MGW_DATA_ID(MGW_ID_RAW_SAMPLE));
    return MGW_FRAME_OK;
}

int mgw_unpack_raw_sample(const uint8_t in[8], uint8_t dlc, mgw_raw_sample *msg,
                          uint8_t *counter)
{
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DATA_ID(MGW_ID_RAW_SAMPLE));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    msg->sample_index = get_le(in, 12u, 20u);
    msg->value = f32_from_bits(get_le(in, 32u, 32u));
    status = p11_counter(in, counter);
    return isfinite(msg->value) ? status : MGW_FRAME_BAD_VALUE;
}

/* --- FilteredSample_Mxx --------------------------------------------------------------------- */

int mgw_pack_filtered_sample(const mgw_filtered_sample *msg, uint8_t counter, uint8_t out[8])
{
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if (counter > P11_COUNTER_MAX || msg->mode >= MGW_NUM_MODES || !isfinite(msg->value)) {
        return MGW_FRAME_BAD_VALUE;
    }
    p11_begin(out, counter);
    put_le(out, 12u, 3u, msg->tune_id & 7u);
    put_le(out, 15u, 1u, msg->pending != 0u);
    put_le(out, 16u, 16u, msg->sample_index);
    put_le(out, 32u, 32u, f32_bits(msg->value));
    p11_seal(out, MGW_DATA_ID(MGW_ID_FILTERED_SAMPLE(msg->mode)));
    return MGW_FRAME_OK;
}

int mgw_unpack_filtered_sample(const uint8_t in[8], uint8_t dlc, uint8_t mode,
                               mgw_filtered_sample *msg, uint8_t *counter)
{
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if (mode >= MGW_NUM_MODES) {
        return MGW_FRAME_BAD_VALUE;
    }
    status = p11_open(in, dlc, MGW_DATA_ID(MGW_ID_FILTERED_SAMPLE(mode)));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    msg->mode = mode;
    msg->tune_id = (uint8_t)get_le(in, 12u, 3u);
    msg->pending = (uint8_t)get_le(in, 15u, 1u);
    msg->sample_index = (uint16_t)get_le(in, 16u, 16u);
    msg->value = f32_from_bits(get_le(in, 32u, 32u));
    status = p11_counter(in, counter);
    return isfinite(msg->value) ? status : MGW_FRAME_BAD_VALUE;
}

/* --- ModalResultA / B ----------------------------------------------------------------------- */

int mgw_pack_modal_result_a(const mgw_modal_result_a *msg, uint8_t counter, uint8_t out[8])
{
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
    p11_begin(out, counter);
    put_le(out, 12u, 4u, msg->mode);
    put_le(out, 16u, 8u, msg->index_tag);
    put_le(out, 24u, 24u, scaled_to_raw(freq, MGW_FREQ_HZ_SCALE));
    put_le(out, 48u, 16u, scaled_to_raw(sigma, MGW_FREQ_SIGMA_SCALE));
    p11_seal(out, MGW_DATA_ID(MGW_ID_MODAL_RESULT_A));
    return clamped ? MGW_FRAME_CLAMPED : MGW_FRAME_OK;
}

int mgw_unpack_modal_result_a(const uint8_t in[8], uint8_t dlc, mgw_modal_result_a *msg,
                              uint8_t *counter)
{
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DATA_ID(MGW_ID_MODAL_RESULT_A));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    msg->mode = (uint8_t)get_le(in, 12u, 4u);
    msg->index_tag = (uint8_t)get_le(in, 16u, 8u);
    msg->freq_hz = raw_to_scaled(get_le(in, 24u, 24u), MGW_FREQ_HZ_SCALE);
    msg->freq_sigma = raw_to_scaled(get_le(in, 48u, 16u), MGW_FREQ_SIGMA_SCALE);
    return p11_counter(in, counter);
}

int mgw_pack_modal_result_b(const mgw_modal_result_b *msg, uint8_t counter, uint8_t out[8])
{
    double damping, sigma;
    int clamped = 0;
    unsigned status;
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
    status = msg->status | (clamped ? MGW_RESULT_DAMPING_CLAMPED : 0u);
    p11_begin(out, counter);
    put_le(out, 12u, 4u, msg->mode);
    put_le(out, 16u, 8u, msg->index_tag);
    put_le(out, 24u, 16u, scaled_to_raw(damping, MGW_DAMPING_SCALE));
    put_le(out, 40u, 16u, scaled_to_raw(sigma, MGW_DAMPING_SIGMA_SCALE));
    put_le(out, 56u, 8u, status);
    p11_seal(out, MGW_DATA_ID(MGW_ID_MODAL_RESULT_B));
    return clamped ? MGW_FRAME_CLAMPED : MGW_FRAME_OK;
}

int mgw_unpack_modal_result_b(const uint8_t in[8], uint8_t dlc, mgw_modal_result_b *msg,
                              uint8_t *counter)
{
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p11_open(in, dlc, MGW_DATA_ID(MGW_ID_MODAL_RESULT_B));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    msg->mode = (uint8_t)get_le(in, 12u, 4u);
    msg->index_tag = (uint8_t)get_le(in, 16u, 8u);
    msg->damping = raw_to_scaled(get_le(in, 24u, 16u), MGW_DAMPING_SCALE);
    msg->damping_sigma = raw_to_scaled(get_le(in, 40u, 16u), MGW_DAMPING_SIGMA_SCALE);
    msg->status = (uint8_t)get_le(in, 56u, 8u);
    return p11_counter(in, counter);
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

/* --- Heartbeat ------------------------------------------------------------------------------ */

int mgw_pack_heartbeat(const mgw_heartbeat *msg, uint8_t counter, uint8_t out[8])
{
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if (counter > P11_COUNTER_MAX || msg->node < MGW_NODE_DAQ || msg->node > MGW_NODE_GATEWAY) {
        return MGW_FRAME_BAD_VALUE;
    }
    p11_begin(out, counter);
    put_le(out, 12u, 1u, msg->end_of_stream != 0u);
    put_le(out, 16u, 32u, msg->frames_sent);
    put_le(out, 48u, 16u, msg->e2e_errors > 0xFFFFu ? 0xFFFFu : msg->e2e_errors);
    p11_seal(out, MGW_DATA_ID(MGW_ID_HEARTBEAT(msg->node)));
    return MGW_FRAME_OK;
}

int mgw_unpack_heartbeat(const uint8_t in[8], uint8_t dlc, uint8_t node, mgw_heartbeat *msg,
                         uint8_t *counter)
{
    int status;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if (node < MGW_NODE_DAQ || node > MGW_NODE_GATEWAY) {
        return MGW_FRAME_BAD_VALUE;
    }
    status = p11_open(in, dlc, MGW_DATA_ID(MGW_ID_HEARTBEAT(node)));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    msg->node = node;
    msg->end_of_stream = (uint8_t)get_le(in, 12u, 1u);
    msg->frames_sent = get_le(in, 16u, 32u);
    msg->e2e_errors = get_le(in, 48u, 16u);
    return p11_counter(in, counter);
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

int mgw_pack_raw_sample_fd(const mgw_raw_sample_fd *msg, uint8_t counter, uint8_t out[64])
{
    unsigned k;
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if (msg->count < 1u || msg->count > MGW_RAW_SAMPLE_FD_SLOTS ||
        !samples_finite(msg->samples, msg->count)) {
        return MGW_FRAME_BAD_VALUE;
    }
    p05_begin(out, counter);
    put_le(out, 24u, 4u, msg->count);
    put_le(out, 32u, 32u, msg->first_index);
    for (k = 0u; k < msg->count; k++) { /* the padding slots stay 0 (0.0f) */
        put_le(out, 64u + 32u * k, 32u, f32_bits(msg->samples[k]));
    }
    p05_seal(out, MGW_DATA_ID(MGW_ID_RAW_SAMPLE_FD));
    return MGW_FRAME_OK;
}

int mgw_unpack_raw_sample_fd(const uint8_t in[64], uint8_t len, mgw_raw_sample_fd *msg,
                             uint8_t *counter)
{
    int status;
    unsigned k;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p05_open(in, len, MGW_DATA_ID(MGW_ID_RAW_SAMPLE_FD));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    msg->count = (uint8_t)get_le(in, 24u, 4u);
    msg->first_index = get_le(in, 32u, 32u);
    for (k = 0u; k < MGW_RAW_SAMPLE_FD_SLOTS; k++) {
        msg->samples[k] = f32_from_bits(get_le(in, 64u + 32u * k, 32u));
    }
    if (counter != NULL) {
        *counter = in[2];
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
    unsigned k;
    if (msg == NULL || out == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if (msg->mode >= MGW_NUM_MODES || msg->count < 1u ||
        msg->count > MGW_FILTERED_SAMPLE_FD_SLOTS || msg->index_step < 1u ||
        !samples_finite(msg->samples, msg->count)) {
        return MGW_FRAME_BAD_VALUE;
    }
    p05_begin(out, counter);
    put_le(out, 24u, 4u, msg->mode);
    put_le(out, 28u, 4u, msg->count);
    put_le(out, 32u, 3u, msg->tune_id & 7u);
    put_le(out, 35u, 1u, msg->pending != 0u);
    put_le(out, 40u, 8u, msg->index_step);
    put_le(out, 64u, 32u, msg->first_index);
    for (k = 0u; k < msg->count; k++) {
        put_le(out, 96u + 32u * k, 32u, f32_bits(msg->samples[k]));
    }
    p05_seal(out, MGW_DATA_ID(MGW_ID_FILTERED_SAMPLE_FD));
    return MGW_FRAME_OK;
}

int mgw_unpack_filtered_sample_fd(const uint8_t in[64], uint8_t len, mgw_filtered_sample_fd *msg,
                                  uint8_t *counter)
{
    int status;
    unsigned k;
    if (in == NULL || msg == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    status = p05_open(in, len, MGW_DATA_ID(MGW_ID_FILTERED_SAMPLE_FD));
    if (status != MGW_FRAME_OK) {
        return status;
    }
    msg->mode = (uint8_t)get_le(in, 24u, 4u);
    msg->count = (uint8_t)get_le(in, 28u, 4u);
    msg->tune_id = (uint8_t)get_le(in, 32u, 3u);
    msg->pending = (uint8_t)get_le(in, 35u, 1u);
    msg->index_step = (uint8_t)get_le(in, 40u, 8u);
    msg->first_index = get_le(in, 64u, 32u);
    for (k = 0u; k < MGW_FILTERED_SAMPLE_FD_SLOTS; k++) {
        msg->samples[k] = f32_from_bits(get_le(in, 96u + 32u * k, 32u));
    }
    if (counter != NULL) {
        *counter = in[2];
    }
    /* The Decoder looks at the samples before Count only. */
    if (msg->count < 1u || msg->count > MGW_FILTERED_SAMPLE_FD_SLOTS || msg->index_step < 1u ||
        !samples_finite(msg->samples, msg->count)) {
        return MGW_FRAME_BAD_VALUE;
    }
    return MGW_FRAME_OK;
}

/* --- E2E receive check ---------------------------------------------------------------------- */

static unsigned counter_modulus(uint8_t profile)
{
    return (profile == MGW_E2E_P05) ? MGW_P05_COUNTER_MODULUS : MGW_P11_COUNTER_MODULUS;
}

int mgw_e2e_init(mgw_e2e_checker *chk, uint16_t data_id, uint8_t profile,
                 uint8_t max_delta_counter, uint32_t timeout)
{
    if (chk == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if ((profile != MGW_E2E_P11 && profile != MGW_E2E_P05) || max_delta_counter < 1u ||
        max_delta_counter >= counter_modulus(profile)) {
        return MGW_FRAME_BAD_VALUE;
    }
    memset(chk, 0, sizeof *chk);
    chk->data_id = data_id;
    chk->profile = profile;
    chk->max_delta = max_delta_counter;
    chk->timeout = timeout;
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

/* E2EChecker._classify, the reference update and the deadline of check(). */
int mgw_e2e_check_counter(mgw_e2e_checker *chk, uint8_t counter, uint32_t now, uint8_t *lost)
{
    unsigned modulus, delta;
    int result;
    uint8_t n_lost = 0u;
    if (chk == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    modulus = counter_modulus(chk->profile);
    if (counter >= modulus) {
        result = MGW_E2E_WRONG_SEQUENCE; /* a value the profile never sends */
    } else if (!chk->synced) {
        result = MGW_E2E_OK;
    } else {
        delta = (counter + modulus - chk->last_counter) % modulus;
        if (delta == 0u) {
            result = MGW_E2E_REPEATED;
        } else if (delta == 1u) {
            result = MGW_E2E_OK;
        } else if (delta <= chk->max_delta) {
            result = MGW_E2E_OK_SOME_LOST;
            n_lost = (uint8_t)(delta - 1u);
        } else {
            result = MGW_E2E_WRONG_SEQUENCE;
        }
    }
    if (counter < modulus) {
        chk->last_counter = counter;
        chk->synced = 1u;
    }
    if (result != MGW_E2E_REPEATED && chk->timeout != 0u) {
        chk->deadline = now + chk->timeout;
        chk->armed = 1u;
    }
    switch (result) {
    case MGW_E2E_OK:
        chk->counters.ok++;
        break;
    case MGW_E2E_REPEATED:
        chk->counters.repeated++;
        break;
    case MGW_E2E_OK_SOME_LOST:
        chk->counters.ok_some_lost++;
        break;
    default:
        chk->counters.wrong_sequence++;
        break;
    }
    chk->counters.lost += n_lost;
    if (lost != NULL) {
        *lost = n_lost;
    }
    return result;
}

int mgw_e2e_record_wrong_crc(mgw_e2e_checker *chk)
{
    if (chk == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    chk->counters.wrong_crc++;
    return MGW_E2E_WRONG_CRC;
}

int mgw_e2e_check(mgw_e2e_checker *chk, const uint8_t *data, size_t len, uint32_t now,
                  uint8_t *lost)
{
    int crc_ok;
    if (chk == NULL || data == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if (lost != NULL) {
        *lost = 0u;
    }
    /* E2EProfile.crc_ok: the frame must reach past the counter byte (and cantools' Profile 5
       CRC needs 4 bytes). */
    if (chk->profile == MGW_E2E_P05) {
        crc_ok = len >= P05_CRC_MIN_LEN;
        if (crc_ok) {
            uint16_t crc = mgw_e2e_p05_crc(data, len, chk->data_id);
            crc_ok = data[0] == (uint8_t)(crc & 0xFFu) && data[1] == (uint8_t)(crc >> 8);
        }
    } else {
        crc_ok = len >= 2u && data[0] == mgw_e2e_p11_crc(data, len, chk->data_id);
    }
    if (!crc_ok) {
        return mgw_e2e_record_wrong_crc(chk);
    }
    return mgw_e2e_check_counter(chk,
                                 chk->profile == MGW_E2E_P05 ? data[2] : (uint8_t)(data[1] & 0x0Fu),
                                 now, lost);
}

int mgw_e2e_poll(mgw_e2e_checker *chk, uint32_t now)
{
    if (chk == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    /* now < deadline, modulo 2^32 */
    if (!chk->armed || (uint32_t)(now - chk->deadline) >= 0x80000000u) {
        return MGW_E2E_NONE;
    }
    chk->deadline = now + chk->timeout;
    chk->counters.no_new_data++;
    return MGW_E2E_NO_NEW_DATA;
}

uint32_t mgw_e2e_errors(const mgw_e2e_counters *counters)
{
    uint32_t parts[4];
    uint32_t sum = 0u;
    unsigned k;
    if (counters == NULL) {
        return 0u;
    }
    parts[0] = counters->repeated;
    parts[1] = counters->wrong_sequence;
    parts[2] = counters->wrong_crc;
    parts[3] = counters->no_new_data;
    for (k = 0u; k < 4u; k++) {
        sum = (parts[k] > 0xFFFFFFFFu - sum) ? 0xFFFFFFFFu : sum + parts[k];
    }
    return sum;
}
