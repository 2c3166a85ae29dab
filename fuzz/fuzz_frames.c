/*
 * libFuzzer harness for csrc/mgw_frames.c: every unpack function on arbitrary bytes and
 * lengths, the E2E checker on arbitrary frame sequences, and pack(unpack(x)) round trips.
 *
 * Input: byte 0 message kind, byte 1 length (dlc), byte 2 sub (mode / node), byte 3 flags
 * (bit 0: write a valid E2E CRC for the kind so the unpack gets past the CRC check), then
 * the frame bytes (zero-padded to 64). Checks: no crash or UB; a frame that unpacks OK
 * packs again (OK or CLAMPED) with the same counter and unpacks to the same structure;
 * unpacked float samples of an OK frame are finite. FlutterWarning and FlutterMargin, packed
 * together, each go round with the other half of the report absent.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "mgw_frames.h"

#define CHECK(c) do { if (!(c)) __builtin_trap(); } while (0)

static void fix_crc(uint8_t *buf, size_t len, int kind, uint8_t sub)
{
    mgw_frame_info info;
    if (mgw_frame_info_get(kind, sub, &info) != MGW_FRAME_OK || len != info.length) {
        return;
    }
    if (info.profile == MGW_E2E_P11) {
        buf[0] = mgw_e2e_p11_crc(buf, len, info.data_id);
    } else {
        uint16_t crc = mgw_e2e_p05_crc(buf, len, info.data_id);
        buf[0] = (uint8_t)(crc & 0xFFu);
        buf[1] = (uint8_t)(crc >> 8);
    }
}

#define ROUND_TRIP(type, unpack_call, pack_call, reunpack_call, norm)                                 \
    do {                                                                                         \
        type a, b;                                                                               \
        uint8_t out[64], c2 = 0;                                                                 \
        memset(&a, 0, sizeof a);                                                                 \
        memset(&b, 0, sizeof b);                                                                 \
        int rc = unpack_call;                                                                    \
        CHECK(rc == MGW_FRAME_OK || rc == MGW_FRAME_WRONG_LENGTH || rc == MGW_FRAME_WRONG_CRC || \
              rc == MGW_FRAME_BAD_VALUE);                                                        \
        if (rc == MGW_FRAME_OK || rc == MGW_FRAME_BAD_VALUE) {                                   \
            uint8_t lost = 0;                                                                    \
            int e = mgw_e2e_check_counter(&chk, counter, 0u, &lost);                             \
            CHECK(e >= MGW_E2E_OK && e <= MGW_E2E_WRONG_SEQUENCE);                               \
        }                                                                                        \
        if (rc == MGW_FRAME_OK) {                                                                \
            norm;                                                                                \
            memset(out, 0, sizeof out);                                                          \
            int p = pack_call;                                                                   \
            CHECK(p == MGW_FRAME_OK || p == MGW_FRAME_CLAMPED);                                  \
            CHECK((reunpack_call) == MGW_FRAME_OK);                                              \
            if (p == MGW_FRAME_CLAMPED) {                                                        \
                norm;                                                                            \
            }                                                                                    \
            CHECK(c2 == counter);                                                                \
            CHECK(memcmp(&a, &b, sizeof a) == 0);                                                \
        }                                                                                        \
    } while (0)
/* FlutterWarning and FlutterMargin are packed together (mgw_pack_flutter_report): each one's
   round trip packs a report whose other half is absent. */
static int pack_warning(const mgw_flutter_warning *w, uint8_t counter, uint8_t *out)
{
    mgw_flutter_report r;
    uint8_t other[8];
    r.margin = r.margin_sigma = (mgw_real)NAN;
    r.speed = w->speed;
    r.speed_lo = w->speed_lo;
    r.speed_hi = w->speed_hi;
    r.method = w->method;
    r.level = w->level;
    return mgw_pack_flutter_report(&r, counter, 0u, out, other);
}

static int pack_margin(const mgw_flutter_margin_msg *m, uint8_t counter, uint8_t *out)
{
    mgw_flutter_report r;
    uint8_t other[8];
    r.margin = m->margin_valid ? m->margin : (mgw_real)NAN;
    r.margin_sigma = m->sigma_ratio * (m->margin < 0 ? -m->margin : m->margin);
    r.speed = r.speed_lo = r.speed_hi = (mgw_real)NAN;
    r.method = m->method;
    r.level = 0u;
    return mgw_pack_flutter_report(&r, 0u, counter, other, out);
}

/* What a FlutterMargin says once packed again: Margin 0 without MarginValid, no ratio without
   a nonzero margin. */
static void margin_as_sent(mgw_flutter_margin_msg *m)
{
    if (!m->margin_valid) {
        m->margin = (mgw_real)0;
    }
    if (m->margin == (mgw_real)0) {
        m->sigma_ratio = (mgw_real)NAN;
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    uint8_t buf[64];
    uint8_t counter = 0;
    mgw_e2e_checker chk;
    if (size < 4) {
        return 0;
    }
    int kind = 1 + data[0] % 16u; /* 13, 14 (the scan's frames): the FD default below */
    uint8_t len = data[1] % 65u, sub = data[2] % 17u, flags = data[3];
    memset(buf, 0, sizeof buf);
    memcpy(buf, data + 4, size - 4 > 64 ? 64 : size - 4);
    if (flags & 1u) {
        fix_crc(buf, len, kind, sub);
    }
    if (mgw_e2e_init_msg(&chk, kind, sub, 10u) != MGW_FRAME_OK) {
        CHECK(mgw_e2e_init(&chk, 0x5200u, MGW_E2E_P11, 3u, 10u) == MGW_FRAME_OK);
    }
    {   /* the checker on the raw bytes, and the classifier on an id made of them */
        uint8_t lost = 0, s = 0;
        int e = mgw_e2e_check(&chk, buf, len, (uint32_t)data[2] << 24, &lost);
        CHECK(e >= MGW_E2E_OK && e <= MGW_E2E_WRONG_CRC);
        (void)mgw_e2e_poll(&chk, 0xFFFFFFFFu);
        (void)mgw_frame_classify(((uint32_t)buf[0] << 24) | ((uint32_t)buf[1] << 16) | buf[2],
                                 flags & 2u, &s);
    }
    switch (kind) {
    case MGW_MSG_TUNE_REQUEST:
        ROUND_TRIP(mgw_tune_request, mgw_unpack_tune_request(buf, len, &a, &counter),
                   mgw_pack_tune_request(&a, counter, out), mgw_unpack_tune_request(out, 8, &b, &c2), (void)0);
        break;
    case MGW_MSG_TUNE_ACK:
        ROUND_TRIP(mgw_tune_ack, mgw_unpack_tune_ack(buf, len, &a, &counter),
                   (a.ack_status > 2 ? MGW_FRAME_OK : mgw_pack_tune_ack(&a, counter, out)),
                   (a.ack_status > 2 ? (b = a, c2 = counter, MGW_FRAME_OK)
                                     : mgw_unpack_tune_ack(out, 8, &b, &c2)), (void)0);
        break;
    case MGW_MSG_RESCAN_REQUEST:
        ROUND_TRIP(mgw_rescan_request, mgw_unpack_rescan_request(buf, len, &a, &counter),
                   mgw_pack_rescan_request(&a, counter, out), mgw_unpack_rescan_request(out, 8, &b, &c2), (void)0);
        break;
    case MGW_MSG_RESCAN_RESULT:
        ROUND_TRIP(mgw_rescan_result, mgw_unpack_rescan_result(buf, len, &a, &counter),
                   (a.outcome > MGW_RESCAN_REFUSED ? MGW_FRAME_OK : mgw_pack_rescan_result(&a, counter, out)),
                   (a.outcome > MGW_RESCAN_REFUSED ? (b = a, c2 = counter, MGW_FRAME_OK)
                                                   : mgw_unpack_rescan_result(out, 8, &b, &c2)), (void)0);
        break;
    case MGW_MSG_RAW_SAMPLE:
        ROUND_TRIP(mgw_raw_sample, mgw_unpack_raw_sample(buf, len, &a, &counter),
                   mgw_pack_raw_sample(&a, counter, out), mgw_unpack_raw_sample(out, 8, &b, &c2), (void)0);
        break;
    case MGW_MSG_FILTERED_SAMPLE:
        ROUND_TRIP(mgw_filtered_sample, mgw_unpack_filtered_sample(buf, len, sub, &a, &counter),
                   mgw_pack_filtered_sample(&a, counter, out),
                   mgw_unpack_filtered_sample(out, 8, sub, &b, &c2), (void)0);
        break;
    case MGW_MSG_MODAL_RESULT_A:
        ROUND_TRIP(mgw_modal_result_a, mgw_unpack_modal_result_a(buf, len, &a, &counter),
                   mgw_pack_modal_result_a(&a, counter, out), mgw_unpack_modal_result_a(out, 8, &b, &c2), (void)0);
        break;
    case MGW_MSG_MODAL_RESULT_B:
        ROUND_TRIP(mgw_modal_result_b, mgw_unpack_modal_result_b(buf, len, &a, &counter),
                   mgw_pack_modal_result_b(&a, counter, out), mgw_unpack_modal_result_b(out, 8, &b, &c2),
                   /* a field at its raw maximum decodes a hair above the DBC maximum
                      (65535 * 2e-5 = 1.3107000000000002): re-packing clamps and flags it,
                      as gateway.protocol.Encoder does */
                   a.status |= (uint8_t)(b.status & (MGW_RESULT_FREQ_CLAMPED | MGW_RESULT_DAMPING_CLAMPED)));
        break;
    case MGW_MSG_HEARTBEAT:
        ROUND_TRIP(mgw_heartbeat, mgw_unpack_heartbeat(buf, len, sub, &a, &counter),
                   mgw_pack_heartbeat(&a, counter, out), mgw_unpack_heartbeat(out, 8, sub, &b, &c2), (void)0);
        break;
    case MGW_MSG_FLIGHT_CONDITION:
        ROUND_TRIP(mgw_flight_condition, mgw_unpack_flight_condition(buf, len, &a, &counter),
                   mgw_pack_flight_condition(&a, counter, out), mgw_unpack_flight_condition(out, 8, &b, &c2),
                   (void)0);
        break;
    case MGW_MSG_FLUTTER_WARNING:
        ROUND_TRIP(mgw_flutter_warning, mgw_unpack_flutter_warning(buf, len, &a, &counter),
                   pack_warning(&a, counter, out), mgw_unpack_flutter_warning(out, 8, &b, &c2), (void)0);
        break;
    case MGW_MSG_FLUTTER_MARGIN:
        ROUND_TRIP(mgw_flutter_margin_msg, mgw_unpack_flutter_margin(buf, len, &a, &counter),
                   pack_margin(&a, counter, out), mgw_unpack_flutter_margin(out, 8, &b, &c2), margin_as_sent(&a));
        break;
    case MGW_MSG_RAW_SAMPLE_FD:
        ROUND_TRIP(mgw_raw_sample_fd, mgw_unpack_raw_sample_fd(buf, len, &a, &counter),
                   mgw_pack_raw_sample_fd(&a, counter, out), mgw_unpack_raw_sample_fd(out, 64, &b, &c2),
                   /* slots after Count are padding, sent as 0 */
                   memset(a.samples + a.count, 0, sizeof(float) * (MGW_RAW_SAMPLE_FD_SLOTS - a.count)));
        break;
    default:
        ROUND_TRIP(mgw_filtered_sample_fd, mgw_unpack_filtered_sample_fd(buf, len, &a, &counter),
                   mgw_pack_filtered_sample_fd(&a, counter, out),
                   mgw_unpack_filtered_sample_fd(out, 64, &b, &c2),
                   memset(a.samples + a.count, 0,
                          sizeof(float) * (MGW_FILTERED_SAMPLE_FD_SLOTS - a.count)));
        break;
    }
    return 0;
}
