/**
 * @file mgw_gateway.c
 * @brief The gateway node (see mgw_gateway.h): routing to the channels, the start-up
 *        handshake, Heartbeat_GATEWAY, stale ticks.
 */
#include "mgw_gateway.h"

#include <string.h>

#define TICKS_PER_SECOND 1000000u

/* ----------------------------------------------------------------------------- helpers */

/** Whether @p now is at or after @p when (clock readings less than 2^31 ticks apart). */
static int reached(uint32_t now, uint32_t when)
{
    return (uint32_t)(now - when) < 0x80000000u;
}

static void begin_call(mgw_gateway *gw)
{
    gw->out.n_rows = 0u;
    gw->out.n_frames = 0u;
    gw->out.n_marked = 0u;
    gw->out.n_flutter = 0u;
}

/** The flutter monitor's updates of its last call: to the caller, and as frames. */
static void flutter_out(mgw_gateway *gw)
{
    uint32_t k;
    for (k = 0u; k < gw->flutter.n_out && gw->out.n_flutter < MGW_MONITOR_MAX_OUT; ++k) {
        const mgw_flutter_update *u = &gw->flutter.out[k];
        mgw_flutter_report r;
        mgw_channel_frame *fw = &gw->out.frames[gw->out.n_frames];
        r.margin = u->margin;
        r.margin_sigma = u->margin_sigma;
        r.speed = u->speed;
        r.speed_lo = u->speed_lo;
        r.speed_hi = u->speed_hi;
        r.method = u->method;
        r.level = u->level;
        gw->out.flutter[gw->out.n_flutter++] = *u;
        gw->stats.flutter_updates++;
        if (gw->out.n_frames + 2u > gw->out.frames_cap ||
            mgw_pack_flutter_report(&r, gw->counter_fw, gw->counter_fm, fw->data, (fw + 1)->data) < 0) {
            continue; /* not reached: the buffers are sized for it, the monitor's values fit */
        }
        fw->can_id = (uint16_t)MGW_ID_FLUTTER_WARNING;
        (fw + 1)->can_id = (uint16_t)MGW_ID_FLUTTER_MARGIN;
        fw->len = (fw + 1)->len = 8u;
        fw->mode = (fw + 1)->mode = (uint8_t)MGW_FRAME_NO_MODE;
        gw->out.n_frames += 2u;
        gw->stats.flutter_frames += 2u;
        gw->counter_fw = (uint8_t)((gw->counter_fw + 1u) % MGW_P11_COUNTER_MODULUS);
        gw->counter_fm = (uint8_t)((gw->counter_fm + 1u) % MGW_P11_COUNTER_MODULUS);
    }
}

/** Rows [first, first + n) of the node's output to the flutter monitor (those of its pair). */
static void flutter_rows(mgw_gateway *gw, uint32_t first, uint32_t n)
{
    uint32_t k, j;
    for (k = first; k < first + n; ++k) {
        const mgw_channel_row *row = &gw->out.rows[k];
        if (!gw->have_rows || row->time_index > gw->last_time_index) {
            gw->last_time_index = row->time_index;
            gw->have_rows = 1u;
        }
        if (!gw->cfg.flutter) {
            continue;
        }
        for (j = 0u; j < 2u; ++j) {
            if (row->mode == gw->cfg.flutter_pair[j]) {
                mgw_flutter_mode m;
                int valid = (row->est.status & MGW_ST_INVALID_MASK) == 0u;
                m.freq_hz = row->est.freq_hz;
                m.damping = row->est.damping;
                m.var_f = row->est.freq_sigma_hz * row->est.freq_sigma_hz;
                m.var_z = row->est.damping_sigma * row->est.damping_sigma;
                m.cov_fz = MGW_C(0.0);
                (void)mgw_flutter_monitor_estimate(&gw->flutter, j, (mgw_real)row->time_index / gw->fs,
                                                   valid ? &m : NULL);
                flutter_out(gw);
            }
        }
    }
}

/** Point the channel's output at the free tail of the node's buffers (before its call). */
static mgw_channel *use(mgw_gateway *gw, uint32_t mode)
{
    mgw_channel *ch = &gw->channels[mode];
    ch->out.rows = gw->out.rows + gw->out.n_rows;
    ch->out.frames = gw->out.frames + gw->out.n_frames;
    ch->out.rows_cap = gw->out.rows_cap - gw->out.n_rows;
    ch->out.frames_cap = gw->out.frames_cap - gw->out.n_frames;
    return ch;
}

/** Take what the channel's call produced into the node's output (after its call). */
static void took(mgw_gateway *gw, const mgw_channel *ch)
{
    uint32_t first = gw->out.n_rows;
    gw->out.n_rows += ch->out.n_rows;
    gw->out.n_frames += ch->out.n_frames;
    flutter_rows(gw, first, ch->out.n_rows);
}

/** Channels of the node: one per mode, and the pair estimator's two. */
static uint32_t n_channels(const mgw_gateway_config *cfg)
{
    return cfg->n_modes + (cfg->pair ? 2u : 0u);
}

static uint32_t all_modes(const mgw_gateway *gw)
{
    return gw->cfg.n_modes >= 32u ? 0xFFFFFFFFu : (1u << gw->cfg.n_modes) - 1u;
}

static void send_heartbeat(mgw_gateway *gw)
{
    mgw_heartbeat hb;
    uint32_t m, sent = gw->stats.heartbeats;
    mgw_channel_frame *f;
    for (m = 0u; m < n_channels(&gw->cfg); ++m) {
        sent += gw->channels[m].stats.frames_sent;
    }
    hb.frames_sent = sent + gw->stats.flutter_frames;
    hb.e2e_errors = mgw_gateway_error_count(gw);
    hb.node = (uint8_t)MGW_NODE_GATEWAY;
    hb.end_of_stream = 0u;
    f = &gw->out.frames[gw->out.n_frames];
    if (mgw_pack_heartbeat(&hb, gw->counter_hb, f->data) < 0) {
        return; /* not reached: every field fits */
    }
    f->can_id = (uint16_t)MGW_ID_HEARTBEAT(MGW_NODE_GATEWAY);
    f->len = 8u;
    f->mode = (uint8_t)MGW_FRAME_NO_MODE;
    gw->out.n_frames++;
    gw->counter_hb = (uint8_t)((gw->counter_hb + 1u) % MGW_P11_COUNTER_MODULUS);
    gw->stats.heartbeats++;
}

/** The start-up handshake is complete once every mode answered and the stream started. */
static void maybe_configured(mgw_gateway *gw)
{
    if (gw->starting && gw->heartbeat_sent && gw->streaming) {
        gw->stats.configured = 1u;
        gw->starting = 0u;
    }
}

static int send_startup_request(mgw_gateway *gw, uint32_t mode)
{
    mgw_channel *ch = use(gw, mode);
    if (mgw_channel_configure(ch) != MGW_CHANNEL_OK) {
        gw->fail_mode = (int)mode;
        return MGW_GATEWAY_ERR_REQUEST;
    }
    took(gw, ch);
    gw->stats.configure_requests++;
    return MGW_CHANNEL_OK;
}

/** A TuneAck that a channel accepted as new intact data, during the start-up handshake. */
static int on_startup_ack(mgw_gateway *gw, const mgw_tune_ack *ack, uint32_t now)
{
    uint32_t bit = 1u << ack->mode;
    if (ack->request_id != MGW_CHANNEL_STARTUP_REQUEST_ID || gw->heartbeat_sent || (gw->acked & bit) != 0u) {
        return MGW_CHANNEL_OK;
    }
    if (ack->ack_status == MGW_ACK_REJECTED_BUSY) {
        return MGW_CHANNEL_OK; /* in a transition: the next resend asks again (none to a mode
                                  that streams on the node's own retune: mgw_gateway_tick) */
    }
    if (ack->ack_status != MGW_ACK_APPLIED) {
        gw->fail_mode = (int)ack->mode;
        gw->fail_status = ack->ack_status;
        gw->starting = 0u;
        return MGW_GATEWAY_ERR_REJECTED;
    }
    gw->acked |= bit;
    if (gw->acked == all_modes(gw)) {
        send_heartbeat(gw); /* configuration complete: the accelerator may stream */
        gw->heartbeat_sent = 1u;
        gw->next_send = now + gw->cfg.heartbeat_repeat;
        gw->deadline = now + gw->cfg.configure_timeout;
        maybe_configured(gw);
    }
    return MGW_CHANNEL_OK;
}

static void mark_stale(mgw_gateway *gw, uint32_t mode, int publish, uint32_t now)
{
    mgw_channel *ch = use(gw, mode);
    uint32_t m;
    (void)mgw_channel_mark_stale(ch, publish);
    took(gw, ch);
    gw->out.n_marked++;
    for (m = 0u; m < gw->cfg.n_modes; ++m) {
        mgw_channel_poll(&gw->channels[m], now);
    }
}

/** A FlightCondition frame: its airspeed to the flutter monitor when it is new intact data. */
static int on_flight_condition(mgw_gateway *gw, const uint8_t *data, size_t len, uint32_t now)
{
    mgw_flight_condition fc;
    uint8_t counter = 0u, lost = 0u;
    int st, e2e;
    int64_t index;
    if (len != 8u) {
        return MGW_GATEWAY_NOT_ROUTED;
    }
    st = mgw_unpack_flight_condition(data, 8u, &fc, &counter);
    if (st == MGW_FRAME_WRONG_CRC) {
        (void)mgw_e2e_record_wrong_crc(&gw->chk_fc);
        gw->stats.rejected_frames++;
        return MGW_CHANNEL_OK;
    }
    e2e = mgw_e2e_check_counter(&gw->chk_fc, counter, now, &lost);
    if (st != MGW_FRAME_OK || !mgw_e2e_new_data(e2e)) {
        gw->stats.rejected_frames++;
        return MGW_CHANNEL_OK;
    }
    /* unwrapped to the nearest of the previous index (32-bit SampleIndex) */
    if (gw->have_fc) {
        uint32_t delta = fc.sample_index - (uint32_t)gw->fc_index;
        index = gw->fc_index + (int64_t)delta - (delta >= 0x80000000u ? (int64_t)0x100000000 : 0);
    } else {
        index = (int64_t)fc.sample_index;
    }
    gw->fc_index = index;
    gw->have_fc = 1u;
    gw->stats.airspeeds++;
    (void)mgw_flutter_monitor_airspeed(&gw->flutter, (mgw_real)index / gw->fs, fc.airspeed);
    flutter_out(gw);
    return MGW_CHANNEL_OK;
}

/** Raw samples [x, x + n) to the pair estimator: its estimates out through the pair's two
 *  channels (rows, frames, the flutter monitor). */
static void pair_samples(mgw_gateway *gw, const mgw_real *x, uint32_t n)
{
    mgw_pair_estimate est[MGW_GATEWAY_PAIR_SAMPLES + 1u];
    size_t used = 0u, k, made;
    uint32_t j;
    made = mgw_pair_process(&gw->pair, x, n, est, MGW_GATEWAY_PAIR_SAMPLES + 1u, &used);
    gw->stats.raw_samples += (uint32_t)used;
    for (k = 0u; k < made; ++k) {
        for (j = 0u; j < 2u; ++j) {
            mgw_channel *ch = use(gw, gw->cfg.n_modes + j);
            mgw_estimate e;
            e.index = est[k].index + (uint64_t)gw->raw_base;
            e.freq_hz = est[k].freq_hz[j];
            e.damping = est[k].damping[j];
            e.freq_sigma_hz = est[k].freq_sigma_hz[j];
            e.damping_sigma = est[k].damping_sigma[j];
            e.wavelet_freq_hz = MGW_C(0.0); /* no wavelet filter */
            e.status = est[k].status[j];
            (void)mgw_channel_estimate(ch, &e);
            took(gw, ch);
        }
    }
}

/** A RawSample or RawSampleFD frame: its samples, in index order, to the pair estimator. */
static int on_raw(mgw_gateway *gw, uint32_t can_id, const uint8_t *data, size_t len, uint32_t now)
{
    mgw_real x[MGW_GATEWAY_PAIR_SAMPLES];
    mgw_raw_sample_fd fd;
    mgw_raw_sample rs;
    uint8_t counter = 0u, lost = 0u, count;
    int st, e2e;
    int64_t first, gap;
    uint32_t k, n = 0u, bits;
    mgw_e2e_checker *chk = can_id == MGW_ID_RAW_SAMPLE ? &gw->chk_raw : &gw->chk_raw_fd;
    if (len != (can_id == MGW_ID_RAW_SAMPLE ? 8u : 64u)) {
        return MGW_GATEWAY_NOT_ROUTED;
    }
    if (can_id == MGW_ID_RAW_SAMPLE) {
        st = mgw_unpack_raw_sample(data, 8u, &rs, &counter);
        fd.first_index = rs.sample_index;
        fd.samples[0] = rs.value;
        fd.count = 1u;
        bits = 20u;
    } else {
        st = mgw_unpack_raw_sample_fd(data, 64u, &fd, &counter);
        bits = 32u;
    }
    if (st == MGW_FRAME_WRONG_CRC) {
        (void)mgw_e2e_record_wrong_crc(chk);
        gw->stats.rejected_frames++;
        return MGW_CHANNEL_OK;
    }
    e2e = mgw_e2e_check_counter(chk, counter, now, &lost);
    if (st != MGW_FRAME_OK || !mgw_e2e_new_data(e2e)) {
        gw->stats.rejected_frames++;
        return MGW_CHANNEL_OK;
    }
    count = fd.count;
    if (gw->cfg.acquire && !gw->stats.acquired) { /* the pair's channels come with the scan */
        gw->stats.raw_early += count;
        return MGW_CHANNEL_OK;
    }
    /* unwrapped to the nearest of the next index expected */
    {
        uint32_t mask = bits == 32u ? 0xFFFFFFFFu : (1u << bits) - 1u;
        uint32_t half = bits == 32u ? 0x80000000u : 1u << (bits - 1u);
        uint32_t delta = (fd.first_index - (uint32_t)gw->raw_next) & mask;
        first = gw->have_raw ? gw->raw_next + (int64_t)delta - (delta >= half ? (int64_t)mask + 1 : 0)
                             : (int64_t)fd.first_index;
    }
    if (!gw->have_raw) {
        gw->have_raw = 1u;
        gw->raw_next = first;
        gw->raw_base = first;
    }
    gap = first - gw->raw_next;
    k = 0u;
    if (gap < 0) { /* late or repeated samples: only those beyond the newest go on */
        if (-gap >= (int64_t)count) {
            gw->stats.raw_late += count;
            return MGW_CHANNEL_OK;
        }
        k = (uint32_t)(-gap);
        gw->stats.raw_late += k;
    } else if (gap > (int64_t)MGW_GATEWAY_PAIR_MAX_GAP) { /* too long to bridge: start afresh */
        (void)mgw_pair_init(&gw->pair, &gw->cfg.pair_cfg); /* accepted at mgw_gateway_init */
        gw->raw_base = first;
        gw->stats.raw_restarts++;
    } else if (gap > 0) {
        gw->stats.raw_gaps++;
        for (; n < (uint32_t)gap; ++n) {
            x[n] = (mgw_real)NAN;
        }
    }
    for (; k < count; ++k) {
        x[n++] = (mgw_real)fd.samples[k];
    }
    gw->raw_next = first + (int64_t)count;
    pair_samples(gw, x, n);
    return MGW_CHANNEL_OK;
}

static int begin_configure(mgw_gateway *gw, uint32_t now);

/** The scanner's request of its last call, if it made one, as a frame to send. */
static void scan_request_out(mgw_gateway *gw)
{
    mgw_channel_frame *f;
    if (!gw->scanner->send || gw->out.n_frames >= gw->out.frames_cap) {
        return;
    }
    f = &gw->out.frames[gw->out.n_frames++];
    memcpy(f->data, gw->scanner->request, 8u);
    f->can_id = (uint16_t)MGW_ID_SCAN_REQUEST;
    f->len = 8u;
    f->mode = (uint8_t)MGW_FRAME_NO_MODE;
}

/** On the grid of @p step (the TuneRequest's), as the channel rounds a retune. */
static mgw_real on_grid(mgw_real x, double step)
{
    return (mgw_real)(rint((double)x / step) * step);
}

/** The two strongest of the modes kept (mgw_scan_choose's) as the pair's frequencies, lower
 *  first, their peaks in pair_peak; 0 if fewer than two are kept. */
static int strongest_two(const mgw_scan_peak *peaks, uint32_t n_peaks, mgw_pair_config *pc, uint16_t pair_peak[2])
{
    uint32_t k;
    int a = -1, b = -1; /* the strongest, the second (equals: the lower bin first) */
    for (k = 0u; k < n_peaks; ++k) {
        if (peaks[k].line || !peaks[k].chosen) {
            continue;
        }
        if (a < 0 || peaks[k].power > peaks[a].power) {
            b = a;
            a = (int)k;
        } else if (b < 0 || peaks[k].power > peaks[b].power) {
            b = (int)k;
        }
    }
    if (b < 0) {
        return 0;
    }
    if (peaks[b].freq_hz < peaks[a].freq_hz) {
        int t = a;
        a = b;
        b = t;
    }
    pc->f_lo = peaks[a].freq_hz;
    pc->f_hi = peaks[b].freq_hz;
    pair_peak[0] = (uint16_t)a;
    pair_peak[1] = (uint16_t)b;
    return 1;
}

/** The scan is complete: its modes become the channels (file doc), then the start-up
 *  handshake begins. */
static int configure_from_scan(mgw_gateway *gw, uint32_t now)
{
    mgw_scanner *sc = gw->scanner;
    const mgw_line *harmonics = sc->lines + sc->n_mode_lines;
    uint32_t k, m = 0u, n, n_harmonics = sc->n_peaks - sc->n_mode_lines;
    /* the most cycles a TuneRequest carries: the largest step on the grid that is, as this
       build's real holds it, at most the field's maximum (65.535 in double; in float 65.535f
       is above it, so 65.534); the template's own cycles are sent as they are */
    mgw_real top = on_grid((mgw_real)MGW_CYCLES_MAX, MGW_CYCLES_SCALE);
    int capped = gw->cfg.separate && !((double)gw->template_cfg.mode_cfg.cycles > MGW_CYCLES_MAX);
    if ((double)top > MGW_CYCLES_MAX) {
        top = on_grid((mgw_real)(MGW_CYCLES_MAX - MGW_CYCLES_SCALE), MGW_CYCLES_SCALE);
    }
    gw->acquiring = 0u;
    n = mgw_scan_choose(sc->peaks, sc->n_peaks, gw->max_modes);
    if (n == 0u) {
        return MGW_GATEWAY_ERR_NO_MODES;
    }
    /* a flutter pair by index: the scan's modes (the pair's channels: flutter_on_pair) */
    if (gw->cfg.flutter && !gw->cfg.flutter_on_pair && (gw->cfg.flutter_pair[0] >= n || gw->cfg.flutter_pair[1] >= n)) {
        return MGW_GATEWAY_ERR_FEW_MODES;
    }
    if (gw->cfg.pair && gw->cfg.pair_from_scan &&
        !strongest_two(sc->peaks, sc->n_peaks, &gw->cfg.pair_cfg, gw->pair_peak)) {
        return MGW_GATEWAY_ERR_FEW_MODES;
    }
    for (k = 0u; k < sc->n_peaks; ++k) {
        mgw_channel_config c = gw->template_cfg;
        int rc;
        if (!sc->peaks[k].chosen) {
            continue;
        }
        c.mode = (uint8_t)m;
        c.request_ids = &gw->request_ids;
        c.mode_cfg.f0 = sc->peaks[k].freq_hz; /* its own line, which the rule passes over */
        if (gw->cfg.separate) {
            /* channel m's estimator is the scratch of the fit checks: it is initialised next */
            c.mode_cfg.cycles = mgw_separation_cycles(&c.mode_cfg, sc->peaks[k].power, sc->lines,
                                                      sc->n_mode_lines, harmonics, n_harmonics,
                                                      &gw->channels[m].est);
        }
        /* the accelerator's filter and the estimator are built on the same values */
        c.mode_cfg.f0 = on_grid(c.mode_cfg.f0, MGW_FREQ_HZ_SCALE);
        c.mode_cfg.cycles = on_grid(c.mode_cfg.cycles, MGW_CYCLES_SCALE);
        if (capped && c.mode_cfg.cycles > top) {
            c.mode_cfg.cycles = top;
        }
        rc = mgw_channel_init(&gw->channels[m], &c, gw->out.rows, gw->out.rows_cap, gw->out.frames,
                              gw->out.frames_cap);
        if (rc != MGW_CHANNEL_OK) {
            gw->fail_mode = (int)m;
            gw->fail_code = rc;
            return MGW_GATEWAY_ERR_MODE;
        }
        gw->mode_peak[m] = (uint16_t)k;
        ++m;
    }
    if (gw->cfg.pair) { /* the pair's channels after the scan's modes */
        int rc;
        for (m = 0u; m < 2u; ++m) {
            mgw_channel_config c = gw->pair_channel_cfg[m];
            c.mode = (uint8_t)(n + m);
            c.request_ids = &gw->request_ids;
            rc = mgw_channel_init(&gw->channels[n + m], &c, gw->out.rows, gw->out.rows_cap, gw->out.frames,
                                  gw->out.frames_cap);
            if (rc != MGW_CHANNEL_OK) { /* not reached: the same settings were accepted at init */
                gw->fail_mode = (int)(n + m);
                gw->fail_code = rc;
                return MGW_GATEWAY_ERR_MODE;
            }
        }
        rc = mgw_pair_init(&gw->pair, &gw->cfg.pair_cfg); /* (given: accepted at init) */
        if (rc != MGW_OK) { /* the scan's two modes do not make a pair the estimator takes */
            gw->fail_code = rc;
            return MGW_GATEWAY_ERR_PAIR;
        }
        if (gw->cfg.flutter_on_pair) {
            gw->cfg.flutter_pair[0] = (uint8_t)n;
            gw->cfg.flutter_pair[1] = (uint8_t)(n + 1u);
        }
    }
    gw->cfg.n_modes = n;
    gw->stats.acquired = 1u;
    return begin_configure(gw, now);
}

/* ----------------------------------------------------------------------------- API */

void mgw_gateway_config_default(mgw_gateway_config *cfg, uint32_t n_modes)
{
    if (cfg == NULL) {
        return;
    }
    memset(cfg, 0, sizeof *cfg);
    cfg->n_modes = n_modes;
    cfg->configure = 1u;
    cfg->configure_retry = TICKS_PER_SECOND / 5u;
    cfg->configure_retry_max = 2u * TICKS_PER_SECOND;
    cfg->configure_timeout = 10u * TICKS_PER_SECOND;
    cfg->heartbeat_repeat = TICKS_PER_SECOND / 5u;
    cfg->flutter = 0u;
    cfg->flutter_pair[0] = 0u;
    cfg->flutter_pair[1] = 1u;
    mgw_flutter_monitor_config_default(&cfg->flutter_cfg);
}

int mgw_gateway_init(mgw_gateway *gw, const mgw_gateway_config *cfg, mgw_channel *channels,
                     const mgw_channel_config *channel_cfgs, mgw_channel_row *rows, uint32_t rows_cap,
                     mgw_channel_frame *frames, uint32_t frames_cap)
{
    uint32_t m, given, bridge = 0u, flutter_modes;
    if (gw == NULL || cfg == NULL || channels == NULL || channel_cfgs == NULL || rows == NULL || frames == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    /* the modes a flutter pair by index may name: with acquire the scan's only */
    flutter_modes = cfg->acquire ? cfg->n_modes : n_channels(cfg);
    if (cfg->n_modes < 1u || n_channels(cfg) > MGW_NUM_MODES || cfg->configure_retry == 0u ||
        cfg->configure_retry_max < cfg->configure_retry || cfg->configure_timeout == 0u ||
        cfg->heartbeat_repeat == 0u || (cfg->acquire && !cfg->configure) ||
        (cfg->pair_from_scan && !(cfg->acquire && cfg->pair)) || (cfg->flutter_on_pair && !(cfg->flutter && cfg->pair))) {
        return MGW_CHANNEL_ERR_CONFIG;
    }
    /* with acquire: the template only, and the pair's two */
    given = cfg->acquire ? 1u + (cfg->pair ? 2u : 0u) : n_channels(cfg);
    for (m = 0u; m < given; ++m) {
        if (channel_cfgs[m].mode != m) {
            return MGW_CHANNEL_ERR_CONFIG;
        }
        if (channel_cfgs[m].max_bridge > bridge) {
            bridge = channel_cfgs[m].max_bridge;
        }
    }
    if (bridge > MGW_CHANNEL_MAX_BRIDGE) {
        return MGW_CHANNEL_ERR_CONFIG;
    }
    if (cfg->flutter && !cfg->flutter_on_pair &&
        (cfg->flutter_pair[0] >= flutter_modes || cfg->flutter_pair[1] >= flutter_modes ||
         cfg->flutter_pair[0] == cfg->flutter_pair[1])) {
        return MGW_CHANNEL_ERR_CONFIG;
    }
    if (rows_cap < MGW_GATEWAY_ROWS_PER_CALL(bridge, cfg->n_modes) ||
        frames_cap < MGW_GATEWAY_FRAMES_PER_CALL(bridge, cfg->n_modes)) {
        return MGW_CHANNEL_ERR_BUFFER;
    }
    memset(gw, 0, sizeof *gw);
    gw->cfg = *cfg;
    gw->channels = channels;
    gw->request_ids = 1u;
    gw->fail_mode = -1;
    for (m = 0u; m < given; ++m) { /* with acquire: the template checked, as mode 0 */
        mgw_channel_config c = channel_cfgs[m];
        int rc;
        c.request_ids = &gw->request_ids;
        rc = mgw_channel_init(&channels[m], &c, rows, rows_cap, frames, frames_cap);
        if (rc != MGW_CHANNEL_OK) {
            return rc;
        }
    }
    if (cfg->flutter_on_pair && !cfg->acquire) { /* with acquire: once the scan is in */
        gw->cfg.flutter_pair[0] = (uint8_t)cfg->n_modes;
        gw->cfg.flutter_pair[1] = (uint8_t)(cfg->n_modes + 1u);
    }
    if (cfg->acquire) {
        gw->template_cfg = channel_cfgs[0];
        if (cfg->pair) {
            gw->pair_channel_cfg[0] = channel_cfgs[1];
            gw->pair_channel_cfg[1] = channel_cfgs[2];
        }
        gw->max_modes = cfg->n_modes;
        gw->cfg.n_modes = 0u; /* no channel in use until the scan's modes are configured */
    }
    if (mgw_e2e_init_msg(&gw->crc_fd, MGW_MSG_FILTERED_SAMPLE_FD, 0u, 0u) != MGW_FRAME_OK ||
        mgw_e2e_init_msg(&gw->crc_ack, MGW_MSG_TUNE_ACK, 0u, 0u) != MGW_FRAME_OK ||
        mgw_e2e_init_msg(&gw->crc_rescan, MGW_MSG_RESCAN_RESULT, 0u, 0u) != MGW_FRAME_OK ||
        mgw_e2e_init_msg(&gw->chk_fc, MGW_MSG_FLIGHT_CONDITION, 0u, 0u) != MGW_FRAME_OK) {
        return MGW_CHANNEL_ERR_CONFIG;
    }
    gw->fs = channel_cfgs[cfg->flutter && !cfg->acquire ? gw->cfg.flutter_pair[0] : 0u].mode_cfg.fs;
    if (cfg->pair && (mgw_pair_init(&gw->pair, &cfg->pair_cfg) != MGW_OK ||
                      mgw_e2e_init_msg(&gw->chk_raw, MGW_MSG_RAW_SAMPLE, 0u, 0u) != MGW_FRAME_OK ||
                      mgw_e2e_init_msg(&gw->chk_raw_fd, MGW_MSG_RAW_SAMPLE_FD, 0u, 0u) != MGW_FRAME_OK)) {
        return MGW_CHANNEL_ERR_CONFIG;
    }
    if (cfg->flutter && (cfg->flutter_cfg.sensors != 1u || /* the node feeds sensor 0 only */
                         mgw_flutter_monitor_init(&gw->flutter, &cfg->flutter_cfg) != MGW_MONITOR_OK)) {
        return MGW_CHANNEL_ERR_CONFIG;
    }
    gw->out.rows = rows;
    gw->out.frames = frames;
    gw->out.rows_cap = rows_cap;
    gw->out.frames_cap = frames_cap;
    return MGW_CHANNEL_OK;
}

int mgw_gateway_init_scan(mgw_gateway *gw, mgw_scanner *scanner)
{
    if (gw == NULL || scanner == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    if (!gw->cfg.acquire || gw->acquiring || gw->stats.acquired || scanner->power == NULL ||
        scanner->n_bins == 0u || scanner->active) {
        return MGW_CHANNEL_ERR_CONFIG;
    }
    gw->scanner = scanner;
    return MGW_CHANNEL_OK;
}

int mgw_gateway_start(mgw_gateway *gw, uint32_t now)
{
    if (gw == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    begin_call(gw);
    if (!gw->cfg.configure) {
        return MGW_CHANNEL_OK;
    }
    if (gw->cfg.acquire && !gw->stats.acquired) {
        if (gw->scanner == NULL || gw->acquiring) {
            return MGW_CHANNEL_ERR_CONFIG;
        }
        if (mgw_scanner_start(gw->scanner, now) != MGW_SCANNER_OK) {
            return MGW_CHANNEL_ERR_CONFIG; /* not reached: init_scan checked the scanner */
        }
        gw->acquiring = 1u;
        scan_request_out(gw);
        return MGW_CHANNEL_OK;
    }
    return begin_configure(gw, now);
}

static int begin_configure(mgw_gateway *gw, uint32_t now)
{
    uint32_t m;
    gw->starting = 1u;
    gw->heartbeat_sent = 0u;
    gw->streaming = 0u;
    gw->acked = 0u;
    gw->sends = 1u;
    gw->interval = gw->cfg.configure_retry;
    gw->next_send = now + gw->interval;
    gw->deadline = now + gw->cfg.configure_timeout;
    for (m = 0u; m < gw->cfg.n_modes; ++m) {
        int rc = send_startup_request(gw, m);
        if (rc != MGW_CHANNEL_OK) {
            gw->starting = 0u;
            return rc;
        }
    }
    return MGW_CHANNEL_OK;
}

int mgw_gateway_receive(mgw_gateway *gw, uint32_t can_id, const uint8_t *data, size_t len, uint32_t now)
{
    mgw_channel *ch;
    mgw_filtered_sample_fd fd;
    mgw_tune_ack ack;
    uint8_t counter = 0u;
    int st, rc;
    if (gw == NULL || (data == NULL && len > 0u)) {
        return MGW_CHANNEL_ERR_NULL;
    }
    begin_call(gw);
    if (can_id == MGW_ID_SCAN_BIN && gw->acquiring) {
        rc = mgw_scanner_bin(gw->scanner, data, len, now); /* its own counts: scanner->stats */
        return rc == MGW_SCANNER_COMPLETE ? configure_from_scan(gw, now) : MGW_CHANNEL_OK;
    }
    if (can_id >= MGW_ID_FILTERED_SAMPLE(0u) && can_id < MGW_ID_FILTERED_SAMPLE(gw->cfg.n_modes)) {
        ch = use(gw, can_id - MGW_ID_FILTERED_SAMPLE(0u));
        rc = mgw_channel_filtered(ch, data, len, now);
        took(gw, ch);
        if (rc == MGW_CHANNEL_OK && gw->starting) {
            gw->streaming = 1u;
            maybe_configured(gw);
        }
        return MGW_CHANNEL_OK;
    }
    if (can_id == MGW_ID_FILTERED_SAMPLE_FD) {
        if (len != 64u) {
            return MGW_GATEWAY_NOT_ROUTED;
        }
        st = mgw_unpack_filtered_sample_fd(data, 64u, &fd, &counter);
        if (st == MGW_FRAME_WRONG_CRC) {
            (void)mgw_e2e_record_wrong_crc(&gw->crc_fd);
            gw->stats.rejected_frames++;
            return MGW_CHANNEL_OK;
        }
        if (fd.mode >= gw->cfg.n_modes) {
            return MGW_GATEWAY_NOT_ROUTED;
        }
        ch = use(gw, fd.mode);
        rc = mgw_channel_filtered_fd(ch, &fd, counter, st, now);
        took(gw, ch);
        if (rc == MGW_CHANNEL_OK && gw->starting) {
            gw->streaming = 1u;
            maybe_configured(gw);
        }
        return MGW_CHANNEL_OK;
    }
    if (can_id == MGW_ID_TUNE_ACK) {
        if (len != 8u) {
            return MGW_GATEWAY_NOT_ROUTED;
        }
        st = mgw_unpack_tune_ack(data, 8u, &ack, &counter);
        if (st == MGW_FRAME_WRONG_CRC) {
            (void)mgw_e2e_record_wrong_crc(&gw->crc_ack);
            gw->stats.rejected_frames++;
            return MGW_CHANNEL_OK;
        }
        if (ack.mode >= gw->cfg.n_modes) {
            return MGW_GATEWAY_NOT_ROUTED;
        }
        ch = use(gw, ack.mode);
        rc = mgw_channel_ack(ch, &ack, counter, st, now);
        took(gw, ch);
        if (rc == MGW_CHANNEL_OK && gw->starting) {
            return on_startup_ack(gw, &ack, now);
        }
        return MGW_CHANNEL_OK;
    }
    if (can_id == MGW_ID_RESCAN_RESULT) {
        mgw_rescan_result rr;
        if (len != 8u) {
            return MGW_GATEWAY_NOT_ROUTED;
        }
        st = mgw_unpack_rescan_result(data, 8u, &rr, &counter);
        if (st == MGW_FRAME_WRONG_CRC) {
            (void)mgw_e2e_record_wrong_crc(&gw->crc_rescan);
            gw->stats.rejected_frames++;
            return MGW_CHANNEL_OK;
        }
        if (rr.mode >= gw->cfg.n_modes) {
            return MGW_GATEWAY_NOT_ROUTED;
        }
        ch = use(gw, rr.mode);
        (void)mgw_channel_rescan_result(ch, &rr, counter, st, now);
        took(gw, ch);
        return MGW_CHANNEL_OK;
    }
    if (can_id == MGW_ID_FLIGHT_CONDITION && gw->cfg.flutter) {
        return on_flight_condition(gw, data, len, now);
    }
    if ((can_id == MGW_ID_RAW_SAMPLE || can_id == MGW_ID_RAW_SAMPLE_FD) && gw->cfg.pair) {
        return on_raw(gw, can_id, data, len, now);
    }
    return MGW_GATEWAY_NOT_ROUTED;
}

int mgw_gateway_tick(mgw_gateway *gw, uint32_t now)
{
    uint32_t m, missing;
    if (gw == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    begin_call(gw);
    if (gw->acquiring) {
        int rc = mgw_scanner_tick(gw->scanner, now);
        scan_request_out(gw);
        if (rc == MGW_SCANNER_ERR_TIMEOUT) {
            gw->acquiring = 0u;
            return MGW_GATEWAY_ERR_NO_SCAN;
        }
        return MGW_CHANNEL_OK;
    }
    for (m = 0u; m < gw->cfg.n_modes; ++m) {
        if (mgw_channel_stale_due(&gw->channels[m], now)) {
            mark_stale(gw, m, 1, now);
        }
    }
    if (!gw->starting) {
        return MGW_CHANNEL_OK;
    }
    if (gw->heartbeat_sent) {
        if (reached(now, gw->deadline)) {
            gw->starting = 0u;
            return MGW_GATEWAY_ERR_NO_STREAM;
        }
        if (reached(now, gw->next_send)) { /* the heartbeat may have been lost */
            send_heartbeat(gw);
            gw->next_send = now + gw->cfg.heartbeat_repeat;
        }
        return MGW_CHANNEL_OK;
    }
    missing = all_modes(gw) & ~gw->acked;
    if (reached(now, gw->deadline)) {
        gw->starting = 0u;
        if (gw->streaming) { /* streams on its own configuration, never answers: track it as is */
            for (m = 0u; m < gw->cfg.n_modes; ++m) {
                gw->stats.configure_unanswered += (missing >> m) & 1u;
            }
            return MGW_CHANNEL_OK;
        }
        gw->unacked = missing;
        return MGW_GATEWAY_ERR_SILENT;
    }
    if (reached(now, gw->next_send)) {
        for (m = 0u; m < gw->cfg.n_modes; ++m) {
            /* not to a mode that streams now on a retune the node has asked: the accelerator
               runs it on its own configuration, and a start-up request would set its filter
               back to the start (before any retune a resend is harmless, and useful where the
               accelerator's own filter is not the node's) */
            const mgw_channel *ch = &gw->channels[m];
            if (((missing >> m) & 1u) && !(ch->have_rx && !ch->stale && ch->stats.tune_requests != 0u)) {
                int rc;
                gw->stats.configure_retries++;
                rc = send_startup_request(gw, m);
                if (rc != MGW_CHANNEL_OK) {
                    gw->starting = 0u;
                    return rc;
                }
            }
        }
        gw->sends++;
        gw->interval = 2u * gw->interval < gw->cfg.configure_retry_max ? 2u * gw->interval
                                                                       : gw->cfg.configure_retry_max;
        gw->next_send = now + gw->interval;
    }
    return MGW_CHANNEL_OK;
}

int mgw_gateway_bus_off(mgw_gateway *gw, uint32_t now)
{
    uint32_t m;
    if (gw == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    begin_call(gw);
    for (m = 0u; m < gw->cfg.n_modes; ++m) {
        if (!gw->channels[m].stale && gw->channels[m].have_rx) {
            mark_stale(gw, m, 0, now);
        }
    }
    return MGW_CHANNEL_OK;
}

int mgw_gateway_bus_failed(mgw_gateway *gw)
{
    uint32_t m;
    if (gw == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    begin_call(gw);
    for (m = 0u; m < gw->cfg.n_modes; ++m) {
        (void)mgw_channel_bus_failed(&gw->channels[m]);
    }
    return MGW_CHANNEL_OK;
}

int mgw_gateway_finish(mgw_gateway *gw)
{
    uint32_t m;
    if (gw == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    begin_call(gw);
    for (m = 0u; m < gw->cfg.n_modes; ++m) {
        mgw_channel *ch = use(gw, m);
        (void)mgw_channel_finish(ch);
        took(gw, ch);
    }
    if (gw->cfg.flutter) {
        (void)mgw_flutter_monitor_finish(&gw->flutter, gw->have_rows ? (mgw_real)gw->last_time_index / gw->fs
                                                                     : MGW_C(0.0));
        flutter_out(gw);
    }
    return MGW_CHANNEL_OK;
}

void mgw_gateway_e2e_totals(const mgw_gateway *gw, mgw_e2e_counters *total)
{
    mgw_e2e_counters c;
    uint32_t m;
    if (gw == NULL || total == NULL) {
        return;
    }
    memset(total, 0, sizeof *total);
    for (m = 0u; m < gw->cfg.n_modes; ++m) {
        mgw_channel_e2e_totals(&gw->channels[m], &c);
        mgw_e2e_counters_add(total, &c);
    }
    if (gw->cfg.pair) {
        mgw_e2e_counters_add(total, &gw->chk_raw.counters);
        mgw_e2e_counters_add(total, &gw->chk_raw_fd.counters);
    }
    mgw_e2e_counters_add(total, &gw->crc_fd.counters);
    mgw_e2e_counters_add(total, &gw->crc_ack.counters);
    mgw_e2e_counters_add(total, &gw->crc_rescan.counters);
    mgw_e2e_counters_add(total, &gw->chk_fc.counters);
    if (gw->scanner != NULL) { /* the scan's ScanBin stream */
        mgw_e2e_counters_add(total, &gw->scanner->chk.counters);
    }
}

uint32_t mgw_gateway_error_count(const mgw_gateway *gw)
{
    mgw_e2e_counters t;
    if (gw == NULL) {
        return 0u;
    }
    mgw_gateway_e2e_totals(gw, &t);
    return mgw_e2e_errors(&t) + gw->host_errors;
}
