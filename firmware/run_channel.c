/**
 * @file run_channel.c
 * @brief The gateway driver: each recorded frame sequence into the C gateway node
 *        (mgw_gateway, one mgw_channel per mode), as the Python node (gateway/node.py) feeds
 *        it, every output reported.
 *
 * Per sequence, a node of n_modes channels configured as GatewayNode configures them
 * (mgw_gateway_config_default without the start-up handshake; mgw_channel_config_default,
 * publish every estimate, ack_timeout 25, max_retries 3, max_bridge 64, stale after 1 s),
 * then its events in order (channel_vectors.h):
 *
 *   FRAME   a frame of a routed ID: mgw_gateway_receive;
 *   CHECK   the receive loop's periodic check: mgw_gateway_tick;
 *   FINISH  the end of stream: mgw_gateway_finish;
 *   BUSOFF  a controller bus-off: mgw_gateway_bus_off.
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
#include "mgw_gateway.h"
#include "report.h"

#include <string.h>

#ifndef FW_CH_MAX_MODES
#define FW_CH_MAX_MODES 2u /* the most modes a recorded sequence has */
#endif
#define FW_CH_MAX_BRIDGE 64u /* the Python node's max_bridge: same results */
#define FW_CH_ROWS MGW_GATEWAY_ROWS_PER_CALL(FW_CH_MAX_BRIDGE, FW_CH_MAX_MODES)
#define FW_CH_FRAMES MGW_GATEWAY_FRAMES_PER_CALL(FW_CH_MAX_BRIDGE, FW_CH_MAX_MODES)
#define FW_CH_TICKS 1000000u /* per second */

/* The node: static objects, as firmware would hold them. */
static mgw_gateway node;
static mgw_channel channels[FW_CH_MAX_MODES];
static mgw_channel_row rows[FW_CH_ROWS];
static mgw_channel_frame frames[FW_CH_FRAMES];
static uint32_t rows_out, frames_out;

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

/* The rows and frames of the node's last call (GatewayNode._after). */
static void collect(fw_emit_fn emit)
{
    const mgw_gateway_out *out = &node.out;
    uint32_t k;
    rpt_line l;
    for (k = 0u; k < out->n_rows; ++k) {
        const mgw_channel_row *r = &out->rows[k];
        rpt_begin(&l, "R");
        rpt_u32(&l, r->mode);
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
        const mgw_channel_frame *f = &out->frames[k];
        rpt_begin(&l, "F");
        rpt_u32(&l, f->mode);
        rpt_hex(&l, f->can_id, 3u);
        rpt_u32(&l, f->len);
        rpt_bytes(&l, f->data, f->len < 8u ? f->len : 8u);
        emit(rpt_end(&l));
    }
    rows_out += out->n_rows;
    frames_out += out->n_frames;
}

static void on_event(fw_emit_fn emit, const fw_ch_event *e)
{
    switch (e->kind) {
    case FW_CH_FRAME:
        (void)mgw_gateway_receive(&node, e->can_id, &fw_ch_bytes[e->data], e->len, e->tick);
        break;
    case FW_CH_CHECK:
        (void)mgw_gateway_tick(&node, e->tick);
        break;
    case FW_CH_FINISH:
        (void)mgw_gateway_finish(&node);
        break;
    case FW_CH_BUSOFF:
        (void)mgw_gateway_bus_off(&node, e->tick);
        break;
    default:
        return;
    }
    collect(emit);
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
    rpt_u32(&l, s->rescan_requests);
    rpt_u32(&l, s->rescans_kept);
    rpt_u32(&l, s->rescan_fallbacks);
    rpt_u32(&l, s->pending_unused);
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

/* One sequence; returns 0 when the node started and every event was applied. */
static int run_seq(fw_emit_fn emit, const fw_ch_seq *s)
{
    mgw_channel_config cfgs[FW_CH_MAX_MODES];
    mgw_gateway_config gcfg;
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
    for (m = 0u; m < s->n_modes; ++m) {
        /* gateway/channel.py: the mode settings, the defaults, the node's edits */
        const fw_ch_mode *c = &s->modes[m];
        mgw_mode_config mode_cfg;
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
        mode_cfg.rescan = 1; /* as TrackerConfig; unused: the channels are fed filtered samples */
        mgw_channel_config_default(&cfgs[m], &mode_cfg, (uint8_t)m);
        cfgs[m].publish = 1u;
        cfgs[m].publish_every = 1u;
        cfgs[m].ack_timeout = 25u;
        cfgs[m].max_retries = 3u;
        cfgs[m].max_bridge = FW_CH_MAX_BRIDGE;
        cfgs[m].stale_after = 1u * FW_CH_TICKS;
    }
    mgw_gateway_config_default(&gcfg, s->n_modes);
    gcfg.configure = 0u; /* the recorded streams need no start-up handshake */
    rc = mgw_gateway_init(&node, &gcfg, channels, cfgs, rows, FW_CH_ROWS, frames, FW_CH_FRAMES);
    if (rc != MGW_CHANNEL_OK) {
        emit_error(emit, s->name, "init", rc);
        return 1;
    }
    rows_out = 0u;
    frames_out = 0u;
    for (i = 0u; i < s->n_events; ++i) {
        on_event(emit, &s->events[i]);
    }
    for (m = 0u; m < node.cfg.n_modes; ++m) {
        emit_counters(emit, m);
    }
    rpt_begin(&l, "NODE");
    rpt_u32(&l, node.crc_fd.counters.wrong_crc);
    rpt_u32(&l, node.crc_ack.counters.wrong_crc);
    emit(rpt_end(&l));
    rpt_begin(&l, "END");
    rpt_str(&l, s->name);
    rpt_u32(&l, rows_out);
    rpt_u32(&l, frames_out);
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
