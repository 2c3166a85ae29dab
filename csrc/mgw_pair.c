/**
 * @file mgw_pair.c
 * @brief Recursive AR(4) instrumental-variable fit of a mode pair and its split into two modes.
 */
#include "mgw_pair.h"

#include <string.h>

#define N 4u
/* invert4's relative pivot threshold (it works in double: the double build's MGW_SINGULAR_EPS). */
#define PAIR_SINGULAR_EPS 1e-10
/* The long-run covariance's lag tapers tried in turn (weights 1 - taper |j| / (q + 1); 1 is
   Bartlett's). Not 0 first: untapered, the estimate of a nearly singular long-run covariance
   is positive definite yet too small now and then (z-scores of 5 in 32 runs on the wing). */
#define PAIR_TAPERS 4u
static const mgw_real pair_taper[PAIR_TAPERS] = {MGW_C(0.25), MGW_C(0.5), MGW_C(0.75), MGW_C(1.0)};
/* Bairstow: iterations per attempt and the relative step that counts as converged. */
#define BAIRSTOW_MAX_ITER 60u
#ifdef MGW_USE_FLOAT
#define BAIRSTOW_TOL MGW_C(1e-6)
#else
#define BAIRSTOW_TOL MGW_C(1e-13)
#endif

void mgw_pair_config_default(mgw_pair_config *cfg, mgw_real fs, mgw_real f_lo, mgw_real f_hi)
{
    cfg->fs = fs;
    cfg->f_lo = f_lo;
    cfg->f_hi = f_hi;
    cfg->memory_s = MGW_C(20.0);
    cfg->samples_per_period = MGW_C(5.0);
    cfg->lag = 4u;
    cfg->instruments = 12u;
}

/* (u, v) of z^2 + u z + v whose roots are the mode (f, zeta) sampled every td. */
static void factor_of(mgw_real f, mgw_real zeta, mgw_real td, mgw_real *u, mgw_real *v)
{
    mgw_real w = MGW_C(2.0) * MGW_PI * f;
    mgw_real a = MGW_EXP(-zeta * w * td);
    *u = MGW_C(-2.0) * a * MGW_COS(w * MGW_SQRT(MGW_C(1.0) - zeta * zeta) * td);
    *v = a * a;
}

/* AR(4) coefficients of the product of the two factors. */
static void theta_of(const mgw_real uv[4], mgw_real th[4])
{
    th[0] = -(uv[0] + uv[2]);
    th[1] = -(uv[1] + uv[3] + uv[0] * uv[2]);
    th[2] = -(uv[0] * uv[3] + uv[2] * uv[1]);
    th[3] = -(uv[1] * uv[3]);
}

static void flush(mgw_pair *p)
{
    memset(p->R, 0, sizeof p->R);
    memset(p->r, 0, sizeof p->r);
    memset(p->g0, 0, sizeof p->g0);
    memset(p->ge, 0, sizeof p->ge);
    memset(p->cy, 0, sizeof p->cy);
    p->yy = p->w1 = p->w2 = p->fast = MGW_C(0.0);
    p->spos = p->scount = 0u;
}

int mgw_pair_init(mgw_pair *p, const mgw_pair_config *cfg)
{
    mgw_real d;
    if (p == NULL || cfg == NULL) {
        return MGW_ERR_NULL;
    }
    if (!(cfg->fs > MGW_C(0.0)) || !isfinite(cfg->fs)) {
        return MGW_ERR_FS;
    }
    if (!(cfg->f_lo > MGW_C(0.0)) || !(cfg->f_lo < cfg->f_hi) || !(cfg->f_hi < MGW_C(0.5) * cfg->fs)) {
        return MGW_ERR_FREQ;
    }
    if (!(cfg->samples_per_period >= MGW_SPP_MIN) || !(cfg->samples_per_period <= MGW_SPP_MAX)) {
        return MGW_ERR_SPP;
    }
    if (cfg->lag > MGW_PAIR_MAX_LAG || cfg->instruments < N || cfg->instruments > MGW_PAIR_MAX_INST) {
        return MGW_ERR_TAPS;
    }
    memset(p, 0, sizeof *p);
    p->cfg = *cfg;
    d = MGW_FLOOR(cfg->fs / (cfg->samples_per_period * cfg->f_hi) + MGW_C(0.5));
    p->decim = (d < MGW_C(1.0)) ? 1u : (d < MGW_C(4294967295.0)) ? (uint32_t)d : 0xFFFFFFFFu;
    p->td = (mgw_real)p->decim / cfg->fs;
    if (!(cfg->f_hi < MGW_C(0.5) / p->td)) {
        return MGW_ERR_FREQ;
    }
    if (!(cfg->memory_s >= p->td)) {
        return MGW_ERR_MEMORY; /* NaN too; +inf is allowed: no forgetting (lambda = 1) */
    }
    p->lambda = MGW_EXP(-p->td / cfg->memory_s);
    p->fast_lambda = MGW_EXP(MGW_LOG(p->lambda) * MGW_FAST_MEMORY_FACTOR);
    factor_of(cfg->f_lo, MGW_C(0.05), p->td, &p->uv0[0], &p->uv0[1]);
    factor_of(cfg->f_hi, MGW_C(0.05), p->td, &p->uv0[2], &p->uv0[3]);
    memcpy(p->uv, p->uv0, sizeof p->uv);
    theta_of(p->uv0, p->theta);
    flush(p);
    return MGW_OK;
}

size_t mgw_pair_max_estimates(const mgw_pair *p, size_t n)
{
    return ((size_t)p->phase + n) / p->decim;
}

static mgw_real past(const mgw_pair *p, uint32_t k)
{
    return p->hist[(p->hpos + MGW_PAIR_HIST - k) % MGW_PAIR_HIST];
}

static void push(mgw_pair *p, mgw_real y)
{
    p->hist[p->hpos] = y;
    p->hpos = (p->hpos + 1u) % MGW_PAIR_HIST;
    if (p->hcount < MGW_PAIR_HIST) {
        ++p->hcount;
    }
}

/* inv = a^{-1} by Gauss-Jordan elimination with partial pivoting, in double in both builds (the
   normal equations R^T R square the condition number of R: in float, more than 5 samples per
   period made them singular); 0 if a pivot is not above PAIR_SINGULAR_EPS times the largest
   entry of a (a is left as it was). */
static int invert4(const double a[16], double inv[16])
{
    double m[16], big = 0.0;
    uint32_t i, j, k;
    memcpy(m, a, sizeof m);
    for (i = 0u; i < 16u; ++i) {
        inv[i] = (i % 5u == 0u) ? 1.0 : 0.0;
        if (fabs(a[i]) > big) {
            big = fabs(a[i]);
        }
    }
    if (!(big > 0.0) || !isfinite(big)) {
        return 0;
    }
    for (k = 0u; k < N; ++k) {
        uint32_t piv = k;
        double pv;
        for (i = k + 1u; i < N; ++i) {
            if (fabs(m[i * N + k]) > fabs(m[piv * N + k])) {
                piv = i;
            }
        }
        if (!(fabs(m[piv * N + k]) > PAIR_SINGULAR_EPS * big)) {
            return 0;
        }
        if (piv != k) {
            for (j = 0u; j < N; ++j) {
                double t = m[k * N + j];
                m[k * N + j] = m[piv * N + j];
                m[piv * N + j] = t;
                t = inv[k * N + j];
                inv[k * N + j] = inv[piv * N + j];
                inv[piv * N + j] = t;
            }
        }
        pv = m[k * N + k];
        for (j = 0u; j < N; ++j) {
            m[k * N + j] /= pv;
            inv[k * N + j] /= pv;
        }
        for (i = 0u; i < N; ++i) {
            double f;
            if (i == k) {
                continue;
            }
            f = m[i * N + k];
            for (j = 0u; j < N; ++j) {
                m[i * N + j] -= f * m[k * N + j];
                inv[i * N + j] -= f * inv[k * N + j];
            }
        }
    }
    return 1;
}

/* out = a b c^T, all 4 x 4 row major (b symmetric in the uses here, not required). */
static void sandwich(const mgw_real a[16], const mgw_real b[16], const mgw_real c[16], mgw_real scale,
                     mgw_real out[16])
{
    mgw_real ab[16];
    uint32_t i, j, k;
    for (i = 0u; i < N; ++i) {
        for (j = 0u; j < N; ++j) {
            mgw_real s = MGW_C(0.0);
            for (k = 0u; k < N; ++k) {
                s += a[i * N + k] * b[k * N + j];
            }
            ab[i * N + j] = s;
        }
    }
    for (i = 0u; i < N; ++i) {
        for (j = 0u; j < N; ++j) {
            mgw_real s = MGW_C(0.0);
            for (k = 0u; k < N; ++k) {
                s += ab[i * N + k] * c[j * N + k];
            }
            out[i * N + j] = scale * s;
        }
    }
}

/* Bairstow's iteration for a factor z^2 + u z + v of z^4 + c1 z^3 + c2 z^2 + c3 z + c4 from
   (*u, *v); the cofactor z^2 + pu z + pv. 1 when converged. */
static int bairstow(const mgw_real c[4], mgw_real *u, mgw_real *v, mgw_real *pu, mgw_real *pv)
{
    mgw_real uu = *u, vv = *v;
    uint32_t it;
    for (it = 0u; it < BAIRSTOW_MAX_ITER; ++it) {
        /* A = (z^2 + u z + v)(z^2 + p z + s) + R z + S */
        mgw_real p = c[0] - uu;
        mgw_real s = c[1] - vv - uu * p;
        mgw_real rr = c[2] - (uu * s + vv * p);
        mgw_real ss = c[3] - vv * s;
        mgw_real ru = -(s + uu * (uu - p) - vv), rv = uu - p;
        mgw_real su = -vv * (uu - p), sv = vv - s;
        mgw_real det = ru * sv - rv * su, du, dv;
        if (!(MGW_FABS(det) > MGW_C(0.0)) || !isfinite(det)) {
            return 0;
        }
        du = -(rr * sv - rv * ss) / det;
        dv = -(ru * ss - rr * su) / det;
        uu += du;
        vv += dv;
        if (!isfinite(uu) || !isfinite(vv)) {
            return 0;
        }
        if (MGW_FABS(du) + MGW_FABS(dv) <= BAIRSTOW_TOL * (MGW_C(1.0) + MGW_FABS(uu) + MGW_FABS(vv))) {
            *u = uu;
            *v = vv;
            *pu = c[0] - uu;
            *pv = c[1] - vv - uu * (c[0] - uu);
            return 1;
        }
    }
    return 0;
}

/* The last valid parameters of a mode, or its start frequency, flagged held. */
static void held(const mgw_pair *p, uint32_t k, uint32_t status, mgw_pair_estimate *out)
{
    if (p->have_last[k]) {
        out->freq_hz[k] = p->last[k].freq_hz;
        out->damping[k] = p->last[k].damping;
        out->freq_sigma_hz[k] = p->last[k].freq_sigma_hz;
        out->damping_sigma[k] = p->last[k].damping_sigma;
    } else {
        out->freq_hz[k] = (k == 0u) ? p->cfg.f_lo : p->cfg.f_hi;
        out->damping[k] = MGW_C(0.0);
        out->freq_sigma_hz[k] = out->freq_hz[k];
        out->damping_sigma[k] = MGW_C(1.0);
    }
    out->status[k] = status | MGW_ST_HELD;
}

/* 1 when the symmetric 4 x 4 matrix a is positive definite (a Cholesky attempt whose pivots
   stay above MGW_SINGULAR_EPS times their diagonal entry). */
static int positive_definite4(const mgw_real a[16])
{
    mgw_real l[16];
    uint32_t i, j, k;
    memset(l, 0, sizeof l);
    for (j = 0u; j < N; ++j) {
        mgw_real d = a[j * N + j];
        for (k = 0u; k < j; ++k) {
            d -= l[j * N + k] * l[j * N + k];
        }
        if (!(d > MGW_SINGULAR_EPS * a[j * N + j])) {
            return 0;
        }
        l[j * N + j] = MGW_SQRT(d);
        for (i = j + 1u; i < N; ++i) {
            mgw_real t = a[i * N + j];
            for (k = 0u; k < j; ++k) {
                t -= l[i * N + k] * l[j * N + k];
            }
            l[i * N + j] = t / l[j * N + j];
        }
    }
    return 1;
}

/* out (4 x 4) = scale a B a^T, a 4 x K, B_jk = b[j rs + k cs + |j - k| ds]: a K x K row-major
   matrix (rs K, cs 1, ds 0), or the symmetric Toeplitz matrix of K values (rs 0, cs 0, ds 1). */
static void sandwich_k(const mgw_real *a, const mgw_real *b, uint32_t rs, uint32_t cs, uint32_t ds, uint32_t K,
                       mgw_real scale, mgw_real out[16])
{
    uint32_t i, j, k;
    for (i = 0u; i < N; ++i) {
        mgw_real ab[MGW_PAIR_MAX_INST];
        for (k = 0u; k < K; ++k) {
            mgw_real t = MGW_C(0.0);
            for (j = 0u; j < K; ++j) {
                t += a[i * K + j] * b[j * rs + k * cs + (j > k ? j - k : k - j) * ds];
            }
            ab[k] = t;
        }
        for (j = 0u; j < N; ++j) {
            mgw_real t = MGW_C(0.0);
            for (k = 0u; k < K; ++k) {
                t += ab[k] * a[j * K + k];
            }
            out[i * N + j] = scale * t;
        }
    }
}

/* Regression update; status bits common to both modes. */
static uint32_t regress(mgw_pair *p, mgw_real y)
{
    const mgw_real lam = p->lambda;
    const uint32_t q = p->cfg.lag, K = p->cfg.instruments;
    mgw_real phi[N], z[MGW_PAIR_MAX_INST], s[MGW_PAIR_MAX_INST];
    double m[16], minv[16], b[N];
    mgw_real res, total = MGW_C(0.0);
    uint32_t i, j, k, n, status = 0u;
    int solved;

    for (i = 0u; i < N; ++i) {
        phi[i] = past(p, i + 1u);
    }
    for (i = 0u; i < K; ++i) {
        z[i] = past(p, q + i + 1u);
    }
    for (i = 0u; i < K; ++i) {
        for (j = 0u; j < N; ++j) {
            p->R[i * N + j] = lam * p->R[i * N + j] + z[i] * phi[j];
        }
        p->r[i] = lam * p->r[i] + z[i] * y;
    }
    p->yy = lam * p->yy + y * y;
    p->fast = p->fast_lambda * p->fast + (MGW_C(1.0) - p->fast_lambda) * (y * y);
    p->w1 = lam * p->w1 + MGW_C(1.0);
    p->w2 = lam * lam * p->w2 + MGW_C(1.0);
    for (i = 0u; i < K * N; ++i) {
        total += p->R[i];
    }
    for (i = 0u; i < K * K; ++i) {
        total += p->g0[i];
    }
    if (!isfinite(total + p->yy) || !(p->yy > MGW_TINY * p->w1)) {
        flush(p); /* overflow, or no signal at all: start afresh */
        return MGW_ST_NO_EXCITATION;
    }
    if (p->lambda < MGW_C(1.0) && p->fast < MGW_SILENCE_RATIO * (p->yy / p->w1)) {
        /* (without forgetting there is no short-term power: a batch fit sees all its data) */
        status |= MGW_ST_NO_EXCITATION;
    }
    /* the normal equations of the over-determined IV, (R^T R) th = R^T r, in double */
    for (i = 0u; i < N; ++i) {
        double t = 0.0;
        for (j = 0u; j < N; ++j) {
            double c = 0.0;
            for (k = 0u; k < K; ++k) {
                c += (double)p->R[k * N + i] * (double)p->R[k * N + j];
            }
            m[i * N + j] = c;
        }
        for (k = 0u; k < K; ++k) {
            t += (double)p->R[k * N + i] * (double)p->r[k];
        }
        b[i] = t;
    }
    solved = invert4(m, minv);
    if (solved) {
        for (i = 0u; i < N; ++i) {
            double t = 0.0;
            for (j = 0u; j < N; ++j) {
                t += minv[i * N + j] * b[j];
            }
            p->theta[i] = (mgw_real)t;
        }
    } else {
        status |= MGW_ST_NO_EXCITATION;
    }
    /* a posteriori residual; its autocovariances to lag q, the response's to lag q + K - 1,
       the scores' lag-0 sum */
    res = y;
    for (i = 0u; i < N; ++i) {
        res -= p->theta[i] * phi[i];
    }
    for (i = 0u; i < K; ++i) {
        s[i] = z[i] * res;
    }
    n = (p->scount < q) ? p->scount : q;
    p->ge[0] = lam * p->ge[0] + res * res;
    for (k = 1u; k <= q; ++k) {
        mgw_real prev = (k <= n) ? p->eres[(p->spos + MGW_PAIR_MAX_LAG - k) % MGW_PAIR_MAX_LAG] : MGW_C(0.0);
        p->ge[k] = lam * p->ge[k] + res * prev;
    }
    p->cy[0] = lam * p->cy[0] + y * y;
    for (k = 1u; k < q + K; ++k) {
        p->cy[k] = lam * p->cy[k] + y * past(p, k);
    }
    for (i = 0u; i < K; ++i) {
        for (j = 0u; j < K; ++j) {
            p->g0[i * K + j] = lam * p->g0[i * K + j] + s[i] * s[j];
        }
    }
    if (q > 0u) {
        p->eres[p->spos] = res;
        p->spos = (p->spos + 1u) % MGW_PAIR_MAX_LAG;
        if (p->scount < MGW_PAIR_MAX_LAG) {
            ++p->scount;
        }
    }
    if ((status & MGW_ST_NO_EXCITATION) == 0u) {
        mgw_real a[N * MGW_PAIR_MAX_INST];
        uint32_t attempt;
        /* A = (R^T R)^{-1} R^T (4 x K) */
        for (i = 0u; i < N; ++i) {
            for (k = 0u; k < K; ++k) {
                double t = 0.0;
                for (j = 0u; j < N; ++j) {
                    t += minv[i * N + j] * (double)p->R[k * N + j];
                }
                a[i * K + k] = (mgw_real)t;
            }
        }
        /* cov = (W2 / W1) A Omega A^T: Omega from the autocovariances with the lag weights
           1 - taper |j| / (q + 1), the lightest taper first, then more (to Bartlett's), then
           the scores' lag-0 sum: the first that gives a positive definite cov */
        for (attempt = 0u; attempt < PAIR_TAPERS + 1u; ++attempt) {
            if (attempt < PAIR_TAPERS) {
                /* Omega is symmetric Toeplitz: Omega_ab = T(|b - a|) */
                mgw_real toe[MGW_PAIR_MAX_INST];
                uint32_t d;
                for (d = 0u; d < K; ++d) {
                    mgw_real t = MGW_C(0.0);
                    int l;
                    for (l = -(int)q; l <= (int)q; ++l) {
                        int lag = l + (int)d;
                        uint32_t al = (uint32_t)(l < 0 ? -l : l);
                        mgw_real wgt = MGW_C(1.0) - pair_taper[attempt] * (mgw_real)al / (mgw_real)(q + 1u);
                        t += wgt * p->ge[al] * p->cy[lag < 0 ? -lag : lag];
                    }
                    toe[d] = t / p->w1;
                }
                sandwich_k(a, toe, 0u, 0u, 1u, K, p->w2 / p->w1, p->cov); /* Toeplitz */
            } else {
                sandwich_k(a, p->g0, K, 1u, 0u, K, p->w2 / p->w1, p->cov);
            }
            if (positive_definite4(p->cov)) {
                break;
            }
        }
        if (attempt >= PAIR_TAPERS) {
            status |= MGW_ST_COV_FALLBACK; /* no taper gave one: the lag-0 sum */
        }
    }
    return status;
}

/* The two modes from theta and its covariance; fills out (both modes) and returns nothing. */
static void split(mgw_pair *p, uint32_t status, mgw_pair_estimate *out)
{
    mgw_real c[4], uv[4], jinv[16], cuv[16];
    mgw_modal mod[2];
    uint32_t st[2], k;
    int ok;

    for (k = 0u; k < N; ++k) {
        c[k] = -p->theta[k];
    }
    uv[0] = p->uv[0];
    uv[1] = p->uv[1];
    ok = bairstow(c, &uv[0], &uv[1], &uv[2], &uv[3]);
    if (!ok) {
        uv[0] = p->uv0[0];
        uv[1] = p->uv0[1];
        ok = bairstow(c, &uv[0], &uv[1], &uv[2], &uv[3]);
    }
    if (!ok) {
        held(p, 0u, status | MGW_ST_REAL_POLES, out);
        held(p, 1u, status | MGW_ST_REAL_POLES, out);
        return;
    }
    memcpy(p->uv, uv, sizeof uv);
    /* d c / d (u1, v1, u2, v2) of c = (u1 + u2, v1 + v2 + u1 u2, u1 v2 + u2 v1, v1 v2), and
       d c = -d theta: the covariance of the factors is J^{-1} cov J^{-T}. */
    {
        const double jac[16] = {1.0,   0.0,   1.0,   0.0,
                                uv[2], 1.0,   uv[0], 1.0,
                                uv[3], uv[2], uv[1], uv[0],
                                0.0,   uv[3], 0.0,   uv[1]};
        double jd[16];
        ok = invert4(jac, jd);
        for (k = 0u; k < 16u; ++k) {
            jinv[k] = (mgw_real)jd[k];
        }
    }
    if (!ok) {
        /* coincident factors: the pair cannot be split */
        held(p, 0u, status | MGW_ST_REAL_POLES, out);
        held(p, 1u, status | MGW_ST_REAL_POLES, out);
        return;
    }
    sandwich(jinv, p->cov, jinv, MGW_C(1.0), cuv);
    for (k = 0u; k < 2u; ++k) {
        const mgw_real th[2] = {-uv[2u * k], -uv[2u * k + 1u]};
        const mgw_real cv[3] = {cuv[(2u * k) * N + 2u * k], cuv[(2u * k) * N + 2u * k + 1u],
                                cuv[(2u * k + 1u) * N + 2u * k + 1u]};
        st[k] = mgw_modal_estimate(th, cv, p->td, &mod[k]);
    }
    /* lower frequency first; a factor with real poles takes the place of the mode its
       oscillatory partner is not (the one whose last frequency is farther) */
    if (!(st[0] & MGW_ST_REAL_POLES) && !(st[1] & MGW_ST_REAL_POLES)) {
        if (mod[0].freq_hz > mod[1].freq_hz) {
            mgw_modal t = mod[0];
            uint32_t ts = st[0];
            mod[0] = mod[1];
            mod[1] = t;
            st[0] = st[1];
            st[1] = ts;
        }
    } else if (!(st[0] & MGW_ST_REAL_POLES) || !(st[1] & MGW_ST_REAL_POLES)) {
        uint32_t good = (st[0] & MGW_ST_REAL_POLES) ? 1u : 0u;
        mgw_real f = mod[good].freq_hz;
        mgw_real ref_lo = p->have_last[0] ? p->last[0].freq_hz : p->cfg.f_lo;
        mgw_real ref_hi = p->have_last[1] ? p->last[1].freq_hz : p->cfg.f_hi;
        uint32_t slot = (MGW_FABS(f - ref_lo) <= MGW_FABS(f - ref_hi)) ? 0u : 1u;
        mgw_modal t = mod[good];
        uint32_t ts = st[good];
        mod[slot] = t;
        st[slot] = ts;
        st[1u - slot] = MGW_ST_REAL_POLES;
    }
    for (k = 0u; k < 2u; ++k) {
        uint32_t s = status | st[k];
        if (s & (MGW_ST_REAL_POLES | MGW_ST_NO_EXCITATION)) {
            held(p, k, s, out);
            continue;
        }
        out->freq_hz[k] = mod[k].freq_hz;
        out->damping[k] = mod[k].damping;
        out->freq_sigma_hz[k] = mod[k].freq_sigma_hz;
        out->damping_sigma[k] = mod[k].damping_sigma;
        out->status[k] = s;
        if ((s & MGW_ST_WARMUP) == 0u) {
            p->last[k] = mod[k];
            p->have_last[k] = 1;
        }
    }
}

static void update(mgw_pair *p, mgw_real y, uint32_t carry, mgw_pair_estimate *out)
{
    uint32_t status = carry;

    if (p->hcount < p->cfg.lag + p->cfg.instruments + 1u) {
        push(p, y);
        held(p, 0u, status | MGW_ST_WARMUP, out);
        held(p, 1u, status | MGW_ST_WARMUP, out);
        return;
    }
    status |= regress(p, y);
    push(p, y);
    if (p->lambda < MGW_C(1.0) && p->w1 * (MGW_C(1.0) - p->lambda) < MGW_WARMUP_FRACTION) {
        status |= MGW_ST_WARMUP;
    }
    if (status & MGW_ST_NO_EXCITATION) {
        held(p, 0u, status, out);
        held(p, 1u, status, out);
        return;
    }
    split(p, status, out);
}

size_t mgw_pair_process(mgw_pair *p, const mgw_real *x, size_t n, mgw_pair_estimate *out,
                        size_t cap, size_t *consumed)
{
    size_t i, k = 0u;
    for (i = 0u; i < n; ++i) {
        mgw_real v = x[i];
        if (p->phase + 1u == p->decim && k == cap) {
            break;
        }
        if (!isfinite(v)) {
            v = MGW_C(0.0);
            p->carry |= MGW_ST_BAD_INPUT;
        }
        ++p->index;
        if (++p->phase < p->decim) {
            continue; /* subsampled: only the instant's own sample enters the model */
        }
        p->phase = 0u;
        update(p, v, p->carry, &out[k]);
        p->carry = 0u;
        out[k].index = p->index - 1u;
        ++k;
    }
    if (consumed != NULL) {
        *consumed = i;
    }
    return k;
}
