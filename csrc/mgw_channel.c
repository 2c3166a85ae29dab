/**
 * @file mgw_channel.c
 * @brief One mode's gateway logic (see mgw_channel.h): E2E, unwrapping, bridging, resync, the
 *        retune handshake, stale marks, publishing.
 */
#include "mgw_channel.h"

#include <math.h>
#include <string.h>

#define CLASSIC_INDEX_BITS 16u /* FilteredSample.SampleIndex */
#define FD_INDEX_BITS 32u      /* FilteredSampleFD.FirstIndex */
#define TUNE_FREQ_STEP 1e-4    /* TuneRequest.FreqHz resolution (the DBC's factor) */
#define RESCAN_ASKED 1u        /* mgw_channel.rescan: RescanRequest sent, no RescanResult yet */
#define RESCAN_MOVED 2u        /* the accelerator moved the filter; its history comes */
#define WIN_ACTIVE 1u          /* mgw_channel.win_has: the active filter's output is in */
#define WIN_PENDING 2u         /* ... the pending filter's */

/* ----------------------------------------------------------------------------- helpers */

/** The value congruent to raw modulo 2^bits nearest to previous (within -2^(bits-1) .. +). */
static int64_t unwrap(uint32_t raw, int64_t previous, int have_previous, unsigned bits)
{
    uint64_t modulus = (uint64_t)1u << bits;
    uint64_t delta;
    if (!have_previous) {
        return (int64_t)raw;
    }
    delta = ((uint64_t)raw - (uint64_t)previous) & (modulus - 1u);
    if (delta >= (modulus >> 1)) {
        return (int64_t)((uint64_t)previous + delta - modulus);
    }
    return (int64_t)((uint64_t)previous + delta);
}

static mgw_channel_row *next_row(mgw_channel *ch)
{
    /* The capacity is checked at init against the most one call can make. */
    return &ch->out.rows[ch->out.n_rows++];
}

static void send_frame(mgw_channel *ch, uint16_t can_id, const uint8_t data[8])
{
    mgw_channel_frame *f = &ch->out.frames[ch->out.n_frames++];
    f->can_id = can_id;
    f->len = 8u;
    f->mode = ch->cfg.mode;
    memcpy(f->data, data, 8u);
    ch->stats.frames_sent++;
}

static uint8_t next_counter(uint8_t c)
{
    return (uint8_t)((c + 1u) % MGW_P11_COUNTER_MODULUS);
}

static void clear_request(mgw_channel *ch)
{
    ch->request_id = 0u;
    ch->have_ack = 0u;
    ch->retries = 0u;
    ch->rescan = 0u;
    ch->rescan_need = 0u;
    ch->rescan_got = 0u;
    ch->rescan_head = 0u;
}

/** @p f on the 1e-4 Hz grid of TuneRequest.FreqHz and RescanRequest.FreqHz. */
static mgw_real on_wire_grid(mgw_real f)
{
    return (mgw_real)(rint((double)f / TUNE_FREQ_STEP) * TUNE_FREQ_STEP);
}

static void send_rescan_request(mgw_channel *ch)
{
    mgw_rescan_request rr;
    uint8_t data[8];
    mgw_real wanted = MGW_CEIL(MGW_RESCAN_MEMORIES * ch->cfg.mode_cfg.memory_s / ch->est.td);
    rr.freq_hz = ch->request_freq;
    rr.instants = (wanted >= MGW_C(65535.0)) ? 65535u : (wanted > MGW_C(3.0)) ? (uint16_t)wanted : 3u;
    rr.mode = ch->cfg.mode;
    rr.request_id = ch->request_id;
    if (mgw_pack_rescan_request(&rr, ch->counter_rescan, data) < 0) {
        ch->stats.pack_failures++; /* a guide's frequency the frame cannot carry */
        return;
    }
    ch->counter_rescan = next_counter(ch->counter_rescan);
    send_frame(ch, (uint16_t)MGW_ID_RESCAN_REQUEST, data);
}

/** A transition the node cannot follow (its history lost, or not the one announced). */
static void lose_transition(mgw_channel *ch)
{
    mgw_mode_cancel_retune(&ch->est);
    clear_request(ch);
    ch->stats.transitions_lost++;
}

static void send_tune_request(mgw_channel *ch)
{
    mgw_tune_request tr;
    uint8_t data[8];
    tr.freq_hz = ch->request_freq;
    tr.cycles = ch->cfg.mode_cfg.cycles;
    tr.mode = ch->cfg.mode;
    tr.request_id = ch->request_id;
    if (mgw_pack_tune_request(&tr, ch->counter_tune, data) < 0) {
        ch->stats.pack_failures++; /* a centre frequency the frame cannot carry */
        return;
    }
    ch->counter_tune = next_counter(ch->counter_tune);
    send_frame(ch, (uint16_t)MGW_ID_TUNE_REQUEST, data);
}

static void publish(mgw_channel *ch, int64_t index, const mgw_estimate *e)
{
    mgw_modal_result r;
    uint8_t fa[8], fb[8];
    r.freq_hz = e->freq_hz;
    r.freq_sigma = e->freq_sigma_hz;
    r.damping = e->damping;
    r.damping_sigma = e->damping_sigma;
    r.mode = ch->cfg.mode;
    r.index_tag = (uint8_t)((uint64_t)index & 0xFFu);
    r.status = (uint8_t)(((e->status & MGW_ST_NODE_INVALID_MASK) != 0u ? 0u : MGW_RESULT_VALID) |
                         ((e->status & MGW_ST_RETUNING) != 0u ? MGW_RESULT_RETUNING : 0u));
    if (mgw_pack_modal_result(&r, ch->counter_a, ch->counter_b, fa, fb) < 0) {
        ch->stats.pack_failures++; /* not reached: the estimate is finite, the mode valid */
        return;
    }
    ch->counter_a = next_counter(ch->counter_a);
    ch->counter_b = next_counter(ch->counter_b);
    send_frame(ch, (uint16_t)MGW_ID_MODAL_RESULT_A, fa);
    send_frame(ch, (uint16_t)MGW_ID_MODAL_RESULT_B, fb);
    ch->stats.published++;
}

/** @p v, or 0 when it is not finite. */
static mgw_real finite_or_zero(mgw_real v)
{
    return isfinite(v) ? v : MGW_C(0.0);
}

/** The row of one estimate, its count, and its ModalResult frames when due. */
static void emit(mgw_channel *ch, int64_t index, mgw_estimate e)
{
    mgw_channel_row *row;
    int due;
    /* Any one field may be the non-finite one, so each is tested again; in a helper, because
       cppcheck (2.10) wrongly takes the retest of the first field as always false here. */
    if (!(isfinite(e.freq_hz) && isfinite(e.damping) && isfinite(e.freq_sigma_hz) &&
          isfinite(e.damping_sigma) && isfinite(e.wavelet_freq_hz))) {
        ch->stats.nonfinite++;
        e.freq_hz = finite_or_zero(e.freq_hz);
        e.damping = finite_or_zero(e.damping);
        e.freq_sigma_hz = finite_or_zero(e.freq_sigma_hz);
        e.damping_sigma = finite_or_zero(e.damping_sigma);
        e.wavelet_freq_hz = finite_or_zero(e.wavelet_freq_hz);
        e.status |= MGW_ST_NONFINITE;
    }
    due = ch->cfg.publish && ch->estimates % ch->cfg.publish_every == 0u;
    ch->estimates++;
    row = next_row(ch);
    row->index = index;
    row->time_index = index + ch->offset;
    row->est = e;
    row->mode = ch->cfg.mode;
    row->n_frames = 0u;
    ch->latest = e;
    ch->latest_time_index = row->time_index;
    ch->have_latest = 1u;
    ch->stats.estimates++;
    if (due) {
        uint32_t before = ch->out.n_frames;
        publish(ch, index, &e);
        row->n_frames = (uint8_t)(ch->out.n_frames - before);
    }
}

static void new_request(mgw_channel *ch, int64_t index, mgw_real freq)
{
    uint8_t *ids = ch->cfg.request_ids;
    ch->request_id = *ids;
    *ids = (uint8_t)(*ids % 255u + 1u);
    ch->request_freq = freq;
    ch->request_index = index;
    ch->retries = 0u;
    ch->have_ack = 0u;
}

/** The ordinary retune: a TuneRequest to the mode's pending centre on the wire's grid. */
static void request_tune(mgw_channel *ch, int64_t index)
{
    mgw_real wanted = ch->est.fw_pending;
    mgw_real fw = on_wire_grid(wanted);
    if (mgw_mode_retarget(&ch->est, fw) != MGW_OK) {
        fw = wanted;
    }
    new_request(ch, index, fw);
    ch->stats.tune_requests++;
    send_tune_request(ch);
}

/** A retune the mode asked for; a re-acquisition asks the accelerator's scan first (the
    accelerator holds the raw input: docs/protocol.md, "Re-acquisition scan"). */
static void request_retune(mgw_channel *ch, int64_t index)
{
    if (!(ch->est.reacquiring && ch->est.cfg.rescan)) {
        request_tune(ch, index);
        return;
    }
    new_request(ch, index, on_wire_grid(ch->est.fw_pending));
    ch->rescan = RESCAN_ASKED;
    ch->stats.rescan_requests++;
    send_rescan_request(ch);
}

/** The scan refused or unanswered: the ordinary retune to the guide's frequency. */
static void rescan_fallback(mgw_channel *ch, int64_t index)
{
    clear_request(ch);
    ch->stats.rescan_fallbacks++;
    request_tune(ch, index);
}

static void retry_request(mgw_channel *ch, int64_t index)
{
    if (ch->rescan == RESCAN_ASKED && ch->retries >= ch->cfg.max_retries) {
        rescan_fallback(ch, index);
        return;
    }
    if (ch->retries >= ch->cfg.max_retries) {
        mgw_mode_cancel_retune(&ch->est);
        clear_request(ch);
        ch->stats.tunes_abandoned++;
        return;
    }
    ch->retries++;
    ch->request_index = index;
    ch->stats.tune_retries++;
    if (ch->rescan == RESCAN_ASKED) {
        send_rescan_request(ch);
    } else {
        send_tune_request(ch);
    }
}

/** What follows an estimator update: carried flags, the retune handshake, the result. */
static void after_update(mgw_channel *ch, int64_t index, int action, mgw_estimate e)
{
    if (ch->carry != 0u) {
        e.status |= ch->carry;
        ch->carry = 0u;
    }
    /* The tune request goes out before this instant's result: an accelerator that paces
       itself on results then applies it at its very next instant, as the offline tracker. */
    if (action == MGW_ACT_START) {
        request_retune(ch, index);
    } else if (action == MGW_ACT_SWAP) {
        ch->stats.retunes++;
        clear_request(ch);
    } else if (ch->request_id != 0u &&
               ((!ch->have_ack && ch->rescan != RESCAN_MOVED) || ch->rescan == RESCAN_ASKED)) {
        /* unanswered; a scan is answered by its RescanResult (a TuneAck alone: resent) */
        if (index - ch->request_index > (int64_t)ch->cfg.ack_timeout * (int64_t)ch->est.decim) {
            retry_request(ch, index);
        }
    }
    emit(ch, index, e);
}

static void update(mgw_channel *ch, int64_t index, mgw_real y, int has_pending, mgw_real y_pending)
{
    mgw_estimate e;
    int action = mgw_mode_update(&ch->est, y, y_pending, has_pending, &e);
    ch->last_index = index;
    ch->have_last = 1u;
    ch->hist_y2 = ch->have_hist ? ch->hist_y1 : MGW_C(0.0);
    ch->hist_y1 = y;
    ch->have_hist = 1u;
    after_update(ch, index, action, e);
}

/** Outputs of the pending filter still needed before the swap (0 when none is pending). */
static uint32_t pending_needed(const mgw_channel *ch)
{
    uint32_t need;
    if (!ch->est.pending) {
        return 0u;
    }
    need = ch->est.cfg.estimator == MGW_EST_LS ? 2u : ch->est.q_pending + 3u;
    return need > ch->est.pcount ? need - ch->est.pcount : 0u;
}

/** Whether the instant at @p index takes a pending output too: a transition in flight,
    acknowledged from an instant at or before it (a moved filter's swap takes its history). */
static int wants_pending(const mgw_channel *ch, int64_t index)
{
    return pending_needed(ch) > 0u && ch->have_ack && index >= ch->ack_index && ch->rescan == 0u;
}

/** AR(2) coefficients of the last estimate at the decimated rate (the bridging model). */
static void bridge_model(const mgw_channel *ch, mgw_real *a1, mgw_real *a2)
{
    mgw_real f = ch->have_latest ? ch->latest.freq_hz : (mgw_real)NAN;
    mgw_real z = ch->have_latest ? ch->latest.damping : (mgw_real)NAN;
    mgw_real td = (mgw_real)ch->est.decim / ch->cfg.mode_cfg.fs;
    mgw_real w, rad;
    if (!(isfinite(f) && f > MGW_C(0.0) && f < MGW_C(0.5) / td && isfinite(z) && z >= MGW_C(0.0) &&
          z < MGW_C(1.0))) {
        f = ch->est.fw;
        z = MGW_C(0.02);
    }
    w = MGW_C(2.0) * MGW_PI * f;
    rad = MGW_EXP(-z * w * td);
    *a1 = MGW_C(2.0) * rad * MGW_COS(w * MGW_SQRT(MGW_C(1.0) - z * z) * td);
    *a2 = -rad * rad;
}

/** The next of the outputs @p h[0..n) predicted by the bridging model (0 before any). */
static mgw_real predicted(const mgw_real *h, uint32_t n, mgw_real a1, mgw_real a2)
{
    mgw_real y1 = (n >= 1u) ? h[n - 1u] : MGW_C(0.0);
    mgw_real y2 = (n >= 2u) ? h[n - 2u] : MGW_C(0.0);
    return a1 * y1 + a2 * y2;
}

/** A lost output of the new filter during a transition: predicted from its outputs so far. */
static mgw_real bridged_pending(mgw_channel *ch, mgw_real a1, mgw_real a2)
{
    ch->carry |= MGW_ST_BRIDGED;
    ch->stats.samples_bridged++;
    return predicted(ch->est.phist, ch->est.pcount, a1, a2);
}

static void at_rescan_swap(mgw_channel *ch, int64_t index);

/** @p count lost history outputs of a moved filter, predicted from the ones before. */
static void bridged_history(mgw_channel *ch, int64_t count)
{
    mgw_real a1, a2;
    if (count <= 0) {
        return; /* the usual case: no output lost, no model to compute */
    }
    bridge_model(ch, &a1, &a2);
    for (; count > 0; --count) {
        ch->est.phist[ch->rescan_got] = predicted(ch->est.phist, ch->rescan_got, a1, a2);
        ch->rescan_got++;
        ch->carry |= MGW_ST_BRIDGED;
        ch->stats.samples_bridged++;
    }
}

static void win_clear(mgw_channel *ch);
static void resync(mgw_channel *ch, int64_t index);

/** A new filter's output waiting for its active partner is given up (counted, not lost
    silently). */
static void drop_early(mgw_channel *ch)
{
    if (ch->have_early) {
        ch->have_early = 0u;
        ch->stats.pending_unused++;
    }
}

/** Bridge the gap before @p index with predicted outputs, or resynchronise. A transition in
    flight goes on: the new filter's outputs of the missing instants are predicted too (or
    taken where they came without their active partner), and a moved filter's swap happens at
    its instant as when measured. (FD frames bridge in the window: win_feed.) */
static void bridge(mgw_channel *ch, int64_t index)
{
    int64_t d = (int64_t)ch->est.decim;
    int64_t step = index - ch->last_index;
    mgw_real a1, a2;
    if (step > 0 && step % d == 0 && step / d - 1 <= (int64_t)ch->cfg.max_bridge && ch->have_hist) {
        int64_t missing = step / d - 1, k;
        ch->stats.gaps++;
        bridge_model(ch, &a1, &a2);
        for (k = 0; k < missing; k++) {
            int64_t at = ch->last_index + d;
            mgw_real y = a1 * ch->hist_y1 + a2 * ch->hist_y2;
            ch->carry |= MGW_ST_BRIDGED;
            ch->stats.samples_bridged++;
            if (ch->rescan == RESCAN_MOVED && ch->rescan_need > 0u) {
                at_rescan_swap(ch, at);
            }
            if (wants_pending(ch, at)) {
                mgw_real yp;
                if (ch->have_early && ch->early_index == at) {
                    ch->have_early = 0u;
                    yp = ch->early_y;
                } else {
                    yp = bridged_pending(ch, a1, a2);
                }
                update(ch, at, y, 1, yp);
            } else {
                update(ch, at, y, 0, MGW_C(0.0));
            }
        }
        return;
    }
    resync(ch, index);
}

/** A jump to @p index no gap explains: start the mode afresh on the new stream. */
static void resync(mgw_channel *ch, int64_t index)
{
    int64_t d = (int64_t)ch->est.decim;
    ch->stats.resyncs++;
    if (index - ch->last_index < 0) {
        ch->offset += ch->last_index + d - index;
    }
    (void)mgw_mode_init(&ch->est, &ch->cfg.mode_cfg); /* accepted at mgw_channel_init */
    clear_request(ch);
    ch->have_stash = 0u;
    drop_early(ch);
    ch->have_hist = 0u;
    ch->have_last = 0u;
    win_clear(ch);
    ch->carry |= MGW_ST_RESYNC;
}

/** One of the new filter's history outputs after a RescanResult (MOVED): they come in time
    order, one decimated instant apart. */
static void take_history(mgw_channel *ch, int64_t index, mgw_real value)
{
    int64_t d = (int64_t)ch->est.decim, gap;
    if (ch->rescan_got == 0u) {
        int64_t first = ch->ack_index - (int64_t)ch->rescan_need * d, head = index - first;
        ch->rescan_first = index;
        if (ch->have_ack && head > 0 && head % d == 0 && head / d < (int64_t)ch->rescan_need) {
            /* the first ones lost (a lost FD frame): the TuneAck places the history; they are
               predicted backwards at the swap (0 until then, as before any output) */
            ch->rescan_first = first;
            ch->rescan_head = (uint16_t)(head / d);
            for (; ch->rescan_got < ch->rescan_head; ++ch->rescan_got) {
                ch->est.phist[ch->rescan_got] = MGW_C(0.0);
            }
        }
    }
    gap = index - (ch->rescan_first + (int64_t)ch->rescan_got * d);
    if (gap < 0 && gap % d == 0 && ch->rescan_got + gap / d >= (int64_t)ch->rescan_head) {
        /* a reordered frame's output, already placed (received, or predicted as lost): the
           value received stands */
        ch->est.phist[ch->rescan_got + gap / d] = value;
        return;
    }
    if (gap < 0 || gap % d != 0 || gap / d >= (int64_t)(ch->rescan_need - ch->rescan_got)) {
        lose_transition(ch); /* before the history's place, or beyond the history announced */
        return;
    }
    bridged_history(ch, gap / d); /* lost history outputs: predicted, as lost outputs are */
    ch->est.phist[ch->rescan_got++] = value;
}

/** The history outputs lost before the first received one (rescan_head of them), predicted
    backwards by the bridging model: the time-reversed AR(2) of a stationary series has the
    forward one's coefficients. */
static void history_head(mgw_channel *ch)
{
    mgw_real a1, a2, *h = ch->est.phist;
    uint32_t k, n = ch->rescan_got; /* the ones after the head so far */
    if (ch->rescan_head == 0u) {
        return;
    }
    bridge_model(ch, &a1, &a2);
    for (k = ch->rescan_head; k > 0u; --k) {
        mgw_real y1 = (k < n) ? h[k] : MGW_C(0.0);
        mgw_real y2 = (k + 1u < n) ? h[k + 1u] : MGW_C(0.0);
        h[k - 1u] = a1 * y1 + a2 * y2;
        ch->carry |= MGW_ST_BRIDGED;
        ch->stats.samples_bridged++;
    }
    ch->rescan_head = 0u;
}

/** The swap instant @p swap went by without any of the history (its frames lost, or the
    answer to a resent request, which carries none): the active outputs fed since were the new
    filter's, and once they are as many as the history, they become it (at @p index). */
static void late_swap(mgw_channel *ch, int64_t index, int64_t swap)
{
    uint32_t k, n = ch->rescan_need;
    if ((index - swap) / (int64_t)ch->est.decim < (int64_t)n) {
        return; /* not yet */
    }
    for (k = 0u; k < n; ++k) {
        ch->est.phist[k] = mgw_ar2_past(&ch->est.est, n - k);
    }
    if (mgw_mode_retune_now(&ch->est, ch->est.phist, n) != MGW_OK) {
        lose_transition(ch);
        return;
    }
    ch->stats.retunes++;
    clear_request(ch);
}

/** Before an active output at @p index while a moved filter's history is awaited: at the
    first of the new filter's active outputs, the swap with the history (lost if incomplete or
    not where the TuneAck said). */
static void at_rescan_swap(mgw_channel *ch, int64_t index)
{
    int64_t swap;
    if (ch->rescan_got > 0u) {
        swap = ch->rescan_first + (int64_t)ch->rescan_need * (int64_t)ch->est.decim;
        if (ch->have_ack && ch->ack_index != swap) {
            lose_transition(ch);
            return;
        }
    } else if (ch->have_ack) {
        swap = ch->ack_index;
    } else {
        if (index - ch->request_index > (int64_t)ch->cfg.ack_timeout * (int64_t)ch->est.decim) {
            lose_transition(ch); /* neither the TuneAck nor the history came */
        }
        return;
    }
    if (index < swap) {
        return;
    }
    if (ch->rescan_got == 0u) {
        late_swap(ch, index, swap);
        return;
    }
    if (index == swap) {
        history_head(ch);
        bridged_history(ch, (int64_t)(ch->rescan_need - ch->rescan_got)); /* the last ones lost */
    }
    if (index > swap || ch->rescan_got < ch->rescan_need ||
        mgw_mode_retune_now(&ch->est, ch->est.phist, ch->rescan_need) != MGW_OK) {
        lose_transition(ch);
        return;
    }
    ch->stats.retunes++;
    clear_request(ch);
}

/** The stashed instant (a classic active output waiting for its pending partner), fed with
    that partner predicted, as a lost output is, so that the transition goes on in step with
    the accelerator's. */
static void feed_stash(mgw_channel *ch)
{
    mgw_real a1, a2;
    if (!ch->have_stash) {
        return;
    }
    ch->have_stash = 0u;
    bridge_model(ch, &a1, &a2);
    update(ch, ch->stash_index, ch->stash_y, 1, bridged_pending(ch, a1, a2));
}

/* ------------------------------------------------------------- the FD window */

/* FilteredSampleFD frames carry each filter's outputs in frames of their own, so during a
   transition an active output and its pending partner may come in either order, up to a frame
   apart. They wait in the window, whose slot k holds the instant last_index + D (k + 1), and
   each instant is fed in order once what it needs is in, or once the stream that should bring
   the rest has passed it: that output was lost, and is predicted as in classic frames (an
   active one by the gap's bridging model, a pending one from the new filter's outputs). */

static void win_clear(mgw_channel *ch)
{
    uint32_t s;
    for (s = 0u; s < MGW_CHANNEL_WINDOW; ++s) {
        if (ch->win_has[s] & WIN_PENDING) {
            ch->stats.pending_unused++; /* its instant was never reached */
        }
    }
    memset(ch->win_has, 0, sizeof ch->win_has);
    ch->win_head = 0u;
    ch->have_win_active = 0u;
    ch->have_win_pending = 0u;
    ch->win_in_gap = 0u;
}

/** Feed the window's first instant (slot win_head, index last_index + D) if it can be: both
    outputs it takes are in, or the streams that should bring them have passed it, or
    @p force. Returns 0 when it waits. */
static int win_feed(mgw_channel *ch, int force)
{
    int64_t at = ch->last_index + (int64_t)ch->est.decim;
    uint32_t s = ch->win_head;
    uint8_t has = ch->win_has[s];
    int take_pending;
    mgw_real y, yp = MGW_C(0.0);
    if (!(has & WIN_ACTIVE) && !force && !(ch->have_win_active && ch->win_newest_active > at)) {
        return 0;
    }
    if (ch->rescan == RESCAN_MOVED && ch->rescan_need > 0u) {
        at_rescan_swap(ch, at); /* after it no scan is in flight, or it waits for its history */
    }
    take_pending = wants_pending(ch, at);
    if (take_pending && !(has & WIN_PENDING) && !force &&
        !(ch->have_win_pending && ch->win_newest_pending > at)) {
        return 0;
    }
    if (has & WIN_ACTIVE) {
        y = ch->win_active[s];
        ch->win_in_gap = 0u;
    } else {
        if (!ch->win_in_gap) {
            ch->stats.gaps++;
            bridge_model(ch, &ch->gap_a1, &ch->gap_a2);
            ch->win_in_gap = 1u;
        }
        y = ch->gap_a1 * ch->hist_y1 + ch->gap_a2 * ch->hist_y2;
        ch->carry |= MGW_ST_BRIDGED;
        ch->stats.samples_bridged++;
    }
    if (take_pending && (has & WIN_PENDING)) {
        yp = ch->win_pending[s];
    } else if (has & WIN_PENDING) {
        ch->stats.pending_unused++; /* no transition takes it at its instant */
    } else if (take_pending && (has & WIN_ACTIVE)) {
        mgw_real a1, a2;
        bridge_model(ch, &a1, &a2);
        yp = bridged_pending(ch, a1, a2);
    } else if (take_pending) {
        yp = bridged_pending(ch, ch->gap_a1, ch->gap_a2);
    }
    ch->win_has[s] = 0u;
    ch->win_head = (uint8_t)((s + 1u) % MGW_CHANNEL_WINDOW);
    update(ch, at, y, take_pending, yp);
    return 1;
}

/** Feed every instant up to the newest active output received, waiting or not. */
static void win_flush(mgw_channel *ch)
{
    if (!ch->have_win_active && !ch->have_win_pending) {
        return;
    }
    while (ch->have_last && ch->have_win_active && ch->win_newest_active > ch->last_index) {
        (void)win_feed(ch, 1);
    }
    win_clear(ch);
}

/** One output of a FilteredSampleFD frame (not a moved filter's history). */
static void on_filtered_fd(mgw_channel *ch, int64_t index, mgw_real value, int pending)
{
    int64_t d = (int64_t)ch->est.decim, k;
    feed_stash(ch); /* a classic frame's instant: its partner will not come in one now */
    drop_early(ch);
    if (!ch->have_last) { /* the stream's first output, or the first after a resync */
        if (!pending) {
            update(ch, index, value, 0, MGW_C(0.0));
        } else {
            ch->stats.pending_unused++; /* no instant to pair it with yet */
        }
        return;
    }
    k = index - (ch->last_index + d);
    if (pending) {
        uint32_t slot;
        if (k < 0 || k % d != 0 || k / d >= (int64_t)MGW_CHANNEL_WINDOW) {
            ch->stats.pending_unused++; /* before the instants still to feed, or too far ahead */
            return;
        }
        slot = (uint32_t)((ch->win_head + k / d) % MGW_CHANNEL_WINDOW);
        if (ch->win_has[slot] & WIN_PENDING) {
            ch->stats.pending_unused++; /* a repeat: the newer one is kept */
        }
        ch->win_pending[slot] = value;
        ch->win_has[slot] |= WIN_PENDING;
        if (!ch->have_win_pending || index > ch->win_newest_pending) {
            ch->win_newest_pending = index;
            ch->have_win_pending = 1u;
        }
    } else {
        int64_t newest = (ch->have_win_active && ch->win_newest_active > ch->last_index)
                             ? ch->win_newest_active
                             : ch->last_index;
        if (newest - (int64_t)ch->cfg.max_bridge * d <= index && index <= newest) {
            ch->stats.late_samples++; /* repeated, or overtaken by newer ones */
            return;
        }
        k = index - (newest + d); /* the instants lost since the newest active output */
        if (k < 0 || k % d != 0 || k / d > (int64_t)ch->cfg.max_bridge) {
            win_flush(ch); /* what waits belongs to the stream before the jump: fed first */
            resync(ch, index);
            update(ch, index, value, 0, MGW_C(0.0));
            return;
        }
        for (k = (index - (ch->last_index + d)) / d; k >= (int64_t)MGW_CHANNEL_WINDOW; --k) {
            (void)win_feed(ch, 1); /* beyond the window: what the first instant lacks is lost */
        }
        ch->win_active[(ch->win_head + k) % MGW_CHANNEL_WINDOW] = value;
        ch->win_has[(ch->win_head + k) % MGW_CHANNEL_WINDOW] |= WIN_ACTIVE;
        ch->win_newest_active = index;
        ch->have_win_active = 1u;
    }
    while (win_feed(ch, 0)) {
    }
}

/* ------------------------------------------------------------- classic frames */

/** One received filtered output (active or pending filter) at unwrapped @p index. */
static void on_filtered(mgw_channel *ch, int64_t index, mgw_real value, int pending, int batched,
                        uint32_t now)
{
    int64_t d = (int64_t)ch->est.decim;
    int64_t newest;
    int have_newest;
    ch->last_rx = now;
    ch->have_rx = 1u;
    ch->stale = 0u;
    if (pending && ch->rescan == RESCAN_MOVED && ch->rescan_got < ch->rescan_need) {
        take_history(ch, index, value);
        return;
    }
    if (batched) {
        on_filtered_fd(ch, index, value, pending);
        return;
    }
    win_flush(ch); /* a classic frame after FD ones: what waits is fed first */
    if (pending) {
        if (ch->have_stash && ch->stash_index == index) {
            ch->have_stash = 0u;
            update(ch, index, ch->stash_y, 1, value);
        } else { /* FD frames batch each filter separately: the active output may follow */
            drop_early(ch);
            ch->early_index = index;
            ch->early_y = value;
            ch->have_early = 1u;
        }
        return;
    }
    have_newest = ch->have_stash || ch->have_last;
    newest = ch->have_stash ? ch->stash_index : ch->last_index;
    if (have_newest && newest - (int64_t)ch->cfg.max_bridge * d <= index && index <= newest) {
        ch->stats.late_samples++; /* repeated, or overtaken by newer ones */
        return;
    }
    feed_stash(ch);
    if (ch->have_last && index != ch->last_index + d) {
        bridge(ch, index);
    }
    if (ch->have_early && ch->early_index < index) {
        drop_early(ch); /* a pending output whose active partner is gone: it can never pair */
    }
    if (ch->rescan == RESCAN_MOVED && ch->rescan_need > 0u) {
        at_rescan_swap(ch, index);
    }
    if (wants_pending(ch, index)) {
        if (ch->have_early && ch->early_index == index) {
            ch->have_early = 0u;
            update(ch, index, value, 1, ch->early_y);
            return;
        }
        ch->stash_index = index;
        ch->stash_y = value;
        ch->have_stash = 1u;
        return;
    }
    update(ch, index, value, 0, MGW_C(0.0));
}

static void begin_call(mgw_channel *ch)
{
    ch->out.n_rows = 0u;
    ch->out.n_frames = 0u;
}

static int rejected(mgw_channel *ch)
{
    ch->stats.rejected_frames++;
    return MGW_CHANNEL_IGNORED;
}

/* ----------------------------------------------------------------------------- API */

void mgw_channel_config_default(mgw_channel_config *cfg, const mgw_mode_config *mode_cfg, uint8_t mode)
{
    mgw_frame_info info;
    if (cfg == NULL || mode_cfg == NULL) {
        return;
    }
    memset(cfg, 0, sizeof *cfg);
    cfg->mode_cfg = *mode_cfg;
    cfg->mode = mode;
    cfg->publish = 1u;
    cfg->max_retries = 3u;
    cfg->publish_every = 1u;
    cfg->ack_timeout = 25u;
    cfg->max_bridge = 64u;
    cfg->stale_after = 1000000u; /* 1 s in microseconds */
    /* E2E supervision at 5 cycle times of the DBC, in microseconds (as the Python Decoder) */
    if (mgw_frame_info_get(MGW_MSG_FILTERED_SAMPLE, mode, &info) == MGW_FRAME_OK) {
        cfg->timeout_classic = 5000u * info.cycle_ms;
    }
    if (mgw_frame_info_get(MGW_MSG_FILTERED_SAMPLE_FD, 0u, &info) == MGW_FRAME_OK) {
        cfg->timeout_fd = 5000u * info.cycle_ms;
    }
    if (mgw_frame_info_get(MGW_MSG_TUNE_ACK, 0u, &info) == MGW_FRAME_OK) {
        cfg->timeout_ack = 5000u * info.cycle_ms;
    }
    cfg->request_ids = NULL;
}

int mgw_channel_init(mgw_channel *ch, const mgw_channel_config *cfg, mgw_channel_row *rows,
                     uint32_t rows_cap, mgw_channel_frame *frames, uint32_t frames_cap)
{
    if (ch == NULL || cfg == NULL || rows == NULL || frames == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    if (cfg->mode >= MGW_NUM_MODES || cfg->publish_every == 0u || cfg->max_bridge > MGW_CHANNEL_MAX_BRIDGE) {
        return MGW_CHANNEL_ERR_CONFIG;
    }
    if (rows_cap < MGW_CHANNEL_ROWS_PER_CALL(cfg->max_bridge) ||
        frames_cap < MGW_CHANNEL_FRAMES_PER_CALL(cfg->max_bridge)) {
        return MGW_CHANNEL_ERR_BUFFER;
    }
    memset(ch, 0, sizeof *ch);
    ch->cfg = *cfg;
    if (mgw_mode_init(&ch->est, &cfg->mode_cfg) != MGW_OK) {
        return MGW_CHANNEL_ERR_CONFIG;
    }
    if (mgw_e2e_init_msg(&ch->chk, MGW_MSG_FILTERED_SAMPLE, cfg->mode, cfg->timeout_classic) != MGW_FRAME_OK ||
        mgw_e2e_init_msg(&ch->chk_crc, MGW_MSG_FILTERED_SAMPLE, cfg->mode, 0u) != MGW_FRAME_OK ||
        mgw_e2e_init_msg(&ch->chk_fd, MGW_MSG_FILTERED_SAMPLE_FD, 0u, cfg->timeout_fd) != MGW_FRAME_OK ||
        mgw_e2e_init_msg(&ch->chk_ack, MGW_MSG_TUNE_ACK, 0u, cfg->timeout_ack) != MGW_FRAME_OK ||
        mgw_e2e_init_msg(&ch->chk_rescan, MGW_MSG_RESCAN_RESULT, 0u, cfg->timeout_ack) != MGW_FRAME_OK) {
        return MGW_CHANNEL_ERR_CONFIG;
    }
    ch->own_request_ids = 1u;
    if (ch->cfg.request_ids == NULL) {
        ch->cfg.request_ids = &ch->own_request_ids;
    }
    if (*ch->cfg.request_ids == 0u) {
        *ch->cfg.request_ids = 1u;
    }
    ch->out.rows = rows;
    ch->out.frames = frames;
    ch->out.rows_cap = rows_cap;
    ch->out.frames_cap = frames_cap;
    return MGW_CHANNEL_OK;
}

int mgw_channel_filtered(mgw_channel *ch, const uint8_t *data, size_t len, uint32_t now)
{
    mgw_filtered_sample fs;
    uint8_t counter = 0u;
    int st, e2e;
    int64_t index;
    if (ch == NULL || data == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    begin_call(ch);
    ch->stats.frames++;
    st = len == MGW_CLASSIC_LEN ? mgw_unpack_filtered_sample(data, (uint8_t)len, ch->cfg.mode, &fs, &counter)
                                : MGW_FRAME_WRONG_LENGTH;
    if (st == MGW_FRAME_WRONG_LENGTH) {
        return rejected(ch);
    }
    if (st == MGW_FRAME_WRONG_CRC) {
        (void)mgw_e2e_record_wrong_crc(&ch->chk_crc);
        return rejected(ch);
    }
    e2e = mgw_e2e_check_counter(&ch->chk, counter, now, NULL);
    if (st != MGW_FRAME_OK) {
        return rejected(ch);
    }
    index = unwrap(fs.sample_index, ch->unwrap_prev, ch->have_unwrap, CLASSIC_INDEX_BITS);
    ch->unwrap_prev = index;
    ch->have_unwrap = 1u;
    if (!mgw_e2e_new_data(e2e)) {
        return rejected(ch);
    }
    on_filtered(ch, index, (mgw_real)fs.value, fs.pending != 0u, 0, now);
    return MGW_CHANNEL_OK;
}

int mgw_channel_filtered_fd(mgw_channel *ch, const mgw_filtered_sample_fd *fd, uint8_t counter,
                            int unpack_status, uint32_t now)
{
    int e2e;
    int64_t first;
    uint8_t k;
    if (ch == NULL || fd == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    begin_call(ch);
    ch->stats.frames++;
    e2e = mgw_e2e_check_counter(&ch->chk_fd, counter, now, NULL);
    if (unpack_status != MGW_FRAME_OK || fd->count > MGW_FILTERED_SAMPLE_FD_SLOTS) {
        return rejected(ch);
    }
    first = unwrap(fd->first_index, ch->unwrap_fd_prev, ch->have_unwrap_fd, FD_INDEX_BITS);
    ch->unwrap_fd_prev = first;
    ch->have_unwrap_fd = 1u;
    if (!mgw_e2e_new_data(e2e)) {
        return rejected(ch);
    }
    for (k = 0u; k < fd->count; k++) {
        on_filtered(ch, first + (int64_t)k * (int64_t)fd->index_step, (mgw_real)fd->samples[k],
                    fd->pending != 0u, 1, now);
    }
    return MGW_CHANNEL_OK;
}

int mgw_channel_ack(mgw_channel *ch, const mgw_tune_ack *ack, uint8_t counter, int unpack_status,
                    uint32_t now)
{
    int e2e;
    if (ch == NULL || ack == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    begin_call(ch);
    ch->stats.frames++;
    e2e = mgw_e2e_check_counter(&ch->chk_ack, counter, now, NULL);
    if (unpack_status != MGW_FRAME_OK || !mgw_e2e_new_data(e2e)) {
        return rejected(ch);
    }
    if (ch->request_id == 0u || ack->request_id != ch->request_id || ch->have_ack) {
        return MGW_CHANNEL_OK; /* not the answer to the retune in flight */
    }
    if (ack->ack_status != MGW_ACK_APPLIED) {
        mgw_mode_cancel_retune(&ch->est);
        clear_request(ch);
        ch->stats.tunes_abandoned++;
        return MGW_CHANNEL_OK;
    }
    /* EffectiveIndex is mod 2^32: the one nearest the request's instant */
    ch->ack_index = unwrap(ack->effective_index, ch->request_index, 1, FD_INDEX_BITS);
    ch->have_ack = 1u;
    return MGW_CHANNEL_OK;
}

int mgw_channel_rescan_result(mgw_channel *ch, const mgw_rescan_result *r, uint8_t counter,
                              int unpack_status, uint32_t now)
{
    int e2e;
    uint32_t need;
    if (ch == NULL || r == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    begin_call(ch);
    ch->stats.frames++;
    e2e = mgw_e2e_check_counter(&ch->chk_rescan, counter, now, NULL);
    if (unpack_status != MGW_FRAME_OK || !mgw_e2e_new_data(e2e)) {
        return rejected(ch);
    }
    if (ch->rescan != RESCAN_ASKED || r->request_id != ch->request_id) {
        return MGW_CHANNEL_OK; /* not the answer to the scan in flight */
    }
    if (r->outcome == MGW_RESCAN_KEPT) {
        mgw_mode_reject_reacquisition(&ch->est);
        clear_request(ch);
        ch->stats.rescans_kept++;
        return MGW_CHANNEL_OK;
    }
    if (r->outcome != MGW_RESCAN_MOVED) {
        rescan_fallback(ch, ch->have_last ? ch->last_index : ch->request_index);
        return MGW_CHANNEL_OK;
    }
    /* the accelerator's filter is at r->freq_hz now: the mode follows it */
    if (mgw_mode_retarget(&ch->est, r->freq_hz) != MGW_OK) {
        lose_transition(ch); /* beyond the node's retune range */
        return MGW_CHANNEL_OK;
    }
    need = mgw_ar2_history_needed(ch->est.cfg.estimator, ch->est.q_pending);
    if (r->history != 0u && r->history != need) {
        lose_transition(ch); /* not the history the node's estimator needs */
        return MGW_CHANNEL_OK;
    }
    ch->request_freq = r->freq_hz;
    /* History 0: the new filter runs beside the old one, as after a TuneRequest */
    ch->rescan = (r->history != 0u) ? RESCAN_MOVED : 0u;
    ch->rescan_need = r->history;
    ch->rescan_got = 0u;
    return MGW_CHANNEL_OK;
}

int mgw_channel_estimate(mgw_channel *ch, const mgw_estimate *est)
{
    if (ch == NULL || est == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    begin_call(ch);
    emit(ch, (int64_t)est->index, *est);
    return MGW_CHANNEL_OK;
}

int mgw_channel_samples(mgw_channel *ch, mgw_tracker *tracker, const mgw_real *x, size_t n,
                        size_t *consumed)
{
    size_t done = 0u, used;
    mgw_estimate e;
    if (consumed != NULL) {
        *consumed = 0u;
    }
    if (ch == NULL || tracker == NULL || (x == NULL && n > 0u)) {
        return MGW_CHANNEL_ERR_NULL;
    }
    begin_call(ch);
    /* one estimate at a time: each takes a row and at most two frames */
    while (done < n && ch->out.n_rows < ch->out.rows_cap && ch->out.n_frames + 2u <= ch->out.frames_cap) {
        used = 0u;
        size_t made = mgw_tracker_process(tracker, x + done, n - done, &e, 1u, &used);
        done += used;
        if (made == 1u) {
            emit(ch, (int64_t)e.index, e);
        }
        if (used == 0u) {
            break; /* not reached: a tracker with room for one estimate takes a sample */
        }
    }
    if (consumed != NULL) {
        *consumed = done;
    }
    return MGW_CHANNEL_OK;
}

int mgw_channel_configure(mgw_channel *ch)
{
    mgw_tune_request tr;
    uint8_t data[8];
    if (ch == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    begin_call(ch);
    tr.freq_hz = (mgw_real)(rint((double)ch->cfg.mode_cfg.f0 / TUNE_FREQ_STEP) * TUNE_FREQ_STEP);
    tr.cycles = ch->cfg.mode_cfg.cycles;
    tr.mode = ch->cfg.mode;
    tr.request_id = MGW_CHANNEL_STARTUP_REQUEST_ID;
    if (mgw_pack_tune_request(&tr, ch->counter_tune, data) < 0) {
        ch->stats.pack_failures++;
        return MGW_CHANNEL_ERR_CONFIG;
    }
    ch->counter_tune = next_counter(ch->counter_tune);
    send_frame(ch, (uint16_t)MGW_ID_TUNE_REQUEST, data);
    return MGW_CHANNEL_OK;
}

int mgw_channel_stale_due(const mgw_channel *ch, uint32_t now)
{
    uint32_t elapsed;
    if (ch == NULL || ch->stale || !ch->have_rx) {
        return 0;
    }
    /* The interval as a signed tick count (clock readings less than 2^31 ticks apart): a
       check at a reading taken before the last sample's is not late. */
    elapsed = (uint32_t)(now - ch->last_rx);
    return elapsed < 0x80000000u && elapsed > ch->cfg.stale_after;
}

int mgw_channel_mark_stale(mgw_channel *ch, int publish_mark)
{
    if (ch == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    begin_call(ch);
    ch->stale = 1u;
    ch->stats.stale_events++;
    if (ch->have_latest) {
        ch->latest.status |= MGW_ST_STALE;
        if (publish_mark && ch->cfg.publish) {
            publish(ch, ch->have_last ? ch->last_index : 0, &ch->latest);
        }
    }
    return MGW_CHANNEL_OK;
}

int mgw_channel_bus_failed(mgw_channel *ch)
{
    if (ch == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    begin_call(ch);
    ch->carry |= MGW_ST_STALE;
    return MGW_CHANNEL_OK;
}

int mgw_channel_finish(mgw_channel *ch)
{
    if (ch == NULL) {
        return MGW_CHANNEL_ERR_NULL;
    }
    begin_call(ch);
    if (ch->have_stash) {
        ch->have_stash = 0u;
        mgw_mode_cancel_retune(&ch->est);
        update(ch, ch->stash_index, ch->stash_y, 0, MGW_C(0.0));
    }
    if (ch->have_win_active && ch->win_newest_active > ch->last_index) {
        mgw_mode_cancel_retune(&ch->est); /* the partners still awaited will not come */
    }
    win_flush(ch);
    drop_early(ch);
    return MGW_CHANNEL_OK;
}

void mgw_channel_poll(mgw_channel *ch, uint32_t now)
{
    if (ch == NULL) {
        return;
    }
    (void)mgw_e2e_poll(&ch->chk, now);
    (void)mgw_e2e_poll(&ch->chk_crc, now);
    (void)mgw_e2e_poll(&ch->chk_fd, now);
    (void)mgw_e2e_poll(&ch->chk_ack, now);
    (void)mgw_e2e_poll(&ch->chk_rescan, now);
}

void mgw_channel_e2e_totals(const mgw_channel *ch, mgw_e2e_counters *total)
{
    if (ch == NULL || total == NULL) {
        return;
    }
    memset(total, 0, sizeof *total);
    mgw_e2e_counters_add(total, &ch->chk.counters);
    mgw_e2e_counters_add(total, &ch->chk_crc.counters);
    mgw_e2e_counters_add(total, &ch->chk_fd.counters);
    mgw_e2e_counters_add(total, &ch->chk_ack.counters);
    mgw_e2e_counters_add(total, &ch->chk_rescan.counters);
}
