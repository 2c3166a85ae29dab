/**
 * @file mgw_modal.c
 * @brief AR(2) poles to modal parameters; central-difference Jacobian.
 */
#include "mgw_modal.h"

uint32_t mgw_modal_from_theta(const mgw_real theta[2], mgw_real td, mgw_real *freq_hz,
                              mgw_real *damping)
{
    mgw_real disc = theta[0] * theta[0] + MGW_C(4.0) * theta[1];
    mgw_real sigma, wd, wn;
    if (!(disc < MGW_C(0.0)) || !(-theta[1] > MGW_C(0.0))) {
        return MGW_ST_REAL_POLES;
    }
    sigma = MGW_LOG(-theta[1]) / (MGW_C(2.0) * td);
    wd = MGW_ATAN2(MGW_SQRT(-disc), theta[0]) / td;
    wn = MGW_SQRT(sigma * sigma + wd * wd);
    *freq_hz = wn / (MGW_C(2.0) * MGW_PI);
    *damping = -sigma / wn;
    return (sigma > MGW_C(0.0)) ? MGW_ST_UNSTABLE : 0u;
}

uint32_t mgw_modal_estimate(const mgw_real theta[2], const mgw_real cov[3], mgw_real td,
                            mgw_modal *out)
{
    mgw_real f0, z0, fp, zp, fm, zm, j[2][2], h, t[2], a, b, c, d;
    uint32_t status, i;

    status = mgw_modal_from_theta(theta, td, &f0, &z0);
    if (status & MGW_ST_REAL_POLES) {
        return status;
    }
    for (i = 0u; i < 2u; ++i) {
        mgw_real mag = MGW_FABS(theta[i]);
        h = MGW_JACOBIAN_STEP * (mag > MGW_C(1e-3) ? mag : MGW_C(1e-3));
        t[0] = theta[0];
        t[1] = theta[1];
        t[i] = theta[i] + h;
        if (mgw_modal_from_theta(t, td, &fp, &zp) & MGW_ST_REAL_POLES) {
            return MGW_ST_REAL_POLES;
        }
        t[i] = theta[i] - h;
        if (mgw_modal_from_theta(t, td, &fm, &zm) & MGW_ST_REAL_POLES) {
            return MGW_ST_REAL_POLES;
        }
        j[0][i] = (fp - fm) / (MGW_C(2.0) * h);
        j[1][i] = (zp - zm) / (MGW_C(2.0) * h);
    }
    /* J P J^T, P symmetric */
    a = j[0][0] * cov[0] + j[0][1] * cov[1];
    b = j[0][0] * cov[1] + j[0][1] * cov[2];
    c = j[1][0] * cov[0] + j[1][1] * cov[1];
    d = j[1][0] * cov[1] + j[1][1] * cov[2];
    {
        mgw_real vf = a * j[0][0] + b * j[0][1];
        mgw_real vz = c * j[1][0] + d * j[1][1];
        out->freq_hz = f0;
        out->damping = z0;
        out->freq_sigma_hz = MGW_SQRT(vf > MGW_C(0.0) ? vf : MGW_C(0.0));
        out->damping_sigma = MGW_SQRT(vz > MGW_C(0.0) ? vz : MGW_C(0.0));
    }
    return status;
}
