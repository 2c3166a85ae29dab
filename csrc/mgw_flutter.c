/**
 * @file mgw_flutter.c
 * @brief Flutter margin of a mode pair and its delta-method uncertainty (see mgw_flutter.h).
 */
#include "mgw_flutter.h"

#include <math.h>

/** Decay rate, damped frequency and their derivatives with respect to f and zeta. */
typedef struct {
    mgw_real beta, omega;
    mgw_real dbeta_df, dbeta_dz, domega_df, domega_dz;
} pole;

static int valid(const mgw_flutter_mode *m)
{
    return isfinite(m->freq_hz) && m->freq_hz > MGW_C(0.0) && isfinite(m->damping) &&
           MGW_FABS(m->damping) < MGW_C(1.0) && isfinite(m->var_f) && m->var_f >= MGW_C(0.0) &&
           isfinite(m->var_z) && m->var_z >= MGW_C(0.0) && isfinite(m->cov_fz);
}

static pole pole_of(const mgw_flutter_mode *m)
{
    pole p;
    mgw_real two_pi = MGW_C(2.0) * MGW_PI;
    mgw_real wn = two_pi * m->freq_hz;
    mgw_real root = MGW_SQRT(MGW_C(1.0) - m->damping * m->damping);
    p.beta = m->damping * wn;
    p.omega = wn * root;
    p.dbeta_df = two_pi * m->damping;
    p.dbeta_dz = wn;
    p.domega_df = two_pi * root;
    p.domega_dz = -wn * m->damping / root;
    return p;
}

/** g' C g for the gradient (df, dz) of one mode and its covariance. */
static mgw_real quad(const mgw_flutter_mode *m, mgw_real df, mgw_real dz)
{
    return df * df * m->var_f + MGW_C(2.0) * df * dz * m->cov_fz + dz * dz * m->var_z;
}

int mgw_flutter_margin(const mgw_flutter_mode *a, const mgw_flutter_mode *b, mgw_real *margin,
                       mgw_real *sigma)
{
    pole p1, p2;
    mgw_real s, dm, dp, pp, qq, c, f, g_b1, g_b2, g_w1, g_w2, var;
    if (margin == NULL) {
        return MGW_FLUTTER_ERR_NULL;
    }
    *margin = (mgw_real)NAN;
    if (sigma != NULL) {
        *sigma = (mgw_real)NAN;
    }
    if (a == NULL || b == NULL) {
        return MGW_FLUTTER_ERR_NULL;
    }
    if (!valid(a) || !valid(b)) {
        return MGW_FLUTTER_ERR_INPUT;
    }
    p1 = pole_of(a);
    p2 = pole_of(b);
    s = p1.beta + p2.beta;
    if (!(s > MGW_C(0.0))) {
        return MGW_FLUTTER_UNDEFINED;
    }
    dm = p1.omega - p2.omega;
    dp = p1.omega + p2.omega;
    pp = s * s + dm * dm;
    qq = s * s + dp * dp;
    c = p1.beta * p2.beta / (s * s);
    f = c * pp * qq;
    *margin = f;
    if (sigma == NULL) {
        return MGW_FLUTTER_OK;
    }
    /* dF/dbeta_i: the product rule on beta1 beta2 P Q / S^2 (dP/dbeta = dQ/dbeta = 2 S). */
    g_b1 = p2.beta * pp * qq / (s * s) + MGW_C(2.0) * c * s * (pp + qq) - MGW_C(2.0) * f / s;
    g_b2 = p1.beta * pp * qq / (s * s) + MGW_C(2.0) * c * s * (pp + qq) - MGW_C(2.0) * f / s;
    g_w1 = MGW_C(2.0) * c * (dm * qq + dp * pp);
    g_w2 = MGW_C(2.0) * c * (-dm * qq + dp * pp);
    var = quad(a, g_b1 * p1.dbeta_df + g_w1 * p1.domega_df, g_b1 * p1.dbeta_dz + g_w1 * p1.domega_dz) +
          quad(b, g_b2 * p2.dbeta_df + g_w2 * p2.domega_df, g_b2 * p2.dbeta_dz + g_w2 * p2.domega_dz);
    *sigma = MGW_SQRT(var > MGW_C(0.0) ? var : MGW_C(0.0));
    return MGW_FLUTTER_OK;
}

/* ----------------------------------------------------------------------------- extrapolation */

#define SEARCH_SPANS MGW_C(8.0) /* zeros are looked for up to 8 spans beyond the last point */
#define SEARCH_STEPS 1024u
#define BISECTIONS 60u

/** y(u) + side * z95 * s(u) of the fit (side -1: the band's lower edge, 0: the fit). */
static mgw_real curve(const mgw_flutter_prediction *p, const mgw_real cov[6], int side, mgw_real u)
{
    mgw_real y = p->c[0] + u * (p->c[1] + u * p->c[2]);
    mgw_real u2 = u * u, var;
    if (side == 0) {
        return y;
    }
    /* g' C g with g = (1, u, u^2), C packed (00, 01, 02, 11, 12, 22) */
    var = cov[0] + MGW_C(2.0) * u * cov[1] + MGW_C(2.0) * u2 * cov[2] + u2 * cov[3] +
          MGW_C(2.0) * u2 * u * cov[4] + u2 * u2 * cov[5];
    return y + (mgw_real)side * MGW_FLUTTER_Z95 * MGW_SQRT(var > MGW_C(0.0) ? var : MGW_C(0.0));
}

/** The first u in [0, SEARCH_SPANS] where the curve reaches 0; -1 if none. */
static mgw_real first_zero(const mgw_flutter_prediction *p, const mgw_real cov[6], int side)
{
    mgw_real lo = MGW_C(0.0);
    uint32_t k;
    if (!(curve(p, cov, side, lo) > MGW_C(0.0))) {
        return MGW_C(0.0);
    }
    for (k = 1u; k <= SEARCH_STEPS; ++k) {
        mgw_real hi = SEARCH_SPANS * (mgw_real)k / (mgw_real)SEARCH_STEPS;
        if (!(curve(p, cov, side, hi) > MGW_C(0.0))) {
            for (k = 0u; k < BISECTIONS; ++k) {
                mgw_real mid = MGW_C(0.5) * (lo + hi);
                if (curve(p, cov, side, mid) > MGW_C(0.0)) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            return hi;
        }
        lo = hi;
    }
    return MGW_C(-1.0);
}

int mgw_flutter_extrapolate(const mgw_flutter_point *pts, uint32_t n, mgw_flutter_prediction *out)
{
    mgw_real x_min, x_max, s[5] = {0}, t[3] = {0}, inv[6], cov[6], det, scale, u, zero;
    mgw_real a00, a01, a02, a11, a12, a22;
    uint32_t i, distinct = 0u;
    if (out == NULL) {
        return MGW_FLUTTER_ERR_NULL;
    }
    out->root = out->lo = out->hi = (mgw_real)NAN;
    if (pts == NULL) {
        return MGW_FLUTTER_ERR_NULL;
    }
    if (n < 3u || n > MGW_FLUTTER_MAX_POINTS) {
        return MGW_FLUTTER_ERR_INPUT;
    }
    for (i = 0u; i < n; ++i) {
        if (!(isfinite(pts[i].x) && isfinite(pts[i].y) && isfinite(pts[i].sigma) && pts[i].sigma > MGW_C(0.0))) {
            return MGW_FLUTTER_ERR_INPUT;
        }
    }
    x_min = x_max = pts[0].x;
    for (i = 1u; i < n; ++i) {
        x_min = pts[i].x < x_min ? pts[i].x : x_min;
        x_max = pts[i].x > x_max ? pts[i].x : x_max;
    }
    out->x_last = x_max;
    out->x_span = x_max - x_min;
    if (!(out->x_span > MGW_C(0.0))) {
        return MGW_FLUTTER_UNDEFINED;
    }
    /* normal equations in u = (x - x_last) / span, in [-1, 0]: sums of w u^k and w u^k y */
    for (i = 0u; i < n; ++i) {
        mgw_real w;
        u = (pts[i].x - x_max) / out->x_span;
        w = MGW_C(1.0) / (pts[i].sigma * pts[i].sigma);
        s[0] += w;
        s[1] += w * u;
        s[2] += w * u * u;
        s[3] += w * u * u * u;
        s[4] += w * u * u * u * u;
        t[0] += w * pts[i].y;
        t[1] += w * u * pts[i].y;
        t[2] += w * u * u * pts[i].y;
    }
    for (i = 0u; i < n; ++i) { /* three distinct abscissae at least */
        uint32_t k;
        int seen = 0;
        for (k = 0u; k < i; ++k) {
            seen |= pts[k].x == pts[i].x;
        }
        distinct += seen ? 0u : 1u;
    }
    if (distinct < 3u) {
        return MGW_FLUTTER_UNDEFINED;
    }
    /* the inverse of [[s0 s1 s2] [s1 s2 s3] [s2 s3 s4]] by cofactors */
    a00 = s[2] * s[4] - s[3] * s[3];
    a01 = s[2] * s[3] - s[1] * s[4];
    a02 = s[1] * s[3] - s[2] * s[2];
    a11 = s[0] * s[4] - s[2] * s[2];
    a12 = s[1] * s[2] - s[0] * s[3];
    a22 = s[0] * s[2] - s[1] * s[1];
    det = s[0] * a00 + s[1] * a01 + s[2] * a02;
    if (!(det > MGW_C(0.0)) || !isfinite(det)) {
        return MGW_FLUTTER_UNDEFINED;
    }
    inv[0] = a00 / det;
    inv[1] = a01 / det;
    inv[2] = a02 / det;
    inv[3] = a11 / det;
    inv[4] = a12 / det;
    inv[5] = a22 / det;
    out->c[0] = inv[0] * t[0] + inv[1] * t[1] + inv[2] * t[2];
    out->c[1] = inv[1] * t[0] + inv[3] * t[1] + inv[4] * t[2];
    out->c[2] = inv[2] * t[0] + inv[4] * t[1] + inv[5] * t[2];
    out->chi2 = MGW_C(0.0);
    for (i = 0u; i < n; ++i) {
        mgw_real r;
        u = (pts[i].x - x_max) / out->x_span;
        r = (pts[i].y - (out->c[0] + u * (out->c[1] + u * out->c[2]))) / pts[i].sigma;
        out->chi2 += r * r;
    }
    scale = n > 3u && out->chi2 / (mgw_real)(n - 3u) > MGW_C(1.0) ? out->chi2 / (mgw_real)(n - 3u) : MGW_C(1.0);
    for (i = 0u; i < 6u; ++i) {
        cov[i] = scale * inv[i];
    }
    zero = first_zero(out, cov, 0);
    if (zero < MGW_C(0.0)) {
        return MGW_FLUTTER_UNDEFINED;
    }
    out->root = x_max + zero * out->x_span;
    zero = first_zero(out, cov, -1);
    out->lo = x_max + (zero < MGW_C(0.0) ? out->root - x_max : zero * out->x_span);
    zero = first_zero(out, cov, 1);
    out->hi = zero < MGW_C(0.0) ? (mgw_real)INFINITY : x_max + zero * out->x_span;
    return MGW_FLUTTER_OK;
}
