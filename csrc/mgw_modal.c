/**
 * @file mgw_modal.c
 * @brief AR(2) poles to modal parameters; central-difference Jacobian.
 */
#include "mgw_modal.h"

/* Poles of z^2 - th1 z - th2 given ln(-th2) (computed by the caller, so that a step in th1
   reuses it); REAL_POLES when they are not a complex pair inside the plane's cut. */
static uint32_t poles(mgw_real th1, mgw_real th2, mgw_real log_a2, mgw_real td, mgw_real *freq_hz,
                      mgw_real *damping)
{
    mgw_real disc = th1 * th1 + MGW_C(4.0) * th2;
    mgw_real sigma, wd, wn;
    if (!(disc < MGW_C(0.0))) {
        return MGW_ST_REAL_POLES;
    }
    sigma = log_a2 / (MGW_C(2.0) * td);
    wd = MGW_ATAN2(MGW_SQRT(-disc), th1) / td;
    wn = MGW_SQRT(sigma * sigma + wd * wd);
    *freq_hz = wn / (MGW_C(2.0) * MGW_PI);
    *damping = -sigma / wn;
    return (sigma > MGW_C(0.0)) ? MGW_ST_UNSTABLE : 0u;
}

uint32_t mgw_modal_from_theta(const mgw_real theta[2], mgw_real td, mgw_real *freq_hz,
                              mgw_real *damping)
{
    if (!(-theta[1] > MGW_C(0.0))) {
        return MGW_ST_REAL_POLES;
    }
    return poles(theta[0], theta[1], MGW_LOG(-theta[1]), td, freq_hz, damping);
}

uint32_t mgw_modal_estimate(const mgw_real theta[2], const mgw_real cov[3], mgw_real td,
                            mgw_modal *out)
{
    /* fp..zm are written by poles() before every use; initialised only because GCC -O3
       cannot see that through the `|` of two calls (-Wmaybe-uninitialized). */
    mgw_real f0, z0, fp = MGW_C(0.0), zp = MGW_C(0.0), fm = MGW_C(0.0), zm = MGW_C(0.0);
    mgw_real j[2][2], h, t2, a, b, c, d, log_a2;
    uint32_t status;

    if (!(-theta[1] > MGW_C(0.0))) {
        return MGW_ST_REAL_POLES;
    }
    log_a2 = MGW_LOG(-theta[1]);
    status = poles(theta[0], theta[1], log_a2, td, &f0, &z0);
    if (status & MGW_ST_REAL_POLES) {
        return status;
    }
    /* d/d th1: ln(-th2) is unchanged */
    h = MGW_JACOBIAN_STEP * (MGW_FABS(theta[0]) > MGW_C(1e-3) ? MGW_FABS(theta[0]) : MGW_C(1e-3));
    if ((poles(theta[0] + h, theta[1], log_a2, td, &fp, &zp) |
         poles(theta[0] - h, theta[1], log_a2, td, &fm, &zm)) &
        MGW_ST_REAL_POLES) {
        return MGW_ST_REAL_POLES;
    }
    j[0][0] = (fp - fm) / (MGW_C(2.0) * h);
    j[1][0] = (zp - zm) / (MGW_C(2.0) * h);
    /* d/d th2 */
    h = MGW_JACOBIAN_STEP * (MGW_FABS(theta[1]) > MGW_C(1e-3) ? MGW_FABS(theta[1]) : MGW_C(1e-3));
    t2 = theta[1] + h;
    if (!(-t2 > MGW_C(0.0)) || (poles(theta[0], t2, MGW_LOG(-t2), td, &fp, &zp) & MGW_ST_REAL_POLES)) {
        return MGW_ST_REAL_POLES;
    }
    t2 = theta[1] - h;
    if (poles(theta[0], t2, MGW_LOG(-t2), td, &fm, &zm) & MGW_ST_REAL_POLES) {
        return MGW_ST_REAL_POLES;
    }
    j[0][1] = (fp - fm) / (MGW_C(2.0) * h);
    j[1][1] = (zp - zm) / (MGW_C(2.0) * h);
    /* J P J^T, P symmetric */
    a = j[0][0] * cov[0] + j[0][1] * cov[1];
    b = j[0][0] * cov[1] + j[0][1] * cov[2];
    c = j[1][0] * cov[0] + j[1][1] * cov[1];
    d = j[1][0] * cov[1] + j[1][1] * cov[2];
    {
        mgw_real vf = a * j[0][0] + b * j[0][1];
        mgw_real vz = c * j[1][0] + d * j[1][1];
        /* An overflowed variance (float build, extreme damping on a very short memory) is
           reported as MGW_HUGE, not inf or NaN. */
        if (!isfinite(vf)) {
            vf = MGW_HUGE;
        }
        if (!isfinite(vz)) {
            vz = MGW_HUGE;
        }
        out->freq_hz = f0;
        out->damping = z0;
        out->freq_sigma_hz = MGW_SQRT(vf > MGW_C(0.0) ? vf : MGW_C(0.0));
        out->damping_sigma = MGW_SQRT(vz > MGW_C(0.0) ? vz : MGW_C(0.0));
    }
    return status;
}
