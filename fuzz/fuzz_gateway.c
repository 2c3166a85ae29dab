/*
 * libFuzzer harness for csrc/mgw_gateway.c: the gateway node (one mgw_channel per mode behind
 * one bus, the start-up handshake, Heartbeat_GATEWAY, stale ticks) on arbitrary sequences of
 * frames and events.
 *
 * Input: byte 0 picks n_modes (bits 0-1: 1..4), gcfg.configure (bit 2), max_bridge (bits 3-5:
 * 0, 1, 2, 4, 8, 16, 64, 1024), the estimator (bit 6: LS) and (bit 7) a last mode of 66 cycles
 * at 2.5 samples per period, which mgw_mode_init accepts above ~16 Hz but a TuneRequest cannot
 * carry (MGW_GATEWAY_ERR_REQUEST); byte 1 the start-up frequency f0 (1..100 Hz at fs = 1 kHz;
 * mode m runs at f0 (1 + m/3)), its bit 7 the flutter monitor on modes 0 and 1 (n_modes >= 2,
 * 0.5 s dwells), its bit 6 the pair estimator (3 and 7 Hz, 2 s memory) on the raw-sample frames,
 * its modes n_modes and n_modes + 1. With configure on, mgw_gateway_start runs first. Then records
 * of 12 bytes:
 *   r[0]   kind (low 3 bits: FilteredSample_Mxx, FilteredSampleFD, TuneAck, a frame of any ID
 *          and random bytes, tick, bus-off, bus failed, end of stream); bit 3 a wrong CRC (one
 *          bit flipped; for the random frame: no CRC fixed up), bit 4 a wrong length, bit 5 the
 *          next alive counter (else r[6]), bit 6 the next sample index (else a jump of r[7]),
 *          bit 7 Pending
 *   r[1]   the mode: bits 0-3, taken mod n_modes, or (bit 4) a mode without a channel; bits
 *          5-6 the TuneAck's RequestId: 0 (start-up), the channel's in flight (1, 2), r[10] (3);
 *          bit 7: a RescanResult instead of the TuneAck (the same RequestId; Outcome r[11] % 4,
 *          3 an unnamed one; FreqHz the mode's centre times 1 + (r[2] - 128) / 256; History
 *          r[10] % 3: the count the channel's estimator needs, 0, or r[10])
 *   r[2-5] a float32 sample value; the TuneAck: r[2] the offset of EffectiveIndex; the random
 *          frame: r[2-3] the ID (r[3] bit 7: r[2] & 7 picks a served ID, among them
 *          FilteredSample_M<r[2] >> 4>, and r[2] & 15 == 15 FlightCondition), r[4-5] with
 *          r[6], r[11] the seed of its bytes, and
 *          r[6], r[7], r[4], r[5] its first bytes after the CRC
 *   r[6]   the alive counter when not the next; the byte a wrong CRC flips a bit of
 *   r[7]   the index jump (classic x7, FD x5)
 *   r[8-9] the time step in ms (now += step * 1000 us, wrapping mod 2^32)
 *   r[10]  FD Count, the wrong length, the random frame's length (0..64), the random RequestId
 *   r[11]  FD IndexStep, the bit flipped, AckStatus (mod 3)
 *
 * Buffers: static arrays of MGW_GATEWAY_ROWS/FRAMES_PER_CALL(1024, 16), handed to the node
 * with the smallest capacities mgw_gateway_init accepts for this max_bridge and n_modes, so
 * that the documented per-call bound is what is checked.
 *
 * Checks (CHECK traps) after every call: no crash or UB (ASan, UBSan); the return code is
 * MGW_CHANNEL_OK, _IGNORED, MGW_GATEWAY_NOT_ROUTED or one of the four start-up failures, and
 * each call only returns what its header allows; a start-up failure only while the handshake
 * runs, which it ends (gw.starting 0), with fail_mode / fail_status / unacked filled in; the
 * output stays within its capacities and gw.out.n_marked <= n_modes; every row is finite,
 * of a served mode, and its time index strictly after the mode's one before; every frame sent
 * has length 8 and is a TuneRequest or a RescanRequest (RequestId never 0), a ModalResult A followed by its B (same mode and
 * IndexTag) of a served mode, a FlutterWarning followed by its FlutterMargin (same Method; mode
 * MGW_FRAME_NO_MODE, only with the monitor on, one pair per flutter update of the call), or
 * Heartbeat_GATEWAY (mode MGW_FRAME_NO_MODE, only while
 * starting, its FramesSent and E2EErrors those of the node), with a valid Profile 11 CRC and
 * unpacking as OK with the frame's mode; a TuneRequest with RequestId 0 only from start-up.
 * Frames the harness knows the fate of: a FilteredSample_Mxx, FD or TuneAck of a mode without
 * a channel, or an FD / TuneAck of the wrong length, is NOT_ROUTED and changes no byte of the
 * node or its channels (compared against copies; gw.out.n_rows, n_frames and n_marked must be
 * 0); a corrupt FilteredSample_Mxx
 * of a served mode is OK and moves only its channel's frame, rejected and CRC counters; a
 * corrupt FD or TuneAck is OK and moves only the node's rejected_frames and its wrong-CRC
 * counter. After a failed start-up the calls go on, and must neither crash nor fail again.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "mgw_gateway.h"

#define CHECK(c) do { if (!(c)) __builtin_trap(); } while (0)
#define RECORD 12u
#define MAX_MODES 4u
#define ROWS_MAX MGW_GATEWAY_ROWS_PER_CALL(MGW_CHANNEL_MAX_BRIDGE, MGW_NUM_MODES)
#define FRAMES_MAX MGW_GATEWAY_FRAMES_PER_CALL(MGW_CHANNEL_MAX_BRIDGE, MGW_NUM_MODES)

enum { K_FILTERED, K_FD, K_ACK, K_RANDOM, K_TICK, K_BUS_OFF, K_BUS_FAILED, K_FINISH };

static mgw_gateway gw, gw_before;
static mgw_channel channels[MGW_NUM_MODES], ch_before[MGW_NUM_MODES];
static mgw_channel_config ccfg[MGW_NUM_MODES];
static mgw_channel_row rows[ROWS_MAX];
static mgw_channel_frame frames[FRAMES_MAX];

static uint32_t xorshift(uint32_t *s)
{
    *s ^= *s << 13;
    *s ^= *s >> 17;
    *s ^= *s << 5;
    return *s;
}

/** The node and its channels are as before the call (the copies, with what the call may move
 *  already updated); the output is empty. */
static void same_state(uint32_t n)
{
    uint32_t m;
    CHECK(gw.out.n_rows == 0u && gw.out.n_frames == 0u && gw.out.n_marked == 0u);
    gw_before.out.n_rows = gw_before.out.n_frames = gw_before.out.n_marked = 0u;
    CHECK(memcmp(&gw_before, &gw, sizeof gw) == 0);
    for (m = 0u; m < n; ++m) {
        CHECK(memcmp(&ch_before[m], &channels[m], sizeof channels[m]) == 0);
    }
}

static uint32_t frames_sent_total(uint32_t n)
{
    uint32_t m, sent = gw.stats.heartbeats - 1u + gw.stats.flutter_frames; /* the heartbeat does not count itself */
    for (m = 0u; m < n + (gw.cfg.pair ? 2u : 0u); ++m) {
        sent += channels[m].stats.frames_sent;
    }
    return sent;
}

static void check_output(uint32_t n, int was_starting, int64_t *last_time, uint8_t *have_time)
{
    uint32_t k, heartbeats = 0u, flutter_pairs = 0u;
    CHECK(gw.out.rows == rows && gw.out.frames == frames);
    CHECK(gw.out.n_flutter <= MGW_MONITOR_MAX_OUT && (gw.cfg.flutter || gw.out.n_flutter == 0u));
    CHECK(gw.out.n_rows <= gw.out.rows_cap && gw.out.n_frames <= gw.out.frames_cap);
    CHECK(gw.out.n_marked <= n);
    CHECK(gw.request_ids >= 1u);
    for (k = 0u; k < gw.out.n_rows; k++) {
        const mgw_channel_row *r = &gw.out.rows[k];
        CHECK(isfinite(r->est.freq_hz) && isfinite(r->est.damping) && isfinite(r->est.freq_sigma_hz) &&
              isfinite(r->est.damping_sigma) && isfinite(r->est.wavelet_freq_hz));
        CHECK(r->mode < n + (gw.cfg.pair ? 2u : 0u)); /* the pair's two modes after the n */
        CHECK(!have_time[r->mode] || r->time_index > last_time[r->mode]);
        last_time[r->mode] = r->time_index;
        have_time[r->mode] = 1u;
    }
    for (k = 0u; k < gw.out.n_frames; k++) {
        const mgw_channel_frame *f = &gw.out.frames[k];
        uint8_t counter;
        CHECK(f->len == 8u);
        CHECK(mgw_e2e_p11_crc_ok(f->data, 8u, MGW_DATA_ID(f->can_id)));
        if (f->can_id == MGW_ID_TUNE_REQUEST) {
            mgw_tune_request tr;
            CHECK(f->mode < n);
            CHECK(mgw_unpack_tune_request(f->data, 8u, &tr, &counter) == MGW_FRAME_OK);
            CHECK(tr.mode == f->mode);
            CHECK(tr.request_id != MGW_CHANNEL_STARTUP_REQUEST_ID || was_starting);
        } else if (f->can_id == MGW_ID_RESCAN_REQUEST) {
            mgw_rescan_request rr;
            CHECK(f->mode < n);
            CHECK(mgw_unpack_rescan_request(f->data, 8u, &rr, &counter) == MGW_FRAME_OK);
            CHECK(rr.mode == f->mode && rr.request_id != MGW_CHANNEL_STARTUP_REQUEST_ID && rr.instants >= 3u);
        } else if (f->can_id == MGW_ID_MODAL_RESULT_A) {
            mgw_modal_result_a a;
            mgw_modal_result_b b;
            CHECK(f->mode < n + (gw.cfg.pair ? 2u : 0u) && k + 1u < gw.out.n_frames);
            CHECK(gw.out.frames[k + 1u].can_id == MGW_ID_MODAL_RESULT_B && gw.out.frames[k + 1u].mode == f->mode);
            CHECK(mgw_unpack_modal_result_a(f->data, 8u, &a, &counter) == MGW_FRAME_OK);
            CHECK(mgw_unpack_modal_result_b(gw.out.frames[k + 1u].data, 8u, &b, &counter) == MGW_FRAME_OK);
            CHECK(a.mode == f->mode && b.mode == f->mode && a.index_tag == b.index_tag);
            k++; /* B checked with A (its CRC too, next) */
            CHECK(mgw_e2e_p11_crc_ok(gw.out.frames[k].data, 8u, MGW_DATA_ID(MGW_ID_MODAL_RESULT_B)));
        } else if (f->can_id == MGW_ID_FLUTTER_WARNING) {
            mgw_flutter_warning w;
            mgw_flutter_margin_msg fm;
            CHECK(gw.cfg.flutter && f->mode == MGW_FRAME_NO_MODE && k + 1u < gw.out.n_frames);
            CHECK(gw.out.frames[k + 1u].can_id == MGW_ID_FLUTTER_MARGIN);
            CHECK(mgw_unpack_flutter_warning(f->data, 8u, &w, &counter) == MGW_FRAME_OK);
            CHECK(mgw_unpack_flutter_margin(gw.out.frames[k + 1u].data, 8u, &fm, &counter) == MGW_FRAME_OK);
            CHECK(w.method == fm.method && w.method == gw.out.flutter[flutter_pairs].method);
            flutter_pairs++;
            k++;
            CHECK(mgw_e2e_p11_crc_ok(gw.out.frames[k].data, 8u, MGW_DATA_ID(MGW_ID_FLUTTER_MARGIN)));
        } else {
            mgw_heartbeat hb;
            uint32_t errors = mgw_gateway_error_count(&gw);
            CHECK(f->can_id == MGW_ID_HEARTBEAT(MGW_NODE_GATEWAY) && f->mode == MGW_FRAME_NO_MODE);
            CHECK(was_starting);
            CHECK(mgw_unpack_heartbeat(f->data, 8u, (uint8_t)MGW_NODE_GATEWAY, &hb, &counter) == MGW_FRAME_OK);
            CHECK(hb.end_of_stream == 0u);
            CHECK(hb.frames_sent == frames_sent_total(n));
            CHECK(hb.e2e_errors == (errors > 0xFFFFu ? 0xFFFFu : errors));
            heartbeats++;
        }
    }
    CHECK(heartbeats <= 1u);
    CHECK(flutter_pairs == gw.out.n_flutter);
}

static int is_startup_failure(int rc)
{
    return rc == MGW_GATEWAY_ERR_REQUEST || rc == MGW_GATEWAY_ERR_REJECTED || rc == MGW_GATEWAY_ERR_SILENT ||
           rc == MGW_GATEWAY_ERR_NO_STREAM;
}

static void check_failure(int rc, uint32_t n)
{
    uint32_t all = (1u << n) - 1u;
    if (!is_startup_failure(rc)) {
        return;
    }
    CHECK(!gw.starting && !gw.stats.configured);
    if (rc == MGW_GATEWAY_ERR_REQUEST || rc == MGW_GATEWAY_ERR_REJECTED) {
        CHECK(gw.fail_mode >= 0 && (uint32_t)gw.fail_mode < n);
    }
    if (rc == MGW_GATEWAY_ERR_REJECTED) {
        CHECK(gw.fail_status != MGW_ACK_APPLIED && gw.fail_status != MGW_ACK_REJECTED_BUSY);
    }
    if (rc == MGW_GATEWAY_ERR_SILENT) {
        CHECK(gw.unacked != 0u && (gw.unacked & ~all) == 0u);
    }
    if (rc == MGW_GATEWAY_ERR_NO_STREAM) {
        CHECK(gw.acked == all);
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static const uint32_t bridges[8] = {0u, 1u, 2u, 4u, 8u, 16u, 64u, 1024u};
    mgw_gateway_config gcfg;
    mgw_mode_config mcfg;
    uint32_t n, m, bridge, now = 0u, rows_cap, frames_cap;
    uint32_t idx[MGW_NUM_MODES], fd_idx[MGW_NUM_MODES];
    uint8_t ctr_fs[MGW_NUM_MODES], ctr_fd[MGW_NUM_MODES], ctr_ack[MGW_NUM_MODES], ctr_rescan[MGW_NUM_MODES];
    int64_t last_time[MGW_NUM_MODES];
    uint8_t have_time[MGW_NUM_MODES];
    int failed = 0, rc;
    size_t pos;
    if (size < 2u) {
        return 0;
    }
    n = 1u + (data[0] & 3u);
    bridge = bridges[(data[0] >> 3) & 7u];
    memset(&gw, 0, sizeof gw); /* padding too: the state is compared byte for byte */
    memset(channels, 0, sizeof channels);
    memset(ccfg, 0, sizeof ccfg);
    for (m = 0u; m < n; ++m) {
        mgw_mode_config_default(&mcfg, (mgw_real)1000, (mgw_real)(1 + data[1] % 100) * ((mgw_real)1 + (mgw_real)m / (mgw_real)3));
        mcfg.estimator = (data[0] & 0x40u) ? MGW_EST_LS : MGW_EST_RIV;
        if ((data[0] & 0x80u) && m == n - 1u) {
            mcfg.cycles = (mgw_real)66; /* above TuneRequest.Cycles' 65.535 */
            mcfg.samples_per_period = (mgw_real)2.5;
        }
        mgw_channel_config_default(&ccfg[m], &mcfg, (uint8_t)m);
        ccfg[m].max_bridge = bridge;
    }
    mgw_gateway_config_default(&gcfg, n);
    gcfg.configure = (uint8_t)((data[0] >> 2) & 1u);
    gcfg.flutter = (uint8_t)((data[1] & 0x80u) && n >= 2u);
    gcfg.flutter_cfg.dwell_s = (mgw_real)0.5;
    gcfg.pair = (uint8_t)((data[1] & 0x40u) != 0u);
    mgw_pair_config_default(&gcfg.pair_cfg, (mgw_real)1000, (mgw_real)3, (mgw_real)7);
    gcfg.pair_cfg.memory_s = (mgw_real)2;
    if (gcfg.pair) {
        for (m = n; m < n + 2u; ++m) { /* the pair's channels: estimates only */
            mgw_mode_config_default(&mcfg, (mgw_real)1000, (mgw_real)(m == n ? 3 : 7));
            mgw_channel_config_default(&ccfg[m], &mcfg, (uint8_t)m);
            ccfg[m].max_bridge = bridge;
        }
    }
    rows_cap = MGW_GATEWAY_ROWS_PER_CALL(bridge, n);
    frames_cap = MGW_GATEWAY_FRAMES_PER_CALL(bridge, n);
    if (mgw_gateway_init(&gw, &gcfg, channels, ccfg, rows, rows_cap, frames, frames_cap) != MGW_CHANNEL_OK) {
        return 0; /* a mode mgw_mode_init refuses */
    }
    memset(ctr_fs, 0, sizeof ctr_fs);
    memset(ctr_fd, 0, sizeof ctr_fd);
    memset(ctr_ack, 0, sizeof ctr_ack);
    memset(ctr_rescan, 0, sizeof ctr_rescan);
    memset(have_time, 0, sizeof have_time);
    memset(last_time, 0, sizeof last_time);
    for (m = 0u; m < MGW_NUM_MODES; ++m) {
        idx[m] = m < n ? channels[m].est.decim - 1u : 0u;
        fd_idx[m] = idx[m];
    }
    if (gcfg.configure) {
        rc = mgw_gateway_start(&gw, now);
        CHECK(rc == MGW_CHANNEL_OK || rc == MGW_GATEWAY_ERR_REQUEST);
        CHECK(rc == MGW_CHANNEL_OK ? gw.starting == 1u : gw.starting == 0u);
        check_failure(rc, n);
        failed = rc != MGW_CHANNEL_OK;
        check_output(n, 1, last_time, have_time);
        CHECK(rc != MGW_CHANNEL_OK || gw.out.n_frames == n);
    }
    for (pos = 2u; pos + RECORD <= size; pos += RECORD) {
        const uint8_t *r = data + pos;
        uint8_t kind = (uint8_t)(r[0] & 7u), bad_crc = r[0] & 0x08u, bad_len = r[0] & 0x10u;
        uint8_t next_counter = r[0] & 0x20u, next_index = r[0] & 0x40u, pending = (uint8_t)(r[0] >> 7);
        uint8_t unserved = r[1] & 0x10u, rid_pick = (uint8_t)((r[1] >> 5) & 3u);
        uint8_t mode = unserved ? (uint8_t)(n + (r[1] & 15u) % (MGW_NUM_MODES - n)) : (uint8_t)((r[1] & 15u) % n);
        int was_starting = gw.starting;
        /* what the harness knows the call must do: 0 unknown, 1 NOT_ROUTED (scratch not
           moved), 2 NOT_ROUTED (unpack buffers may move), 3 corrupt classic of a served mode,
           4 corrupt FD, 5 corrupt TuneAck */
        int expect = 0;
        float value;
        memcpy(&value, r + 2, sizeof value);
        if (!isfinite(value)) {
            value = 0.5f;
        }
        now += (uint32_t)(r[8] | (r[9] << 8)) * 1000u;
        if (kind <= K_RANDOM) {
            memcpy(&gw_before, &gw, sizeof gw);
            memcpy(ch_before, channels, sizeof channels[0] * n);
        }
        if (kind == K_FILTERED) {
            mgw_filtered_sample fs;
            uint8_t frame[8];
            size_t len = bad_len ? (size_t)(r[10] % 8u) : 8u;
            uint32_t decim = mode < n ? channels[mode].est.decim : 1u;
            idx[mode] = next_index ? idx[mode] + decim : idx[mode] + (uint32_t)r[7] * 7u;
            fs.value = value;
            fs.sample_index = (uint16_t)(idx[mode] & 0xFFFFu);
            fs.mode = mode;
            fs.tune_id = 0u;
            fs.pending = pending;
            ctr_fs[mode] = next_counter ? (uint8_t)((ctr_fs[mode] + 1u) % MGW_P11_COUNTER_MODULUS)
                                        : (uint8_t)(r[6] % MGW_P11_COUNTER_MODULUS);
            CHECK(mgw_pack_filtered_sample(&fs, ctr_fs[mode], frame) == MGW_FRAME_OK);
            if (bad_crc) {
                frame[r[6] % 8u] ^= (uint8_t)(1u << (r[11] & 7u));
            }
            rc = mgw_gateway_receive(&gw, MGW_ID_FILTERED_SAMPLE(mode), frame, len, now);
            expect = mode >= n ? 1 : (bad_crc || bad_len) ? 3 : 0;
        } else if (kind == K_FD) {
            mgw_filtered_sample_fd fd;
            uint8_t frame[64];
            uint8_t k;
            size_t len = bad_len ? (size_t)(r[10] % 64u) : 64u;
            uint32_t decim = mode < n ? channels[mode].est.decim : 1u;
            memset(&fd, 0, sizeof fd);
            fd.count = (uint8_t)(1u + r[10] % MGW_FILTERED_SAMPLE_FD_SLOTS);
            fd.index_step = (uint8_t)((r[11] & 1u) ? (decim > 255u ? 255u : decim) : 1u + r[11] % 255u);
            fd_idx[mode] = next_index ? fd_idx[mode] + decim : fd_idx[mode] + (uint32_t)r[7] * 5u;
            fd.first_index = fd_idx[mode];
            fd.mode = mode;
            fd.pending = pending;
            for (k = 0u; k < fd.count; k++) {
                fd.samples[k] = value * (float)(k + 1u);
                if (!isfinite(fd.samples[k])) {
                    fd.samples[k] = 0.25f;
                }
            }
            fd_idx[mode] += (uint32_t)(fd.count - 1u) * fd.index_step;
            ctr_fd[mode] = next_counter ? (uint8_t)(ctr_fd[mode] + 1u) : r[6];
            CHECK(mgw_pack_filtered_sample_fd(&fd, ctr_fd[mode], frame) == MGW_FRAME_OK);
            if (bad_crc) {
                frame[r[6] % 64u] ^= (uint8_t)(1u << ((r[11] >> 1) & 7u));
            }
            rc = mgw_gateway_receive(&gw, MGW_ID_FILTERED_SAMPLE_FD, frame, len, now);
            expect = bad_len ? 1 : bad_crc ? 4 : mode >= n ? 2 : 0;
        } else if (kind == K_ACK && (r[1] & 0x80u)) {
            mgw_rescan_result rr;
            uint8_t frame[8];
            size_t len = bad_len ? (size_t)(r[10] % 8u) : 8u;
            const mgw_mode *m = mode < n ? &channels[mode].est : NULL;
            mgw_real f = (m != NULL ? m->fw : MGW_C(10.0)) * (MGW_C(1.0) + ((mgw_real)r[2] - MGW_C(128.0)) / MGW_C(256.0));
            uint32_t need;
            rr.mode = mode;
            rr.request_id = rid_pick == 0u ? (uint8_t)MGW_CHANNEL_STARTUP_REQUEST_ID
                            : rid_pick == 3u || mode >= n ? r[10]
                                                           : channels[mode].request_id;
            rr.outcome = (uint8_t)(r[11] % 3u);
            rr.freq_hz = (mgw_real)(rint((double)f * 1e4) * 1e-4);
            /* the outputs the channel's estimator needs on a filter at that centre */
            need = m != NULL ? mgw_ar2_history_needed(m->cfg.estimator, mgw_mode_ma_order(m, rr.freq_hz)) : 0u;
            rr.history = (uint16_t)(r[10] % 3u == 0u ? (need <= MGW_RESCAN_HISTORY_MAX ? need : 0u)
                                    : r[10] % 3u == 1u ? 0u : r[10]);
            ctr_rescan[mode] = next_counter ? (uint8_t)((ctr_rescan[mode] + 1u) % MGW_P11_COUNTER_MODULUS)
                                            : (uint8_t)(r[6] % MGW_P11_COUNTER_MODULUS);
            CHECK(mgw_pack_rescan_result(&rr, ctr_rescan[mode], frame) == MGW_FRAME_OK);
            if (r[11] % 4u == 3u) { /* an unnamed Outcome, as a sender may put on the bus */
                frame[6] = (uint8_t)((frame[6] & 0xF0u) | 0x03u);
                mgw_e2e_p11_protect(frame, 8u, MGW_DATA_ID(MGW_ID_RESCAN_RESULT));
            }
            if (bad_crc) {
                frame[r[6] % 8u] ^= (uint8_t)(1u << (r[11] & 7u));
            }
            rc = mgw_gateway_receive(&gw, MGW_ID_RESCAN_RESULT, frame, len, now);
            expect = bad_len ? 1 : bad_crc ? 6 : mode >= n ? 2 : 0;
        } else if (kind == K_ACK) {
            mgw_tune_ack ack;
            uint8_t frame[8];
            size_t len = bad_len ? (size_t)(r[10] % 8u) : 8u;
            ack.mode = mode;
            ack.request_id = rid_pick == 0u ? (uint8_t)MGW_CHANNEL_STARTUP_REQUEST_ID
                             : rid_pick == 3u || mode >= n ? r[10]
                                                            : channels[mode].request_id;
            ack.ack_status = (uint8_t)(r[11] % 3u);
            ack.effective_index = idx[mode] + (uint32_t)r[2];
            ctr_ack[mode] = next_counter ? (uint8_t)((ctr_ack[mode] + 1u) % MGW_P11_COUNTER_MODULUS)
                                         : (uint8_t)(r[6] % MGW_P11_COUNTER_MODULUS);
            CHECK(mgw_pack_tune_ack(&ack, ctr_ack[mode], frame) == MGW_FRAME_OK);
            if (bad_crc) {
                frame[r[6] % 8u] ^= (uint8_t)(1u << (r[11] & 7u));
            }
            rc = mgw_gateway_receive(&gw, MGW_ID_TUNE_ACK, frame, len, now);
            expect = bad_len ? 1 : bad_crc ? 5 : mode >= n ? 2 : 0;
            if (rc == MGW_GATEWAY_ERR_REJECTED) {
                CHECK(was_starting && ack.request_id == MGW_CHANNEL_STARTUP_REQUEST_ID &&
                      ack.ack_status == MGW_ACK_REJECTED_OUT_OF_RANGE && gw.fail_mode == (int)mode &&
                      gw.fail_status == ack.ack_status);
            }
        } else if (kind == K_RANDOM) {
            static const uint16_t ids[8] = {MGW_ID_TUNE_ACK, MGW_ID_FILTERED_SAMPLE_FD, 0u, MGW_ID_TUNE_REQUEST,
                                            MGW_ID_MODAL_RESULT_A, MGW_ID_MODAL_RESULT_B,
                                            MGW_ID_HEARTBEAT(MGW_NODE_GATEWAY), MGW_ID_RAW_SAMPLE_FD};
            uint8_t frame[64];
            uint32_t seed = (uint32_t)r[4] | (uint32_t)r[5] << 8 | (uint32_t)r[6] << 16 | (uint32_t)r[11] << 24 | 1u;
            uint32_t id = (r[3] & 0x80u) ? ids[r[2] & 7u] : ((uint32_t)r[2] | (uint32_t)r[3] << 8) & 0x7FFu;
            size_t len = (size_t)(r[10] % 65u), k, head;
            if ((r[3] & 0x80u) && (r[2] & 7u) == 2u) {
                id = MGW_ID_FILTERED_SAMPLE(r[2] >> 4); /* a served mode or not */
            }
            if ((r[3] & 0x80u) && (r[2] & 15u) == 15u) {
                id = MGW_ID_FLIGHT_CONDITION;
            }
            for (k = 0u; k < sizeof frame; k++) {
                frame[k] = (uint8_t)(xorshift(&seed) >> 24);
            }
            head = len == 64u ? 2u : 1u; /* the fuzzer's own bytes after the CRC */
            frame[head] = r[6];
            frame[head + 1u] = r[7];
            frame[head + 2u] = r[4];
            frame[head + 3u] = r[5];
            if (!bad_crc && len == 8u) {
                mgw_e2e_p11_protect(frame, 8u, MGW_DATA_ID(id));
            } else if (!bad_crc && len == 64u) {
                mgw_e2e_p05_protect(frame, 64u, MGW_DATA_ID(id));
            }
            rc = mgw_gateway_receive(&gw, id, frame, len, now);
            if (id >= MGW_ID_FILTERED_SAMPLE(n) && id < MGW_ID_FILTERED_SAMPLE(MGW_NUM_MODES)) {
                expect = 1;
            }
        } else if (kind == K_TICK) {
            rc = mgw_gateway_tick(&gw, now);
            CHECK(rc == MGW_CHANNEL_OK || rc == MGW_GATEWAY_ERR_SILENT || rc == MGW_GATEWAY_ERR_NO_STREAM ||
                  rc == MGW_GATEWAY_ERR_REQUEST);
        } else if (kind == K_BUS_OFF) {
            rc = mgw_gateway_bus_off(&gw, now);
            CHECK(rc == MGW_CHANNEL_OK && gw.out.n_frames == 0u && gw.out.n_rows == 0u);
        } else if (kind == K_BUS_FAILED) {
            rc = mgw_gateway_bus_failed(&gw);
            CHECK(rc == MGW_CHANNEL_OK && gw.out.n_frames == 0u && gw.out.n_rows == 0u && gw.out.n_marked == 0u);
        } else {
            rc = mgw_gateway_finish(&gw);
            CHECK(rc == MGW_CHANNEL_OK && gw.out.n_marked == 0u);
        }
        CHECK(rc == MGW_CHANNEL_OK || rc == MGW_CHANNEL_IGNORED || rc == MGW_GATEWAY_NOT_ROUTED ||
              is_startup_failure(rc));
        if (kind <= K_RANDOM) {
            CHECK(rc == MGW_CHANNEL_OK || rc == MGW_GATEWAY_NOT_ROUTED || rc == MGW_GATEWAY_ERR_REJECTED);
            CHECK(rc != MGW_GATEWAY_ERR_REJECTED || kind == K_ACK || kind == K_RANDOM);
        }
        if (is_startup_failure(rc)) {
            CHECK(was_starting && !failed); /* one failure, while the handshake runs */
            failed = 1;
        }
        check_failure(rc, n);
        if (gw.stats.configured) {
            CHECK(!gw.starting && gw.heartbeat_sent && gw.stats.heartbeats >= 1u && !failed);
        }
        if (!gcfg.configure) {
            CHECK(!gw.starting && gw.stats.heartbeats == 0u && gw.stats.configure_requests == 0u);
        }
        if (expect == 1 || expect == 2) {
            CHECK(rc == MGW_GATEWAY_NOT_ROUTED);
            same_state(n);
        } else if (expect == 3) {
            mgw_channel *c = &channels[mode];
            mgw_channel *b = &ch_before[mode];
            CHECK(rc == MGW_CHANNEL_OK);
            CHECK(c->stats.frames == b->stats.frames + 1u && c->stats.rejected_frames == b->stats.rejected_frames + 1u);
            CHECK(c->chk_crc.counters.wrong_crc == b->chk_crc.counters.wrong_crc + (bad_len ? 0u : 1u));
            b->stats.frames = c->stats.frames;
            b->stats.rejected_frames = c->stats.rejected_frames;
            memcpy(&b->chk_crc, &c->chk_crc, sizeof c->chk_crc);
            memcpy(&b->out, &c->out, sizeof c->out); /* the node points it at its buffers' free tail */
            same_state(n);
        } else if (expect == 4 || expect == 5 || expect == 6) {
            mgw_e2e_checker *c = expect == 4 ? &gw.crc_fd : expect == 5 ? &gw.crc_ack : &gw.crc_rescan;
            mgw_e2e_checker *b = expect == 4 ? &gw_before.crc_fd : expect == 5 ? &gw_before.crc_ack
                                                                               : &gw_before.crc_rescan;
            CHECK(rc == MGW_CHANNEL_OK);
            CHECK(gw.stats.rejected_frames == gw_before.stats.rejected_frames + 1u);
            CHECK(c->counters.wrong_crc == b->counters.wrong_crc + 1u);
            gw_before.stats.rejected_frames = gw.stats.rejected_frames;
            memcpy(b, c, sizeof *c);
            same_state(n);
        }
        check_output(n, was_starting, last_time, have_time);
    }
    return 0;
}
