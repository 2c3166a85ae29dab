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
