/*
 * libFuzzer harness for csrc/mgw_link.c: mgw_link_filtered() on arbitrary frame sequences.
 *
 * Input: byte 0 picks the mode (low nibble) and the estimator (bit 4: LS); byte 1 the
 * start-up frequency (1..100 Hz at fs = 1 kHz). Then records of 11 bytes: a control byte,
 * an index jitter byte, a float32 value and a 5-byte tail. The control byte says what the
 * harness makes right before the call: bit 0 a valid CRC, bit 1 the next alive counter,
 * bit 2 the next sample index, bit 3 Pending clear, bit 4 allow_pending, bit 5 a frame length
 * other than 8, bit 6 another mode's Data ID, bit 7 a retry due before the next instant
 * (defer_after). The tail's byte 8 sets publish_every (0..3). The harness plays the caller:
 * after DEFER it counts the frame in the checker and unwraps its index as the general path
 * would (without feeding the estimator); io carries the stream's place otherwise.
 *
 * Checks: no crash or UB; the return is DONE, FED or DEFER; DEFER changes nothing (the
 * estimator, the checker and the whole io but io.action, compared byte for byte); DONE and
 * FED give index = last_index + D, move last_index, unwrap_prev, value and previous on, and
 * give a finite value; DONE counts one estimate, and packs ModalResultA and B with valid
 * CRCs and counters advanced by one exactly when that estimate's number is a multiple of
 * publish_every (never with 0); FED counts none and packs nothing.
 */
#include <stdint.h>
#include <string.h>

#include "mgw_link.h"

#define CHECK(c) do { if (!(c)) __builtin_trap(); } while (0)
#define RECORD 11u

static mgw_mode mode;

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    mgw_mode_config cfg;
    mgw_e2e_checker chk;
    mgw_link_io io;
    uint8_t mode_id, counter = 0u;
    size_t pos;
    if (size < 2u) {
        return 0;
    }
    mode_id = (uint8_t)(data[0] & 0x0Fu);
    mgw_mode_config_default(&cfg, (mgw_real)1000, (mgw_real)(1 + data[1] % 100));
    cfg.estimator = (data[0] & 0x10u) ? MGW_EST_LS : MGW_EST_RIV;
    if (mgw_mode_init(&mode, &cfg) != MGW_OK) {
        return 0;
    }
    CHECK(mgw_e2e_init_msg(&chk, MGW_MSG_FILTERED_SAMPLE, mode_id, 1000u) == MGW_FRAME_OK);
    memset(&io, 0, sizeof io);
    io.mode = mode_id;
    io.invalid_mask = MGW_ST_INVALID_MASK;
    io.retuning_mask = MGW_ST_RETUNING;
    io.last_index = (int64_t)mode.decim - 1;
    io.unwrap_prev = io.last_index;
    io.defer_after = INT64_MAX;
    for (pos = 2u; pos + RECORD <= size; pos += RECORD) {
        const uint8_t *r = data + pos;
        uint8_t frame[8];
        size_t len = (r[0] & 0x20u) ? (size_t)(r[1] % 8u) : 8u;
        int64_t next = io.last_index + (int64_t)mode.decim;
        uint16_t idx = (r[0] & 0x04u) ? (uint16_t)((uint64_t)next & 0xFFFFu)
                                      : (uint16_t)((uint64_t)next + (uint64_t)r[1] * 7u);
        uint8_t ctr = (r[0] & 0x02u) ? (uint8_t)((chk.last_counter + 1u) % 15u) : (uint8_t)(r[1] & 0x0Fu);
        mgw_mode before_mode;
        mgw_e2e_checker before_chk;
        mgw_link_io before_io;
        int rc;
        /* FilteredSample layout: CRC, counter | TuneId << 4 | Pending << 7, index, value */
        frame[0] = 0u;
        frame[1] = (uint8_t)(ctr | ((r[6] & 0x07u) << 4) | ((r[0] & 0x08u) ? 0u : (r[6] & 0x80u)));
        frame[2] = (uint8_t)(idx & 0xFFu);
        frame[3] = (uint8_t)(idx >> 8);
        memcpy(frame + 4, r + 2, 4);
        if (r[0] & 0x01u) {
            uint8_t as = (r[0] & 0x40u) ? (uint8_t)((mode_id + 1u) % 16u) : mode_id;
            frame[0] = mgw_e2e_p11_crc(frame, 8u, MGW_DATA_ID(MGW_ID_FILTERED_SAMPLE(as)));
        } else {
            frame[0] = r[7];
        }
        io.allow_pending = (uint8_t)((r[0] & 0x10u) ? 1u : 0u);
        io.now = (uint32_t)(pos * 3u);
        io.defer_after = (r[0] & 0x80u) ? next - 1 : INT64_MAX;
        io.publish_every = (uint32_t)(r[8] % 4u);
        io.action = MGW_ACT_NONE;
        memcpy(&before_mode, &mode, sizeof mode);
        memcpy(&before_chk, &chk, sizeof chk);
        memcpy(&before_io, &io, sizeof io);
        rc = mgw_link_filtered(&mode, &chk, frame, len, &io);
        CHECK(rc == MGW_LINK_DONE || rc == MGW_LINK_FED || rc == MGW_LINK_DEFER);
        if (rc == MGW_LINK_DEFER) {
            CHECK(memcmp(&before_mode, &mode, sizeof mode) == 0);
            CHECK(memcmp(&before_chk, &chk, sizeof chk) == 0);
            CHECK(memcmp(&before_io, &io, sizeof io) == 0);
            /* the general path: count the frame, unwrap its index (estimator not fed) */
            if (len == 8u) {
                mgw_filtered_sample fs;
                int u = mgw_unpack_filtered_sample(frame, 8u, mode_id, &fs, &counter);
                if (u == MGW_FRAME_WRONG_CRC) {
                    (void)mgw_e2e_record_wrong_crc(&chk);
                } else if (u != MGW_FRAME_WRONG_LENGTH) {
                    int64_t delta = (int64_t)((uint16_t)(fs.sample_index - (uint16_t)io.unwrap_prev));
                    (void)mgw_e2e_check_counter(&chk, counter, io.now, NULL);
                    if (delta >= 0x8000) {
                        delta -= 0x10000;
                    }
                    io.unwrap_prev += delta;
                }
            }
            continue;
        }
        CHECK(io.index == next && isfinite(io.value) && next <= before_io.defer_after);
        CHECK(io.last_index == next && io.unwrap_prev == next);
        CHECK(memcmp(&io.previous, &before_io.value, sizeof io.value) == 0);
        if (rc == MGW_LINK_DONE) {
            int due = before_io.publish_every != 0u && before_io.estimates % before_io.publish_every == 0u;
            CHECK(io.estimates == before_io.estimates + 1u);
            CHECK(io.published == (due ? 1u : 0u));
            CHECK(io.counter_a == (due ? (uint8_t)((before_io.counter_a + 1u) % 15u) : before_io.counter_a));
            CHECK(io.counter_b == (due ? (uint8_t)((before_io.counter_b + 1u) % 15u) : before_io.counter_b));
            if (due) {
                CHECK(io.frame_a[0] == mgw_e2e_p11_crc(io.frame_a, 8u, MGW_DATA_ID(MGW_ID_MODAL_RESULT_A)));
                CHECK(io.frame_b[0] == mgw_e2e_p11_crc(io.frame_b, 8u, MGW_DATA_ID(MGW_ID_MODAL_RESULT_B)));
            }
        } else {
            CHECK(io.estimates == before_io.estimates && io.published == 0u);
            CHECK(io.counter_a == before_io.counter_a && io.counter_b == before_io.counter_b);
        }
        if (rc == MGW_LINK_FED && io.action == MGW_ACT_START) {
            mgw_mode_cancel_retune(&mode); /* no accelerator here to run the second filter */
        }
    }
    return 0;
}
