/**
 * @file mgw_tracker.c
 * @brief Decimating wavelet filter bank feeding one mgw_mode.
 */
#include "mgw_tracker.h"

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
            if (mgw_wavelet_design(&t->filt[1u - t->active], t->mode.cfg.fs, t->mode.fw_pending,
                                   t->mode.cfg.cycles) == MGW_OK) {
                t->pending = 1;
            } else {
                mgw_mode_cancel_retune(&t->mode);
            }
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
