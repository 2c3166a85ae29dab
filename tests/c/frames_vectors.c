/**
 * @file frames_vectors.c
 * @brief See frames_vectors.h. C99, freestanding (no stdio), so that the same file runs on the
 * host and on the Cortex-M4 image.
 */
#include "frames_vectors.h"

#include <string.h>

#include "mgw_frames.h"

typedef struct {
    uint32_t rng;    /* xorshift32 state, never 0 */
    uint32_t digest; /* FNV-1a */
} vec_state;

static uint32_t next(vec_state *v)
{
    uint32_t x = v->rng;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    v->rng = x;
    return x;
}

static uint32_t below(vec_state *v, uint32_t n)
{
    return next(v) % n;
}

static void dig_bytes(vec_state *v, const void *p, size_t n)
{
    const uint8_t *b = (const uint8_t *)p;
    size_t k;
    for (k = 0u; k < n; k++) {
        v->digest = (v->digest ^ b[k]) * 16777619u;
    }
}

static void dig_u32(vec_state *v, uint32_t x)
{
    uint8_t b[4];
    b[0] = (uint8_t)(x & 0xFFu);
    b[1] = (uint8_t)((x >> 8) & 0xFFu);
    b[2] = (uint8_t)((x >> 16) & 0xFFu);
    b[3] = (uint8_t)(x >> 24);
    dig_bytes(v, b, sizeof b);
}

static void dig_int(vec_state *v, int x)
{
    dig_u32(v, (uint32_t)(x + 1000));
}

static void dig_float(vec_state *v, float f)
{
    uint32_t bits;
    memcpy(&bits, &f, sizeof bits);
    dig_u32(v, bits);
}

/* mgw_real as its bit pattern, byte order independent (float: 32 bits, double: 64). */
static void dig_real(vec_state *v, mgw_real r)
{
#ifdef MGW_USE_FLOAT
    dig_float(v, r);
#else
    uint64_t bits;
    memcpy(&bits, &r, sizeof bits);
    dig_u32(v, (uint32_t)(bits & 0xFFFFFFFFu));
    dig_u32(v, (uint32_t)(bits >> 32));
#endif
}

static float any_float(vec_state *v)
{
    static const uint32_t special[] = {0x7FC00000u, 0x7F800000u, 0xFF800000u, 0x00000001u,
                                       0x80000000u, 0x7F7FFFFFu, 0xFF7FFFFFu, 0x00800000u};
    uint32_t bits = (below(v, 4u) == 0u) ? special[below(v, 8u)] : next(v);
    float f;
    memcpy(&f, &bits, sizeof f);
    return f;
}

/* Scaled-signal inputs: exact steps, half steps (ties), around the limits, negative,
   +-inf, NaN. */
static mgw_real scaled_input(vec_state *v, double scale, double max)
{
    uint32_t steps = (uint32_t)(max / scale + 0.5);
    switch (below(v, 8u)) {
    case 0u:
        return (mgw_real)((double)below(v, steps + 1u) * scale);
    case 1u:
    case 2u:
        return (mgw_real)(((double)below(v, steps) + 0.5) * scale);
    case 3u:
        return (mgw_real)(max + scale * (double)((int)below(v, 5u) - 2) * 0.6e-6);
    case 4u:
        return (mgw_real)(-scale * (double)below(v, 3u) * 0.6e-6);
    case 5u:
        return (mgw_real)any_float(v);
    default:
        return (mgw_real)((double)next(v) / 4294967296.0 * max * 1.1);
    }
}

static uint8_t mode_input(vec_state *v)
{
    return (uint8_t)(below(v, 20u) == 0u ? below(v, 256u) : below(v, 16u));
}

/* A random frame, with a valid CRC most of the time and now and then counter 15. */
static void random_frame(vec_state *v, uint8_t *frame, size_t len, uint16_t data_id)
{
    size_t k;
    for (k = 0u; k < len; k++) {
        frame[k] = (uint8_t)next(v);
    }
    if (below(v, 10u) == 0u) {
        return;
    }
    if (len == MGW_CLASSIC_LEN) {
        frame[0] = mgw_e2e_p11_crc(frame, len, data_id);
    } else {
        uint16_t crc = mgw_e2e_p05_crc(frame, len, data_id);
        frame[0] = (uint8_t)(crc & 0xFFu);
        frame[1] = (uint8_t)(crc >> 8);
    }
}

static void vec_tune_request(vec_state *v)
{
    mgw_tune_request m, u;
    uint8_t frame[8] = {0}, counter = 0u;
    m.mode = mode_input(v);
    m.request_id = (uint8_t)next(v);
    m.freq_hz = scaled_input(v, MGW_FREQ_HZ_SCALE, MGW_FREQ_HZ_MAX);
    m.cycles = scaled_input(v, MGW_CYCLES_SCALE, MGW_CYCLES_MAX);
    dig_real(v, m.freq_hz);
    dig_real(v, m.cycles);
    dig_int(v, mgw_pack_tune_request(&m, (uint8_t)below(v, 16u), frame));
    dig_bytes(v, frame, sizeof frame);
    random_frame(v, frame, sizeof frame, MGW_DATA_ID(MGW_ID_TUNE_REQUEST));
    memset(&u, 0, sizeof u);
    dig_int(v, mgw_unpack_tune_request(frame, 8u, &u, &counter));
    dig_u32(v, (uint32_t)u.mode << 16 | (uint32_t)u.request_id << 8 | counter);
    dig_real(v, u.freq_hz);
    dig_real(v, u.cycles);
}

static void vec_tune_ack(vec_state *v)
{
    mgw_tune_ack m, u;
    uint8_t frame[8] = {0}, counter = 0u;
    m.mode = mode_input(v);
    m.request_id = (uint8_t)next(v);
    m.effective_index = next(v);
    m.ack_status = (uint8_t)below(v, 5u);
    dig_int(v, mgw_pack_tune_ack(&m, (uint8_t)below(v, 16u), frame));
    dig_bytes(v, frame, sizeof frame);
    random_frame(v, frame, sizeof frame, MGW_DATA_ID(MGW_ID_TUNE_ACK));
    memset(&u, 0, sizeof u);
    dig_int(v, mgw_unpack_tune_ack(frame, 8u, &u, &counter));
    dig_u32(v, u.effective_index);
    dig_u32(v, (uint32_t)u.mode << 24 | (uint32_t)u.request_id << 16 | (uint32_t)u.ack_status << 8 |
                   counter);
}

static void vec_raw_sample(vec_state *v)
{
    mgw_raw_sample m, u;
    uint8_t frame[8] = {0}, counter = 0u;
    m.sample_index = next(v);
    m.value = any_float(v);
    dig_int(v, mgw_pack_raw_sample(&m, (uint8_t)below(v, 16u), frame));
    dig_bytes(v, frame, sizeof frame);
    random_frame(v, frame, sizeof frame, MGW_DATA_ID(MGW_ID_RAW_SAMPLE));
    memset(&u, 0, sizeof u);
    dig_int(v, mgw_unpack_raw_sample(frame, 8u, &u, &counter));
    dig_u32(v, u.sample_index);
    dig_float(v, u.value);
    dig_u32(v, counter);
}

static void vec_filtered_sample(vec_state *v)
{
    mgw_filtered_sample m, u;
    uint8_t frame[8] = {0}, counter = 0u, mode;
    m.mode = mode_input(v);
    m.tune_id = (uint8_t)next(v);
    m.pending = (uint8_t)below(v, 3u);
    m.sample_index = (uint16_t)next(v);
    m.value = any_float(v);
    dig_int(v, mgw_pack_filtered_sample(&m, (uint8_t)below(v, 16u), frame));
    dig_bytes(v, frame, sizeof frame);
    mode = (uint8_t)below(v, 16u);
    random_frame(v, frame, sizeof frame, MGW_DATA_ID(MGW_ID_FILTERED_SAMPLE(mode)));
    memset(&u, 0, sizeof u);
    dig_int(v, mgw_unpack_filtered_sample(frame, 8u, mode, &u, &counter));
    dig_u32(v, (uint32_t)u.mode << 24 | (uint32_t)u.tune_id << 16 | (uint32_t)u.pending << 8 |
                   counter);
    dig_u32(v, u.sample_index);
    dig_float(v, u.value);
}

/* separate: the per-message functions, with the FREQ_CLAMPED hand-over of the caller. */
static void vec_modal_result(vec_state *v, int separate)
{
    mgw_modal_result m;
    mgw_modal_result_a ua;
    mgw_modal_result_b ub;
    uint8_t a[8] = {0}, b[8] = {0}, ca = 0u, cb = 0u;
    m.mode = mode_input(v);
    m.index_tag = (uint8_t)next(v);
    m.status = (uint8_t)next(v);
    m.freq_hz = scaled_input(v, MGW_FREQ_HZ_SCALE, MGW_FREQ_HZ_MAX);
    m.freq_sigma = scaled_input(v, MGW_FREQ_SIGMA_SCALE, MGW_FREQ_SIGMA_MAX);
    m.damping = scaled_input(v, MGW_DAMPING_SCALE, MGW_DAMPING_MAX);
    m.damping_sigma = scaled_input(v, MGW_DAMPING_SIGMA_SCALE, MGW_DAMPING_SIGMA_MAX);
    if (separate) {
        int sa, sb;
        ua.mode = m.mode;
        ua.index_tag = m.index_tag;
        ua.freq_hz = m.freq_hz;
        ua.freq_sigma = m.freq_sigma;
        ub.mode = m.mode;
        ub.index_tag = m.index_tag;
        ub.damping = m.damping;
        ub.damping_sigma = m.damping_sigma;
        sa = mgw_pack_modal_result_a(&ua, (uint8_t)below(v, 15u), a);
        ub.status = (uint8_t)(m.status | (sa == MGW_FRAME_CLAMPED ? MGW_RESULT_FREQ_CLAMPED : 0u));
        sb = mgw_pack_modal_result_b(&ub, (uint8_t)below(v, 15u), b);
        dig_int(v, sa);
        dig_int(v, sb);
    } else {
        uint8_t counter_a = (uint8_t)below(v, 15u); /* one draw per statement: the order of */
        uint8_t counter_b = (uint8_t)below(v, 15u); /* argument evaluation is unspecified */
        dig_int(v, mgw_pack_modal_result(&m, counter_a, counter_b, a, b));
    }
    dig_bytes(v, a, sizeof a);
    dig_bytes(v, b, sizeof b);
    memset(&ua, 0, sizeof ua);
    memset(&ub, 0, sizeof ub);
    dig_int(v, mgw_unpack_modal_result_a(a, 8u, &ua, &ca));
    dig_int(v, mgw_unpack_modal_result_b(b, 8u, &ub, &cb));
    random_frame(v, a, sizeof a, MGW_DATA_ID(MGW_ID_MODAL_RESULT_A));
    random_frame(v, b, sizeof b, MGW_DATA_ID(MGW_ID_MODAL_RESULT_B));
    dig_int(v, mgw_unpack_modal_result_a(a, 8u, &ua, &ca));
    dig_int(v, mgw_unpack_modal_result_b(b, 8u, &ub, &cb));
    dig_u32(v, (uint32_t)ua.mode << 24 | (uint32_t)ua.index_tag << 16 | (uint32_t)ca << 8 | cb);
    dig_u32(v, (uint32_t)ub.mode << 24 | (uint32_t)ub.index_tag << 16 | (uint32_t)ub.status << 8);
    dig_real(v, ua.freq_hz);
    dig_real(v, ua.freq_sigma);
    dig_real(v, ub.damping);
    dig_real(v, ub.damping_sigma);
}

static void vec_heartbeat(vec_state *v)
{
    mgw_heartbeat m, u;
    uint8_t frame[8] = {0}, counter = 0u, node;
    m.node = (uint8_t)below(v, 5u);
    m.end_of_stream = (uint8_t)below(v, 3u);
    m.frames_sent = next(v);
    m.e2e_errors = below(v, 2u) ? next(v) : below(v, 70000u);
    dig_int(v, mgw_pack_heartbeat(&m, (uint8_t)below(v, 16u), frame));
    dig_bytes(v, frame, sizeof frame);
    node = (uint8_t)(1u + below(v, 3u));
    random_frame(v, frame, sizeof frame, MGW_DATA_ID(MGW_ID_HEARTBEAT(node)));
    memset(&u, 0, sizeof u);
    dig_int(v, mgw_unpack_heartbeat(frame, 8u, node, &u, &counter));
    dig_u32(v, u.frames_sent);
    dig_u32(v, u.e2e_errors);
    dig_u32(v, (uint32_t)u.node << 16 | (uint32_t)u.end_of_stream << 8 | counter);
}

static void vec_raw_sample_fd(vec_state *v)
{
    mgw_raw_sample_fd m, u;
    uint8_t frame[64] = {0}, counter = 0u;
    unsigned k;
    m.first_index = next(v);
    m.count = (uint8_t)below(v, 16u);
    for (k = 0u; k < MGW_RAW_SAMPLE_FD_SLOTS; k++) {
        m.samples[k] = below(v, 8u) ? (float)(int32_t)(next(v) >> 8) * 1e-3f : any_float(v);
    }
    dig_int(v, mgw_pack_raw_sample_fd(&m, (uint8_t)next(v), frame));
    dig_bytes(v, frame, sizeof frame);
    random_frame(v, frame, sizeof frame, MGW_DATA_ID(MGW_ID_RAW_SAMPLE_FD));
    memset(&u, 0, sizeof u);
    dig_int(v, mgw_unpack_raw_sample_fd(frame, 64u, &u, &counter));
    dig_u32(v, u.first_index);
    dig_u32(v, (uint32_t)u.count << 8 | counter);
    for (k = 0u; k < MGW_RAW_SAMPLE_FD_SLOTS; k++) {
        dig_float(v, u.samples[k]);
    }
}

static void vec_filtered_sample_fd(vec_state *v)
{
    mgw_filtered_sample_fd m, u;
    uint8_t frame[64] = {0}, counter = 0u;
    unsigned k;
    m.first_index = next(v);
    m.mode = mode_input(v);
    m.count = (uint8_t)below(v, 16u);
    m.tune_id = (uint8_t)next(v);
    m.pending = (uint8_t)below(v, 3u);
    m.index_step = (uint8_t)next(v);
    for (k = 0u; k < MGW_FILTERED_SAMPLE_FD_SLOTS; k++) {
        m.samples[k] = below(v, 8u) ? (float)(int32_t)(next(v) >> 8) * 1e-3f : any_float(v);
    }
    dig_int(v, mgw_pack_filtered_sample_fd(&m, (uint8_t)next(v), frame));
    dig_bytes(v, frame, sizeof frame);
    random_frame(v, frame, sizeof frame, MGW_DATA_ID(MGW_ID_FILTERED_SAMPLE_FD));
    memset(&u, 0, sizeof u);
    dig_int(v, mgw_unpack_filtered_sample_fd(frame, 64u, &u, &counter));
    dig_u32(v, u.first_index);
    dig_u32(v, (uint32_t)u.mode << 24 | (uint32_t)u.count << 16 | (uint32_t)u.tune_id << 8 |
                   u.pending);
    dig_u32(v, (uint32_t)u.index_step << 8 | counter);
    for (k = 0u; k < MGW_FILTERED_SAMPLE_FD_SLOTS; k++) {
        dig_float(v, u.samples[k]);
    }
}

static void dig_counters(vec_state *v, const mgw_e2e_counters *c)
{
    dig_u32(v, c->ok);
    dig_u32(v, c->repeated);
    dig_u32(v, c->ok_some_lost);
    dig_u32(v, c->wrong_sequence);
    dig_u32(v, c->wrong_crc);
    dig_u32(v, c->no_new_data);
    dig_u32(v, c->lost);
}

/* A stream of frames with in-sequence, repeated, jumping and corrupted counters, and polls. */
static void vec_e2e(vec_state *v, uint32_t n)
{
    mgw_e2e_checker p11, p05;
    uint8_t frame[64], lost = 0u;
    uint32_t now = 0xFFFFFF00u, k;
    uint8_t c11 = 0u, c05 = 0u;
    (void)mgw_e2e_init(&p11, 0x5203u, MGW_E2E_P11, 3u, 7u);
    (void)mgw_e2e_init(&p05, 0x5210u, MGW_E2E_P05, 3u, 7u);
    for (k = 0u; k < n; k++) {
        uint32_t r = below(v, 10u);
        now += below(v, 6u);
        c11 = (uint8_t)(r < 6u ? (c11 + 1u) % 15u : (r < 7u ? c11 : below(v, 16u)));
        c05 = (uint8_t)(r < 6u ? c05 + 1u : (r < 7u ? c05 : below(v, 256u)));
        random_frame(v, frame, 8u, 0x5203u);
        frame[1] = (uint8_t)((frame[1] & 0xF0u) | c11);
        frame[0] = mgw_e2e_p11_crc(frame, 8u, 0x5203u);
        if (below(v, 20u) == 0u) {
            uint32_t byte = below(v, 8u);
            frame[byte] ^= (uint8_t)(1u << below(v, 8u));
        }
        dig_int(v, mgw_e2e_check(&p11, frame, 8u, now, &lost));
        dig_u32(v, lost);
        random_frame(v, frame, 64u, 0x5210u);
        frame[2] = c05;
        {
            uint16_t crc = mgw_e2e_p05_crc(frame, 64u, 0x5210u);
            frame[0] = (uint8_t)(crc & 0xFFu);
            frame[1] = (uint8_t)(crc >> 8);
        }
        dig_int(v, mgw_e2e_check(&p05, frame, 64u, now, &lost));
        dig_u32(v, lost);
        dig_int(v, mgw_e2e_poll(&p11, now + below(v, 10u)));
        dig_int(v, mgw_e2e_poll(&p05, now + below(v, 10u)));
    }
    dig_counters(v, &p11.counters);
    dig_counters(v, &p05.counters);
    dig_u32(v, mgw_e2e_errors(&p11.counters));
}

static void vec_crc(vec_state *v)
{
    uint8_t buf[64];
    size_t k, len = below(v, 65u);
    uint16_t id = (uint16_t)next(v);
    for (k = 0u; k < len; k++) {
        buf[k] = (uint8_t)next(v);
    }
    dig_u32(v, mgw_crc8_sae_j1850(buf, len));
    dig_u32(v, mgw_e2e_p11_crc(buf, len, id));
    dig_u32(v, mgw_e2e_p05_crc(buf, len, id));
}

uint32_t frames_vector_digest(int kind, uint32_t n, uint32_t seed)
{
    vec_state v;
    uint32_t k;
    v.rng = seed != 0u ? seed : 0x9E3779B9u;
    v.digest = 2166136261u;
    if (kind == 10) {
        vec_e2e(&v, n);
        return v.digest;
    }
    for (k = 0u; k < n; k++) {
        switch (kind) {
        case MGW_MSG_TUNE_REQUEST:
            vec_tune_request(&v);
            break;
        case MGW_MSG_TUNE_ACK:
            vec_tune_ack(&v);
            break;
        case MGW_MSG_RAW_SAMPLE:
            vec_raw_sample(&v);
            break;
        case MGW_MSG_RAW_SAMPLE_FD:
            vec_raw_sample_fd(&v);
            break;
        case MGW_MSG_FILTERED_SAMPLE:
            vec_filtered_sample(&v);
            break;
        case MGW_MSG_FILTERED_SAMPLE_FD:
            vec_filtered_sample_fd(&v);
            break;
        case MGW_MSG_MODAL_RESULT_A: /* both frames through mgw_pack_modal_result */
            vec_modal_result(&v, 0);
            break;
        case MGW_MSG_MODAL_RESULT_B: /* both frames through the per-message functions */
            vec_modal_result(&v, 1);
            break;
        case MGW_MSG_HEARTBEAT:
            vec_heartbeat(&v);
            break;
        case 11:
            vec_crc(&v);
            break;
        default:
            return 0u;
        }
    }
    return v.digest;
}
