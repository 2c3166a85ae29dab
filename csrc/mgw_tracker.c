/**
 * @file mgw_tracker.c
 * @brief Decimating wavelet filter bank feeding one mgw_mode.
 */
#include "mgw_tracker.h"

#include "mgw_rescan.h"

int mgw_tracker_init(mgw_tracker *t, const mgw_mode_config *cfg)
{
    int rc;
    if (t == NULL || cfg == NULL) {
        return MGW_ERR_NULL;
    }
    rc = mgw_mode_init(&t->mode, cfg);
    if (rc != MGW_OK) {
        return rc;
    }
    rc = mgw_wavelet_design(&t->filt[0], cfg->fs, cfg->f0, cfg->cycles);
    if (rc != MGW_OK) {
        return rc;
    }
    mgw_ring_reset(&t->ring);
    t->active = 0u;
    t->pending = 0;
    t->phase = 0u;
    t->index = 0u;
    return MGW_OK;
}

/* A re-acquisition's new filter where the scan of the ring finds the mode (mgw_rescan.h), or
   none when the mode is still at the centre. */
static int rescan(mgw_tracker *t)
{
    mgw_mode *m = &t->mode;
    const mgw_mode_config *cfg = &m->cfg;
    const mgw_real wanted = MGW_CEIL(MGW_RESCAN_MEMORIES * cfg->memory_s / m->td);
    mgw_real f = mgw_rescan(&t->ring, &t->filt[1u - t->active], cfg->fs, cfg->cycles, m->decim,
                            (wanted < MGW_C(4294967295.0)) ? (uint32_t)wanted : 0xFFFFFFFFu, m->td,
                            m->fw, m->fw_pending, m->fw_min, m->fw_max);

    if (f < m->fw_min) {
        f = m->fw_min;
    } else if (f > m->fw_max) {
        f = m->fw_max;
    }
    /* the old centre: the mode has not left (an accelerator's scan says so by RescanResult's
       Kept, docs/protocol.md; any other centre is a move, as it is there) */
    if (!(MGW_FABS(f - m->fw) > MGW_C(0.0))) {
        mgw_mode_reject_reacquisition(m);
        return 0;
    }
    (void)mgw_mode_retarget(m, f); /* f is inside the range: it cannot fail */
    return 1;
}

/* The new filter's history from the ring, so that a re-acquisition swaps at once; 0 when the
   ring is too short for it or an output is out of range (the outputs then come one by one). */
static int history_now(mgw_tracker *t)
{
    mgw_mode *m = &t->mode;
    const mgw_wavelet *w = &t->filt[1u - t->active];
    const uint32_t need = mgw_ar2_history_needed(m->cfg.estimator, m->q_pending);
    uint32_t j;

    if (need > MGW_MAX_HIST || (uint64_t)(need - 1u) * m->decim + w->len > MGW_MAX_TAPS) {
        return 0;
    }
    for (j = 0u; j < need; ++j) {
        mgw_real y = mgw_wavelet_apply_back(w, &t->ring, (need - 1u - j) * m->decim);
        if (!(MGW_FABS(y) <= MGW_HUGE)) {
            return 0;
        }
        m->phist[j] = y;
    }
    return mgw_mode_retune_now(m, m->phist, need) == MGW_OK;
}

/* The mode asked for a retune: start the pending filter (a re-acquisition: where the scan
   finds the mode, swapped at once). */
static void start_retune(mgw_tracker *t)
{
    mgw_mode *m = &t->mode;
    const int reacquiring = m->reacquiring && m->cfg.rescan;

    if (reacquiring && !rescan(t)) {
        return;
    }
    if (mgw_wavelet_design(&t->filt[1u - t->active], m->cfg.fs, m->fw_pending, m->cfg.cycles) !=
        MGW_OK) {
        mgw_mode_cancel_retune(m);
        return;
    }
    if (reacquiring && history_now(t)) {
        t->active = 1u - t->active;
        return;
    }
    t->pending = 1;
}

size_t mgw_tracker_max_estimates(const mgw_tracker *t, size_t n)
{
    return ((size_t)t->phase + n) / t->mode.decim;
}

size_t mgw_tracker_process(mgw_tracker *t, const mgw_real *x, size_t n, mgw_estimate *out,
                           size_t cap, size_t *consumed)
{
    const uint32_t d = t->mode.decim;
    size_t i = 0u, k = 0u;

    while (i < n) {
        const uint32_t need = d - t->phase; /* inputs up to the next decimated instant */
        const uint32_t take = (n - i < need) ? (uint32_t)(n - i) : need;
        mgw_real y, yp = MGW_C(0.0);
        int action;

        if (take == need && k == cap) {
            break; /* the estimate of this instant would not fit */
        }
        if (mgw_ring_append(&t->ring, x + i, take) != 0u) {
            mgw_mode_flag(&t->mode, MGW_ST_BAD_INPUT);
        }
        i += take;
        t->index += take;
        t->phase += take;
        if (t->phase < d) {
            break; /* the block ended between two instants */
        }
        t->phase = 0u;
        y = mgw_wavelet_apply(&t->filt[t->active], &t->ring);
        if (t->pending) {
            yp = mgw_wavelet_apply(&t->filt[1u - t->active], &t->ring);
        }
        action = mgw_mode_update(&t->mode, y, yp, t->pending, &out[k]);
        out[k].index = t->index - 1u;
        ++k;
        if (action == MGW_ACT_START) {
            start_retune(t);
        } else if (action == MGW_ACT_SWAP) {
            t->active = 1u - t->active;
            t->pending = 0;
        }
    }
    if (consumed != NULL) {
        *consumed = i;
    }
    return k;
}
