/**
 * @file mgw_modal.c
 * @brief AR(2) poles to modal parameters; their Jacobian in closed form.
 */
#include "mgw_modal.h"

/* The pole s = sigma + i omega_d of z^2 - th1 z - th2 and |s|; REAL_POLES when the poles are
   not a complex pair inside the plane's cut. */
typedef struct {
    mgw_real sigma, wd, wn, r; /* r = sqrt(-(th1^2 + 4 th2)) = 2 |Im p| */
} pole;

static uint32_t pole_of(mgw_real th1, mgw_real th2, mgw_real td, pole *p)
{
    mgw_real disc = th1 * th1 + MGW_C(4.0) * th2;
    if (!(-th2 > MGW_C(0.0)) || !(disc < MGW_C(0.0))) {
        return MGW_ST_REAL_POLES;
    }
    p->r = MGW_SQRT(-disc);
    p->sigma = MGW_LOG(-th2) / (MGW_C(2.0) * td);
    p->wd = MGW_ATAN2(p->r, th1) / td;
    p->wn = MGW_SQRT(p->sigma * p->sigma + p->wd * p->wd);
    return (p->sigma > MGW_C(0.0)) ? MGW_ST_UNSTABLE : 0u;
}

/* Natural frequency and damping ratio of the pole. */
static void modal_of(const pole *p, mgw_real *freq_hz, mgw_real *damping)
{
    *freq_hz = p->wn / (MGW_C(2.0) * MGW_PI);
    *damping = -p->sigma / p->wn;
}

uint32_t mgw_modal_from_theta(const mgw_real theta[2], mgw_real td, mgw_real *freq_hz,
                              mgw_real *damping)
{
    pole p;
    uint32_t status = pole_of(theta[0], theta[1], td, &p);
    if (!(status & MGW_ST_REAL_POLES)) {
        modal_of(&p, freq_hz, damping);
    }
    return status;
}

uint32_t mgw_modal_estimate(const mgw_real theta[2], const mgw_real cov[3], mgw_real td,
                            mgw_modal *out)
{
    const mgw_real th1 = theta[0], th2 = theta[1];
    mgw_real ds2, dwd1, dwd2, dwn1, dwn2, wn2, j00, j01, j10, j11, a, b, c, d, vf, vz;
    pole p;
    uint32_t status = pole_of(th1, th2, td, &p);

    if (status & MGW_ST_REAL_POLES) {
        return status;
    }
    /* sigma = ln(-th2) / (2 Td): d/dth1 = 0, d/dth2 = 1 / (2 Td th2).
       omega_d = atan2(r, th1) / Td with r^2 + th1^2 = -4 th2:
       d/dth1 = -1 / (r Td), d/dth2 = th1 / (2 r th2 Td).
       omega_n = |s|: d omega_n = (sigma d sigma + omega_d d omega_d) / omega_n;
       f = omega_n / 2 pi; zeta = -sigma / omega_n: d zeta = (sigma d omega_n - omega_n d sigma) / omega_n^2. */
    ds2 = MGW_C(1.0) / (MGW_C(2.0) * td * th2);
    dwd1 = MGW_C(-1.0) / (p.r * td);
    dwd2 = th1 / (MGW_C(2.0) * p.r * th2 * td);
    dwn1 = p.wd * dwd1 / p.wn;
    dwn2 = (p.sigma * ds2 + p.wd * dwd2) / p.wn;
    wn2 = p.wn * p.wn;
    j00 = dwn1 / (MGW_C(2.0) * MGW_PI);
    j01 = dwn2 / (MGW_C(2.0) * MGW_PI);
    j10 = p.sigma * dwn1 / wn2;
    j11 = (p.sigma * dwn2 - p.wn * ds2) / wn2;
    /* J P J^T, P symmetric */
    a = j00 * cov[0] + j01 * cov[1];
    b = j00 * cov[1] + j01 * cov[2];
    c = j10 * cov[0] + j11 * cov[1];
    d = j10 * cov[1] + j11 * cov[2];
    vf = a * j00 + b * j01;
    vz = c * j10 + d * j11;
    /* An overflowed variance (float build, extreme damping on a very short memory, or poles
       next to the real axis, where d omega_d / d theta grows as 1 / r) is reported as
       MGW_HUGE, not inf or NaN. */
    if (!isfinite(vf)) {
        vf = MGW_HUGE;
    }
    if (!isfinite(vz)) {
        vz = MGW_HUGE;
    }
    modal_of(&p, &out->freq_hz, &out->damping);
    out->freq_sigma_hz = MGW_SQRT(vf > MGW_C(0.0) ? vf : MGW_C(0.0));
    out->damping_sigma = MGW_SQRT(vz > MGW_C(0.0) ? vz : MGW_C(0.0));
    return status;
}
