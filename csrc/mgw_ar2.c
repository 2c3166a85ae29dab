/**
 * @file mgw_ar2.c
 * @brief AR(2) estimators (RIV and LS) in information form with forgetting.
 */
#include "mgw_ar2.h"

#include <string.h>

static void flush_statistics(mgw_ar2 *e)
{
    memset(e->R, 0, sizeof e->R);
    memset(e->r, 0, sizeof e->r);
    memset(e->g0, 0, sizeof e->g0);
    memset(e->g1, 0, sizeof e->g1);
    e->yy = MGW_C(0.0);
    e->ee = MGW_C(0.0);
    e->w1 = MGW_C(0.0);
    e->w2 = MGW_C(0.0);
    e->fast = MGW_C(0.0);
    memset(e->G, 0, sizeof e->G);
    memset(e->gr, 0, sizeof e->gr);
    memset(e->Gs, 0, sizeof e->Gs);
    memset(e->grs, 0, sizeof e->grs);
    e->guide_ok = 0;
    e->guide_short_ok = 0;
    e->scount = 0u;
    e->spos = 0u;
    e->updates = 0u;
}

uint32_t mgw_ar2_history_needed(int method, uint32_t q)
{
    return (method == MGW_EST_LS) ? 2u : q + 3u;
}

int mgw_ar2_init(mgw_ar2 *e, int method, mgw_real lambda, uint32_t q, const mgw_real theta0[2])
{
    if (e == NULL) {
        return MGW_ERR_NULL;
    }
    if (method != MGW_EST_RIV && method != MGW_EST_LS) {
        return MGW_ERR_ESTIMATOR;
    }
    if (!(lambda > MGW_C(0.0)) || !(lambda <= MGW_C(1.0))) {
        return MGW_ERR_MEMORY;
    }
    if (q + 3u > MGW_MAX_HIST) {
        return MGW_ERR_TAPS;
    }
    memset(e, 0, sizeof *e);
    e->method = method;
    e->lambda = lambda;
    e->q = q;
    e->fast_lambda = MGW_EXP(MGW_LOG(lambda) * MGW_FAST_MEMORY_FACTOR);
    e->short_lambda = MGW_EXP(MGW_LOG(lambda) * MGW_GUIDE_SHORT_FACTOR);
    if (theta0 != NULL) {
        e->theta[0] = theta0[0];
        e->theta[1] = theta0[1];
    }
    flush_statistics(e);
    return MGW_OK;
}

void mgw_ar2_set_history(mgw_ar2 *e, const mgw_real *hist, uint32_t n, uint32_t q)
{
    uint32_t i;
    if (n > MGW_MAX_HIST) {
        hist += n - MGW_MAX_HIST;
        n = MGW_MAX_HIST;
    }
    for (i = 0u; i < n; ++i) {
        e->hist[i] = hist[i];
    }
    e->hpos = n % MGW_MAX_HIST;
    e->hcount = n;
    e->q = q;
}

static void push_history(mgw_ar2 *e, mgw_real y)
{
    e->hist[e->hpos] = y;
    e->hpos = (e->hpos + 1u) % MGW_MAX_HIST;
    if (e->hcount < MGW_MAX_HIST) {
        ++e->hcount;
    }
}

/* cos of the pole angle of the least-squares fit in (G, gr); 0 when it is singular or has no
   complex pole pair. */
static int guide_cos(const mgw_real G[3], const mgw_real gr[2], mgw_real *c)
{
    mgw_real det = G[0] * G[2] - G[1] * G[1], th1, th2;
    if (!(det > MGW_SINGULAR_EPS * (G[0] * G[0] + G[2] * G[2]))) {
        return 0;
    }
    th1 = (G[2] * gr[0] - G[1] * gr[1]) / det;
    th2 = (G[0] * gr[1] - G[1] * gr[0]) / det;
    if (!(-th2 > MGW_C(0.0))) {
        return 0;
    }
    *c = th1 / (MGW_C(2.0) * MGW_SQRT(-th2));
    return MGW_FABS(*c) < MGW_C(1.0);
}

void mgw_ar2_discount(mgw_ar2 *e, mgw_real keep)
{
    mgw_real a;
    unsigned i;
    if (!(e->w1 > keep)) {
        return;
    }
    a = keep / e->w1;
    for (i = 0u; i < 4u; ++i) {
        e->R[i] = a * e->R[i];
        e->g1[i] = a * e->g1[i];
    }
    for (i = 0u; i < 3u; ++i) {
        e->g0[i] = a * e->g0[i];
        e->G[i] = a * e->G[i];
    }
    for (i = 0u; i < 2u; ++i) {
        e->r[i] = a * e->r[i];
        e->gr[i] = a * e->gr[i];
    }
    e->yy = a * e->yy;
    e->ee = a * e->ee;
    e->w1 = a * e->w1;
    e->w2 = a * a * e->w2;
}

/* Covariance of the parameters from the accumulated statistics; returns status bits. */
static uint32_t parameter_covariance(mgw_ar2 *e, const mgw_real inv[4])
{
    mgw_real scale = e->w2 / e->w1;
    uint32_t status = 0u;

    if (e->method == MGW_EST_LS) {
        mgw_real s2 = e->ee / e->w1;
        /* R is symmetric: inv[1] == inv[2] up to rounding; use their mean. */
        e->cov[0] = s2 * scale * inv[0];
        e->cov[1] = s2 * scale * MGW_C(0.5) * (inv[1] + inv[2]);
        e->cov[2] = s2 * scale * inv[3];
    } else {
        mgw_real o11 = e->g0[0] + e->g1[0] + e->g1[0];
        mgw_real o12 = e->g0[1] + e->g1[1] + e->g1[2];
        mgw_real o22 = e->g0[2] + e->g1[3] + e->g1[3];
        mgw_real a, b, c, d;
        if (!(o11 > MGW_C(0.0)) || !(o22 > MGW_C(0.0)) ||
            !(o11 * o22 - o12 * o12 > MGW_SINGULAR_EPS * o11 * o22)) {
            o11 = e->g0[0];
            o12 = e->g0[1];
            o22 = e->g0[2];
            status |= MGW_ST_COV_FALLBACK;
        }
        /* cov = inv * Omega * inv^T, Omega symmetric */
        a = inv[0] * o11 + inv[1] * o12; /* (inv Omega) row 0 */
        b = inv[0] * o12 + inv[1] * o22;
        c = inv[2] * o11 + inv[3] * o12; /* row 1 */
        d = inv[2] * o12 + inv[3] * o22;
        e->cov[0] = scale * (a * inv[0] + b * inv[1]);
        e->cov[1] = scale * (a * inv[2] + b * inv[3]);
        e->cov[2] = scale * (c * inv[2] + d * inv[3]);
    }
    return status;
}

/* The sum of the last min(scount, q) scores, newest first, in two runs of the ring: back from
   spos to its start, then back from its end. */
static void score_sum(const mgw_ar2 *e, mgw_real u[2])
{
    uint32_t n = (e->scount < e->q) ? e->scount : e->q;
    uint32_t near = (n < e->spos) ? n : e->spos, j;
    const mgw_real(*s)[2] = e->sring;
    mgw_real u0 = MGW_C(0.0), u1 = MGW_C(0.0);
    for (j = e->spos; j > e->spos - near; --j) {
        u0 += s[j - 1u][0];
        u1 += s[j - 1u][1];
    }
    for (j = MGW_MAX_HIST; j > MGW_MAX_HIST - (n - near); --j) {
        u0 += s[j - 1u][0];
        u1 += s[j - 1u][1];
    }
    u[0] = u0;
    u[1] = u1;
}

uint32_t mgw_ar2_update(mgw_ar2 *e, mgw_real y)
{
    const mgw_real lam = e->lambda;
    mgw_real phi[2], z[2], s[2], u[2] = {MGW_C(0.0), MGW_C(0.0)}, det, norm, res;
    mgw_real inv[4] = {MGW_C(0.0), MGW_C(0.0), MGW_C(0.0), MGW_C(0.0)};
    uint32_t status = 0u;

    if (e->hcount < mgw_ar2_history_needed(e->method, e->q)) {
        push_history(e, y);
        return MGW_ST_WARMUP;
    }
    phi[0] = mgw_ar2_past(e, 1u);
    phi[1] = mgw_ar2_past(e, 2u);
    if (e->method == MGW_EST_LS) {
        z[0] = phi[0];
        z[1] = phi[1];
    } else {
        z[0] = mgw_ar2_past(e, e->q + 1u);
        z[1] = mgw_ar2_past(e, e->q + 2u);
    }

    e->R[0] = lam * e->R[0] + z[0] * phi[0];
    e->R[1] = lam * e->R[1] + z[0] * phi[1];
    e->R[2] = lam * e->R[2] + z[1] * phi[0];
    e->R[3] = lam * e->R[3] + z[1] * phi[1];
    e->r[0] = lam * e->r[0] + z[0] * y;
    e->r[1] = lam * e->r[1] + z[1] * y;
    {
        const mgw_real ls = e->short_lambda;
        e->G[0] = lam * e->G[0] + phi[0] * phi[0];
        e->G[1] = lam * e->G[1] + phi[0] * phi[1];
        e->G[2] = lam * e->G[2] + phi[1] * phi[1];
        e->gr[0] = lam * e->gr[0] + phi[0] * y;
        e->gr[1] = lam * e->gr[1] + phi[1] * y;
        e->Gs[0] = ls * e->Gs[0] + phi[0] * phi[0];
        e->Gs[1] = ls * e->Gs[1] + phi[0] * phi[1];
        e->Gs[2] = ls * e->Gs[2] + phi[1] * phi[1];
        e->grs[0] = ls * e->grs[0] + phi[0] * y;
        e->grs[1] = ls * e->grs[1] + phi[1] * y;
    }
    e->yy = lam * e->yy + y * y;
    e->fast = e->fast_lambda * e->fast + (MGW_C(1.0) - e->fast_lambda) * (y * y);
    e->w1 = lam * e->w1 + MGW_C(1.0);
    e->w2 = lam * lam * e->w2 + MGW_C(1.0);
    ++e->updates;

    if (!isfinite(e->yy + e->ee + e->R[0] + e->R[1] + e->R[2] + e->R[3] + e->g0[0] + e->g0[2])) {
        /* Overflow somewhere: start the statistics afresh rather than carry inf or NaN. */
        flush_statistics(e);
        push_history(e, y);
        return MGW_ST_NO_EXCITATION;
    }
    if (!(e->yy > MGW_TINY * e->w1)) {
        /* No signal at all: drop the statistics before they decay into denormals. */
        flush_statistics(e);
        push_history(e, y);
        return MGW_ST_NO_EXCITATION;
    }

    /* Excitation stopped: the sums only decay, theta would be a stale one reported as new. */
    if (e->fast < MGW_SILENCE_RATIO * (e->yy / e->w1)) {
        status |= MGW_ST_NO_EXCITATION;
    }
    det = e->R[0] * e->R[3] - e->R[1] * e->R[2];
    norm = e->R[0] * e->R[0] + e->R[1] * e->R[1] + e->R[2] * e->R[2] + e->R[3] * e->R[3];
    if (MGW_FABS(det) > MGW_SINGULAR_EPS * norm) {
        inv[0] = e->R[3] / det;
        inv[1] = -e->R[1] / det;
        inv[2] = -e->R[2] / det;
        inv[3] = e->R[0] / det;
        e->theta[0] = inv[0] * e->r[0] + inv[1] * e->r[1];
        e->theta[1] = inv[2] * e->r[0] + inv[3] * e->r[1];
    } else {
        status |= MGW_ST_NO_EXCITATION;
    }

    /* a posteriori residual and score */
    res = y - e->theta[0] * phi[0] - e->theta[1] * phi[1];
    s[0] = z[0] * res;
    s[1] = z[1] * res;
    e->ee = lam * e->ee + res * res;
    if (e->method == MGW_EST_RIV) {
        score_sum(e, u);
        e->g0[0] = lam * e->g0[0] + s[0] * s[0];
        e->g0[1] = lam * e->g0[1] + s[0] * s[1];
        e->g0[2] = lam * e->g0[2] + s[1] * s[1];
        e->g1[0] = lam * e->g1[0] + s[0] * u[0];
        e->g1[1] = lam * e->g1[1] + s[0] * u[1];
        e->g1[2] = lam * e->g1[2] + s[1] * u[0];
        e->g1[3] = lam * e->g1[3] + s[1] * u[1];
        e->sring[e->spos][0] = s[0];
        e->sring[e->spos][1] = s[1];
        e->spos = (e->spos + 1u) % MGW_MAX_HIST;
        if (e->scount < MGW_MAX_HIST) {
            ++e->scount;
        }
    }
    if ((status & MGW_ST_NO_EXCITATION) == 0u) {
        status |= parameter_covariance(e, inv);
    }
    e->guide_ok = guide_cos(e->G, e->gr, &e->guide);
    e->guide_short_ok = guide_cos(e->Gs, e->grs, &e->guide_short);
    push_history(e, y);
    return status;
}
