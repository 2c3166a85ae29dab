/**
 * @file mgw_rescan.c
 * @brief Re-acquisition scan over the raw input history (see mgw_rescan.h).
 */
#include "mgw_rescan.h"

#include "mgw_modal.h"

/** Most filters of one scan (MGW_RESCAN_SPAN / MGW_RESCAN_BACK in MGW_RESCAN_STEP steps). */
#define MGW_RESCAN_MAX_BINS 32u

uint32_t mgw_rescan_instants(mgw_real fs, mgw_real cycles, uint32_t decim, mgw_real lo,
                             uint32_t wanted)
{
    uint32_t half = mgw_wavelet_half_length(fs, lo, cycles), len, fit;
    if (half == 0u || decim == 0u || 2u * half + 1u > MGW_MAX_TAPS) {
        return 0u;
    }
    len = 2u * half + 1u;
    fit = (MGW_MAX_TAPS - len) / decim + 1u; /* instants j = 0 .. fit - 1, j decim + len <= MAX */
    if (fit > wanted) {
        fit = wanted;
    }
    return (fit < 3u) ? 0u : fit;
}

/* Sum of the squared outputs of the filter at the newest n instants, newest first. */
static mgw_real power(const mgw_wavelet *w, const mgw_ring *r, uint32_t decim, uint32_t n)
{
    mgw_real sum = MGW_C(0.0);
    uint32_t j;
    for (j = 0u; j < n; ++j) {
        mgw_real y = mgw_wavelet_apply_back(w, r, j * decim);
        sum += y * y;
    }
    return sum;
}

/* Least-squares AR(2) fit of the filter's outputs at the newest n instants, in time order;
   its frequency in *f, or 0 when the fit is singular or has real poles. */
static int refine(const mgw_wavelet *w, const mgw_ring *r, uint32_t decim, uint32_t n,
                  mgw_real td, mgw_real *f)
{
    mgw_real y1, y2, s11 = MGW_C(0.0), s12 = MGW_C(0.0), s22 = MGW_C(0.0), r1 = MGW_C(0.0),
                     r2 = MGW_C(0.0), det, theta[2], zeta;
    uint32_t t;
    y2 = mgw_wavelet_apply_back(w, r, (n - 1u) * decim);
    y1 = mgw_wavelet_apply_back(w, r, (n - 2u) * decim);
    for (t = 2u; t < n; ++t) {
        mgw_real y = mgw_wavelet_apply_back(w, r, (n - 1u - t) * decim);
        s11 += y1 * y1;
        s12 += y1 * y2;
        s22 += y2 * y2;
        r1 += y1 * y;
        r2 += y2 * y;
        y2 = y1;
        y1 = y;
    }
    det = s11 * s22 - s12 * s12;
    if (!(det > MGW_SINGULAR_EPS * (s11 * s11 + s22 * s22))) {
        return 0;
    }
    theta[0] = (s22 * r1 - s12 * r2) / det;
    theta[1] = (s11 * r2 - s12 * r1) / det;
    return (mgw_modal_from_theta(theta, td, f, &zeta) & MGW_ST_REAL_POLES) == 0u;
}

mgw_real mgw_rescan(const mgw_ring *r, mgw_wavelet *scratch, mgw_real fs, mgw_real cycles,
                    uint32_t decim, uint32_t wanted, mgw_real td, mgw_real fw, mgw_real target,
                    mgw_real fmin, mgw_real fmax)
{
    mgw_real p[MGW_RESCAN_MAX_BINS], c, c_best, lo, hi, a, b, d, den, off, fc, f;
    uint32_t n = 0u, best = 0u, instants;

    /* the mode is beyond the guide, which its filter pulls towards the old centre */
    if (target > fw) {
        lo = target * MGW_RESCAN_BACK;
        hi = target * MGW_RESCAN_SPAN;
    } else {
        lo = target / MGW_RESCAN_SPAN;
        hi = target / MGW_RESCAN_BACK;
    }
    if (lo < fmin) {
        lo = fmin;
    }
    if (hi > fmax) {
        hi = fmax;
    }
    /* the instants every filter it runs finds in the ring, the old centre's included */
    instants = mgw_rescan_instants(fs, cycles, decim, (lo < fw) ? lo : fw, wanted);
    if (instants < 3u) {
        return target;
    }
    c_best = lo;
    for (c = lo; c <= hi && n < MGW_RESCAN_MAX_BINS; c *= MGW_C(1.0) + MGW_RESCAN_STEP) {
        p[n] = (mgw_wavelet_design(scratch, fs, c, cycles) == MGW_OK)
                   ? power(scratch, r, decim, instants)
                   : MGW_C(0.0);
        if (p[n] > p[best]) {
            best = n;
            c_best = c;
        }
        ++n;
    }
    /* the mode is where the power is: not at the old centre if its filter sees more */
    if (n == 0u || mgw_wavelet_design(scratch, fs, fw, cycles) != MGW_OK ||
        !(p[best] > power(scratch, r, decim, instants))) {
        return fw;
    }
    if (best + 1u >= n || best == 0u || !(p[best - 1u] > MGW_C(0.0)) || !(p[best + 1u] > MGW_C(0.0))) {
        return target; /* largest at an end: the mode is beyond the range, or just short of it */
    }
    /* a parabola through the log powers around the best bin */
    a = MGW_LOG(p[best - 1u]);
    b = MGW_LOG(p[best]);
    d = MGW_LOG(p[best + 1u]);
    den = a - MGW_C(2.0) * b + d;
    off = (den < MGW_C(0.0)) ? MGW_C(0.5) * (a - d) / den : MGW_C(0.0);
    fc = c_best * (MGW_C(1.0) + off * MGW_RESCAN_STEP); /* (1 + step)^off to 5e-5: no libm pow */
    if (mgw_wavelet_design(scratch, fs, fc, cycles) != MGW_OK ||
        !refine(scratch, r, decim, instants, td, &f) ||
        !(f > fc * (MGW_C(1.0) - MGW_RESCAN_REFINE)) || !(f < fc * (MGW_C(1.0) + MGW_RESCAN_REFINE))) {
        return fc;
    }
    return f;
}
