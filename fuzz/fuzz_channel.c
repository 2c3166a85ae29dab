/*
 * libFuzzer harness for csrc/mgw_channel.c: one mode's gateway logic on arbitrary sequences
 * of frames and events.
 *
 * Input: byte 0 picks the estimator (bit 0: LS), publish_every (bits 1-2: 1..4) and
 * max_bridge (bits 3-5: 0, 1, 2, 4, 8, 16, 64, 1024); byte 1 the start-up frequency (1..100
 * Hz at fs = 1 kHz). Then records of 12 bytes: a kind byte (low 3 bits: classic
 * FilteredSample, FilteredSampleFD, TuneAck, stale check, stale mark, bus failure, end of
 * stream; bit 3 a wrong CRC, bit 4 the next alive counter, bit 5 the next sample index, bit 6
 * Pending, bit 7 a wrong length), an index jitter byte, a float32 value, a count/status byte,
 * a request-id byte, and a 2-byte time step (ms) and 2 spare bytes.
 *
 * Checks: no crash or UB (ASan, UBSan); every call returns OK or IGNORED and fills at most
 * its buffers; every row is finite and its time index is strictly after the one before
 * (the stream's time never goes back, whatever the indices do); every frame sent is a
 * TuneRequest, RescanRequest or ModalResult A/B of this mode with a valid CRC; a frame with a wrong CRC or
 * length changes no state but its counters (the channel compared byte for byte).
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "mgw_channel.h"

#define CHECK(c) do { if (!(c)) __builtin_trap(); } while (0)
#define RECORD 12u
#define MAX_BRIDGE_CAP 1024u

static mgw_channel ch, before;
static mgw_channel_row rows[MGW_CHANNEL_ROWS_PER_CALL(MAX_BRIDGE_CAP)];
static mgw_channel_frame frames[MGW_CHANNEL_FRAMES_PER_CALL(MAX_BRIDGE_CAP)];

static void check_output(int64_t *last_time, int *have_time)
{
    uint32_t k;
    CHECK(ch.out.n_rows <= ch.out.rows_cap && ch.out.n_frames <= ch.out.frames_cap);
    for (k = 0u; k < ch.out.n_rows; k++) {
        const mgw_channel_row *r = &ch.out.rows[k];
        CHECK(isfinite(r->est.freq_hz) && isfinite(r->est.damping) && isfinite(r->est.freq_sigma_hz) &&
              isfinite(r->est.damping_sigma) && isfinite(r->est.wavelet_freq_hz));
        CHECK(!*have_time || r->time_index > *last_time);
        *last_time = r->time_index;
        *have_time = 1;
    }
    for (k = 0u; k < ch.out.n_frames; k++) {
        const mgw_channel_frame *f = &ch.out.frames[k];
        CHECK(f->len == 8u);
        CHECK(f->can_id == MGW_ID_TUNE_REQUEST || f->can_id == MGW_ID_RESCAN_REQUEST ||
              f->can_id == MGW_ID_MODAL_RESULT_A || f->can_id == MGW_ID_MODAL_RESULT_B);
        CHECK(mgw_e2e_p11_crc_ok(f->data, 8u, MGW_DATA_ID(f->can_id)));
    }
}

/** The channel but the counters a rejected frame may move, as they were before the call. */
static void only_counters_moved(void)
{
    mgw_channel expect;
    memcpy(&expect, &before, sizeof expect);
    expect.stats.frames = ch.stats.frames;
    expect.stats.rejected_frames = ch.stats.rejected_frames;
    expect.chk_crc = ch.chk_crc;
    expect.out.n_rows = ch.out.n_rows;
    expect.out.n_frames = ch.out.n_frames;
    CHECK(ch.stats.rejected_frames == before.stats.rejected_frames + 1u);
    CHECK(ch.out.n_rows == 0u && ch.out.n_frames == 0u);
    CHECK(memcmp(&expect, &ch, sizeof ch) == 0);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static const uint32_t bridges[8] = {0u, 1u, 2u, 4u, 8u, 16u, 64u, 1024u};
    mgw_mode_config mcfg;
    mgw_channel_config cfg;
    uint8_t counter = 0u, fd_counter = 0u, ack_counter = 0u;
    uint32_t now = 0u, index = 0u, fd_index = 0u;
    int64_t last_time = 0;
    int have_time = 0;
    size_t pos;
    if (size < 2u) {
        return 0;
    }
    mgw_mode_config_default(&mcfg, (mgw_real)1000, (mgw_real)(1 + data[1] % 100));
    mcfg.estimator = (data[0] & 1u) ? MGW_EST_LS : MGW_EST_RIV;
    memset(&ch, 0, sizeof ch); /* padding too: the state is compared byte for byte */
    mgw_channel_config_default(&cfg, &mcfg, 3u);
    cfg.publish_every = 1u + ((data[0] >> 1) & 3u);
    cfg.max_bridge = bridges[(data[0] >> 3) & 7u];
    if (mgw_channel_init(&ch, &cfg, rows, MGW_CHANNEL_ROWS_PER_CALL(MAX_BRIDGE_CAP), frames,
                         MGW_CHANNEL_FRAMES_PER_CALL(MAX_BRIDGE_CAP)) != MGW_CHANNEL_OK) {
        return 0;
    }
    index = ch.est.decim - 1u;
    fd_index = index;
    for (pos = 2u; pos + RECORD <= size; pos += RECORD) {
        const uint8_t *r = data + pos;
        uint8_t kind = (uint8_t)(r[0] & 7u), bad_crc = r[0] & 0x08u, next_counter = r[0] & 0x10u;
        uint8_t next_index = r[0] & 0x20u, pending = (uint8_t)((r[0] >> 6) & 1u), bad_len = r[0] & 0x80u;
        float value;
        int rc = MGW_CHANNEL_OK, corrupt = 0;
        memcpy(&value, r + 2, sizeof value);
        now += (uint32_t)(r[8] | (r[9] << 8)) * 1000u;
        memcpy(&before, &ch, sizeof ch);
        if (kind == 0u) { /* FilteredSample_M03 */
            mgw_filtered_sample fs;
            uint8_t frame[8];
            index = next_index ? index + ch.est.decim : index + (uint32_t)r[1] * 7u;
            fs.value = isfinite(value) ? value : 0.5f;
            fs.sample_index = (uint16_t)(index & 0xFFFFu);
            fs.mode = 3u;
            fs.tune_id = 0u;
            fs.pending = pending;
            counter = next_counter ? (uint8_t)((counter + 1u) % MGW_P11_COUNTER_MODULUS) : (uint8_t)(r[6] % 15u);
            CHECK(mgw_pack_filtered_sample(&fs, counter, frame) == MGW_FRAME_OK);
            if (bad_crc) {
                frame[1 + r[7] % 7u] ^= (uint8_t)(1u << (r[6] & 7u));
                corrupt = 1;
            }
            rc = mgw_channel_filtered(&ch, frame, bad_len ? (size_t)(r[7] % 8u) : 8u, now);
            corrupt = corrupt || bad_len;
        } else if (kind == 1u) { /* FilteredSampleFD of mode 3, unpacked */
            mgw_filtered_sample_fd fd;
            uint8_t k;
            memset(&fd, 0, sizeof fd);
            fd.count = (uint8_t)(1u + r[6] % MGW_FILTERED_SAMPLE_FD_SLOTS);
            fd.index_step = (uint8_t)(r[7] & 1u ? ch.est.decim : 1u + r[7] % 255u);
            fd_index = next_index ? fd_index + ch.est.decim : fd_index + (uint32_t)r[1] * 5u;
            fd.first_index = fd_index;
            fd.mode = 3u;
            fd.pending = pending;
            for (k = 0u; k < fd.count; k++) {
                fd.samples[k] = isfinite(value) ? value * (float)(k + 1u) : 0.25f;
            }
            fd_index += (uint32_t)(fd.count - 1u) * fd.index_step;
            fd_counter = next_counter ? (uint8_t)(fd_counter + 1u) : r[6];
            rc = mgw_channel_filtered_fd(&ch, &fd, fd_counter, bad_crc ? MGW_FRAME_BAD_VALUE : MGW_FRAME_OK, now);
        } else if (kind == 2u) { /* TuneAck of mode 3, unpacked */
            mgw_tune_ack ack;
            ack.mode = 3u;
            ack.request_id = (r[10] & 1u) ? ch.request_id : r[10];
            ack.ack_status = (uint8_t)(r[11] % 3u);
            ack.effective_index = index + (uint32_t)r[1];
            ack_counter = next_counter ? (uint8_t)((ack_counter + 1u) % MGW_P11_COUNTER_MODULUS) : (uint8_t)(r[6] % 15u);
            rc = mgw_channel_ack(&ch, &ack, ack_counter, MGW_FRAME_OK, now);
        } else if (kind == 3u) {
            if (mgw_channel_stale_due(&ch, now)) {
                rc = mgw_channel_mark_stale(&ch, 1);
            } else {
                ch.out.n_rows = ch.out.n_frames = 0u;
            }
        } else if (kind == 4u) {
            rc = mgw_channel_mark_stale(&ch, r[1] & 1u);
        } else if (kind == 5u) {
            rc = mgw_channel_bus_failed(&ch);
        } else if (kind == 6u) {
            rc = mgw_channel_finish(&ch);
        } else {
            mgw_channel_poll(&ch, now);
            ch.out.n_rows = ch.out.n_frames = 0u;
        }
        CHECK(rc == MGW_CHANNEL_OK || rc == MGW_CHANNEL_IGNORED);
        if (corrupt) {
            CHECK(rc == MGW_CHANNEL_IGNORED);
            only_counters_moved();
        }
        check_output(&last_time, &have_time);
    }
    return 0;
}
