/**
 * @file run_channel.c
 * @brief The channel driver: each recorded frame sequence into one mgw_channel per mode, as
 *        the Python gateway node (gateway/node.py) runs them, every output reported.
 *
 * Per sequence, a node of n_modes channels configured as GatewayNode configures them
 * (mgw_channel_config_default, publish every estimate, ack_timeout 25, max_retries 3,
 * max_bridge 64, stale after 1 s, one RequestId counter shared by the channels), then its
 * events in order (channel_vectors.h):
 *
 *   FRAME   FilteredSample_Mxx (0x200 + mode, mode < n_modes): mgw_channel_filtered;
 *           FilteredSampleFD (0x210, 64 bytes) and TuneAck (0x081, 8 bytes): unpacked, a wrong
 *           CRC counted at node level, otherwise to the channel of the mode in the payload
 *           (none: the frame is not the channels'), as GatewayNode._routed;
 *   CHECK   for each mode in turn: if mgw_channel_stale_due, mgw_channel_mark_stale(publish),
 *           then every channel's mgw_channel_poll (GatewayNode.check_stale, _mark_stale);
 *   FINISH  mgw_channel_finish of every channel, in mode order;
 *   BUSOFF  every mode that has had samples and is not stale: mgw_channel_mark_stale(0) and
 *           the polls (GatewayNode._on_controller_error).
 * After every call the rows and frames it produced are printed, in order.
 *
 * Output lines (fields separated by one space; reals are hex bit patterns, see report.h):
 *
 *     MGW-CH 1 <bits of mgw_real: 32 | 64>
 *     SIZES <sizeof(mgw_channel)> <sizeof(mgw_channel_row)> <sizeof(mgw_channel_frame)>
 *           <max_bridge> <rows buffer> <frames buffer>
 *     SEQ <name> <modes> <events> <FNV-1a 32 of the events, hex>
 *     R <mode> <index, hex> <time_index, hex> <freq_hz> <damping> <freq_sigma_hz>
 *       <damping_sigma> <wavelet_freq_hz> <status, hex>
 *     F <mode> <can_id, hex> <len> <data bytes, hex>
 *     ST <mode> <the 17 mgw_channel_stats counters, decimal, in declaration order>
 *     E2E <mode> <ok repeated ok_some_lost wrong_sequence wrong_crc no_new_data lost>
 *     NODE <wrong_crc of the node's FD checker> <wrong_crc of its TuneAck checker>
 *     END <name> <rows> <frames>
 *     ERROR <name> <what> [<negated return code>]
 *     DONE <failed sequences>
 *
 * SEQ ... END repeats once per sequence; R and F as the calls produce them, then ST and E2E
 * once per mode.
 */
#include "run_channel.h"

#include "channel_vectors.h"
#include "mgw_channel.h"
#include "report.h"

#include <string.h>

#ifndef FW_CH_MAX_MODES
#define FW_CH_MAX_MODES 2u /* the most modes a recorded sequence has */
#endif
#define FW_CH_MAX_BRIDGE 64u /* the Python node's max_bridge: same results */
#define FW_CH_ROWS MGW_CHANNEL_ROWS_PER_CALL(FW_CH_MAX_BRIDGE)
#define FW_CH_FRAMES MGW_CHANNEL_FRAMES_PER_CALL(FW_CH_MAX_BRIDGE)
#define FW_CH_ID_FILTERED 0x200u
#define FW_CH_ID_FD 0x210u
#define FW_CH_ID_ACK 0x081u
#define FW_CH_TICKS 1000000u /* per second */

/* The node: static objects, as firmware would hold them. The channels' calls are sequential,
   so one pair of output buffers serves all of them. */
static mgw_channel channels[FW_CH_MAX_MODES];
static mgw_channel_row rows[FW_CH_ROWS];
static mgw_channel_frame frames[FW_CH_FRAMES];

typedef struct {
    uint32_t n;                      /* channels */
    uint8_t request_ids;             /* the RequestId counter of all channels */
    mgw_e2e_checker crc_fd, crc_ack; /* FD and TuneAck frames with a wrong CRC (no mode) */
    mgw_filtered_sample_fd fd;       /* unpack buffers, kept between frames as the node's */
    mgw_tune_ack ack;
    uint8_t counter;
    uint32_t rows_out, frames_out;
} fw_node;

static fw_node node;

static void rpt_u64(rpt_line *l, uint64_t v)
{
    char digits[21];
    unsigned n = 0u;
    do {
        digits[n++] = (char)('0' + (int)(v % 10u));
        v /= 10u;
    } while (v != 0u);
    {
        char word[21];
        unsigned i;
        for (i = 0u; i < n; ++i) {
            word[i] = digits[n - 1u - i];
        }
        word[n] = '\0';
        rpt_str(l, word);
    }
}

static void emit_error(fw_emit_fn emit, const char *name, const char *what, int rc)
{
    rpt_line l;
    rpt_begin(&l, "ERROR");
    rpt_str(&l, name);
    rpt_str(&l, what);
    if (rc < 0) {
        rpt_u32(&l, (uint32_t)-rc);
    }
    emit(rpt_end(&l));
}

/* FNV-1a over tick (4 bytes LE), ID (2 LE), kind, length, data of every event. */
static uint32_t fnv_byte(uint32_t h, uint32_t byte)
{
    return (h ^ (byte & 0xFFu)) * 16777619u;
}

static uint32_t seq_checksum(const fw_ch_seq *s)
{
    uint32_t h = 2166136261u, i, k;
    for (i = 0u; i < s->n_events; ++i) {
        const fw_ch_event *e = &s->events[i];
        for (k = 0u; k < 4u; ++k) {
            h = fnv_byte(h, e->tick >> (8u * k));
        }
        h = fnv_byte(h, e->can_id);
        h = fnv_byte(h, (uint32_t)e->can_id >> 8);
        h = fnv_byte(h, e->kind);
        h = fnv_byte(h, e->len);
        for (k = 0u; k < e->len; ++k) {
            h = fnv_byte(h, fw_ch_bytes[e->data + k]);
        }
    }
    return h;
}

/* The rows and frames of the channel's last call (GatewayNode._collect). */
static void collect(fw_emit_fn emit, uint32_t mode)
{
    const mgw_channel_out *out = &channels[mode].out;
    uint32_t k, b;
    rpt_line l;
    for (k = 0u; k < out->n_rows; ++k) {
        const mgw_channel_row *r = &out->rows[k];
        rpt_begin(&l, "R");
        rpt_u32(&l, mode);
        rpt_hex(&l, (uint64_t)r->index, 16u);
        rpt_hex(&l, (uint64_t)r->time_index, 16u);
        rpt_real(&l, r->est.freq_hz);
        rpt_real(&l, r->est.damping);
        rpt_real(&l, r->est.freq_sigma_hz);
        rpt_real(&l, r->est.damping_sigma);
        rpt_real(&l, r->est.wavelet_freq_hz);
        rpt_hex(&l, r->est.status, 8u);
        emit(rpt_end(&l));
    }
    for (k = 0u; k < out->n_frames; ++k) {
        static const char hex[] = "0123456789abcdef";
        const mgw_channel_frame *f = &out->frames[k];
        char word[2u * 8u + 1u];
        for (b = 0u; b < f->len && b < 8u; ++b) {
            word[2u * b] = hex[f->data[b] >> 4];
            word[2u * b + 1u] = hex[f->data[b] & 0xFu];
        }
        word[2u * b] = '\0';
        rpt_begin(&l, "F");
        rpt_u32(&l, mode);
        rpt_hex(&l, f->can_id, 3u);
        rpt_u32(&l, f->len);
        rpt_str(&l, word);
        emit(rpt_end(&l));
    }
    node.rows_out += out->n_rows;
    node.frames_out += out->n_frames;
}

static void poll_all(uint32_t now)
{
    uint32_t m;
    for (m = 0u; m < node.n; ++m) {
        mgw_channel_poll(&channels[m], now);
    }
}

static void mark_stale(fw_emit_fn emit, uint32_t mode, int publish, uint32_t now)
{
    (void)mgw_channel_mark_stale(&channels[mode], publish);
    collect(emit, mode);
    poll_all(now);
}

/* GatewayNode.handle / _routed for a frame of a routed ID. */
static void on_frame(fw_emit_fn emit, const fw_ch_event *e)
{
    const uint8_t *data = &fw_ch_bytes[e->data];
    uint32_t id = e->can_id;
    int st;
    if (id >= FW_CH_ID_FILTERED && id < FW_CH_ID_FILTERED + node.n) {
        uint32_t mode = id - FW_CH_ID_FILTERED;
        (void)mgw_channel_filtered(&channels[mode], data, e->len, e->tick);
        collect(emit, mode);
    } else if (id == FW_CH_ID_FD) {
        if (e->len != 64u) {
            return; /* the node's Decoder counts it */
        }
        st = mgw_unpack_filtered_sample_fd(data, 64u, &node.fd, &node.counter);
        if (st == MGW_FRAME_WRONG_CRC) {
            (void)mgw_e2e_record_wrong_crc(&node.crc_fd);
            return;
        }
        if (node.fd.mode >= node.n) {
            return;
        }
        (void)mgw_channel_filtered_fd(&channels[node.fd.mode], &node.fd, node.counter, st, e->tick);
        collect(emit, node.fd.mode);
    } else if (id == FW_CH_ID_ACK) {
        if (e->len != 8u) {
            return;
        }
        st = mgw_unpack_tune_ack(data, 8u, &node.ack, &node.counter);
        if (st == MGW_FRAME_WRONG_CRC) {
            (void)mgw_e2e_record_wrong_crc(&node.crc_ack);
            return;
        }
        if (node.ack.mode >= node.n) {
            return;
        }
        (void)mgw_channel_ack(&channels[node.ack.mode], &node.ack, node.counter, st, e->tick);
        collect(emit, node.ack.mode);
    }
}

static void on_event(fw_emit_fn emit, const fw_ch_event *e)
{
    uint32_t m;
    switch (e->kind) {
    case FW_CH_FRAME:
        on_frame(emit, e);
        break;
    case FW_CH_CHECK:
        for (m = 0u; m < node.n; ++m) {
            if (mgw_channel_stale_due(&channels[m], e->tick)) {
                mark_stale(emit, m, 1, e->tick);
            }
        }
        break;
    case FW_CH_FINISH:
        for (m = 0u; m < node.n; ++m) {
            (void)mgw_channel_finish(&channels[m]);
            collect(emit, m);
        }
        break;
    case FW_CH_BUSOFF:
        for (m = 0u; m < node.n; ++m) {
            if (!channels[m].stale && channels[m].have_rx) {
                mark_stale(emit, m, 0, e->tick);
            }
        }
        break;
    default:
        break;
    }
}

static void emit_counters(fw_emit_fn emit, uint32_t mode)
{
    const mgw_channel_stats *s = &channels[mode].stats;
    mgw_e2e_counters t;
    rpt_line l;
    rpt_begin(&l, "ST");
    rpt_u32(&l, mode);
    rpt_u64(&l, s->frames);
    rpt_u64(&l, s->rejected_frames);
    rpt_u64(&l, s->estimates);
    rpt_u64(&l, s->published);
    rpt_u32(&l, s->retunes);
    rpt_u32(&l, s->tune_requests);
    rpt_u32(&l, s->tune_retries);
    rpt_u32(&l, s->tunes_abandoned);
    rpt_u32(&l, s->transitions_lost);
    rpt_u32(&l, s->samples_bridged);
    rpt_u32(&l, s->gaps);
    rpt_u32(&l, s->late_samples);
    rpt_u32(&l, s->resyncs);
    rpt_u32(&l, s->stale_events);
    rpt_u32(&l, s->nonfinite);
    rpt_u32(&l, s->frames_sent);
    rpt_u32(&l, s->pack_failures);
    emit(rpt_end(&l));
    mgw_channel_e2e_totals(&channels[mode], &t);
    rpt_begin(&l, "E2E");
    rpt_u32(&l, mode);
    rpt_u32(&l, t.ok);
    rpt_u32(&l, t.repeated);
    rpt_u32(&l, t.ok_some_lost);
    rpt_u32(&l, t.wrong_sequence);
    rpt_u32(&l, t.wrong_crc);
    rpt_u32(&l, t.no_new_data);
    rpt_u32(&l, t.lost);
    emit(rpt_end(&l));
}

/* One sequence; returns 0 when every channel started and every event was applied. */
static int run_seq(fw_emit_fn emit, const fw_ch_seq *s)
{
    uint32_t m, i;
    rpt_line l;
    int rc;

    rpt_begin(&l, "SEQ");
    rpt_str(&l, s->name);
    rpt_u32(&l, s->n_modes);
    rpt_u32(&l, s->n_events);
    rpt_hex(&l, seq_checksum(s), 8u);
    emit(rpt_end(&l));
    if (s->n_modes < 1u || s->n_modes > FW_CH_MAX_MODES) {
        emit_error(emit, s->name, "modes", 0);
        return 1;
    }
    memset(&node, 0, sizeof node);
    node.n = s->n_modes;
    node.request_ids = 1u;
    if (mgw_e2e_init(&node.crc_fd, (uint16_t)(0x5000u + FW_CH_ID_FD), MGW_E2E_P05, 1u, 0u) != MGW_FRAME_OK ||
        mgw_e2e_init(&node.crc_ack, (uint16_t)(0x5000u + FW_CH_ID_ACK), MGW_E2E_P11, 1u, 0u) != MGW_FRAME_OK) {
        emit_error(emit, s->name, "e2e-init", 0);
        return 1;
    }
    for (m = 0u; m < node.n; ++m) {
        /* gateway/channel.py: the mode settings, the defaults, the node's edits */
        const fw_ch_mode *c = &s->modes[m];
        mgw_mode_config mode_cfg;
        mgw_channel_config cfg;
        memset(&mode_cfg, 0, sizeof mode_cfg);
        mode_cfg.fs = s->fs;
        mode_cfg.f0 = c->f0;
        mode_cfg.cycles = c->cycles;
        mode_cfg.memory_s = c->memory_s;
        mode_cfg.tolerance = c->tolerance;
        mode_cfg.min_retune_s = c->min_retune_s;
        mode_cfg.samples_per_period = c->samples_per_period;
        mode_cfg.estimator = c->estimator;
        mode_cfg.adapt = c->adapt;
        mgw_channel_config_default(&cfg, &mode_cfg, (uint8_t)m);
        cfg.publish = 1u;
        cfg.publish_every = 1u;
        cfg.ack_timeout = 25u;
        cfg.max_retries = 3u;
        cfg.max_bridge = FW_CH_MAX_BRIDGE;
        cfg.stale_after = 1u * FW_CH_TICKS;
        cfg.request_ids = &node.request_ids;
        rc = mgw_channel_init(&channels[m], &cfg, rows, FW_CH_ROWS, frames, FW_CH_FRAMES);
        if (rc != MGW_CHANNEL_OK) {
            emit_error(emit, s->name, "init", rc);
            return 1;
        }
    }
    for (i = 0u; i < s->n_events; ++i) {
        on_event(emit, &s->events[i]);
    }
    for (m = 0u; m < node.n; ++m) {
        emit_counters(emit, m);
    }
    rpt_begin(&l, "NODE");
    rpt_u32(&l, node.crc_fd.counters.wrong_crc);
    rpt_u32(&l, node.crc_ack.counters.wrong_crc);
    emit(rpt_end(&l));
    rpt_begin(&l, "END");
    rpt_str(&l, s->name);
    rpt_u32(&l, node.rows_out);
    rpt_u32(&l, node.frames_out);
    emit(rpt_end(&l));
    return 0;
}

uint32_t fw_run_channel(fw_emit_fn emit, const char *only)
{
    uint32_t k, ran = 0u, failed = 0u;
    rpt_line l;

    rpt_begin(&l, "MGW-CH");
    rpt_u32(&l, 1u);
    rpt_u32(&l, (uint32_t)(8u * sizeof(mgw_real)));
    emit(rpt_end(&l));
    rpt_begin(&l, "SIZES");
    rpt_u32(&l, (uint32_t)sizeof(mgw_channel));
    rpt_u32(&l, (uint32_t)sizeof(mgw_channel_row));
    rpt_u32(&l, (uint32_t)sizeof(mgw_channel_frame));
    rpt_u32(&l, FW_CH_MAX_BRIDGE);
    rpt_u32(&l, FW_CH_ROWS);
    rpt_u32(&l, FW_CH_FRAMES);
    emit(rpt_end(&l));
    for (k = 0u; k < fw_ch_seq_count; ++k) {
        if (only == NULL || strcmp(only, fw_ch_seqs[k].name) == 0) {
            failed += (uint32_t)run_seq(emit, &fw_ch_seqs[k]);
            ++ran;
        }
    }
    if (ran == 0u) {
        emit_error(emit, (only != NULL) ? only : "-", "no-such-sequence", 0);
        ++failed;
    }
    rpt_begin(&l, "DONE");
    rpt_u32(&l, failed);
    emit(rpt_end(&l));
    return failed;
}
