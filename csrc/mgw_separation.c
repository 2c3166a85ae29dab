/**
 * @file mgw_separation.c
 * @brief Wavelet cycles for modes found together (mgw_separation.h).
 */
#include "mgw_separation.h"

mgw_real mgw_separation_needed(mgw_real f_hz, mgw_real power, const mgw_line *others, uint32_t n,
                               mgw_real leak)
{
    mgw_real need = MGW_C(0.0);
    uint32_t j;
    if (others == NULL) {
        return need;
    }
    for (j = 0u; j < n; ++j) {
        mgw_real ratio, df, n_j;
        if (power > MGW_C(0.0)) {
            ratio = others[j].power / (leak * power);
        } else {
            ratio = (mgw_real)INFINITY;
        }
        if (others[j].freq_hz == f_hz || !(ratio > MGW_C(1.0))) {
            continue;
        }
        df = MGW_FABS(others[j].freq_hz - f_hz);
        n_j = f_hz / df * MGW_SQRT(MGW_LOG(ratio));
        if (n_j > need) {
            need = n_j;
        }
    }
    return need;
}

static int fits(const mgw_mode_config *cfg, mgw_real cycles, mgw_mode *scratch)
{
    mgw_mode_config c = *cfg;
    c.cycles = cycles;
    return mgw_mode_init(scratch, &c) == MGW_OK;
}

mgw_real mgw_separation_largest(const mgw_mode_config *cfg, mgw_real upto, mgw_mode *scratch)
{
    mgw_real lo, hi;
    uint32_t k;
    if (fits(cfg, upto, scratch)) {
        return upto;
    }
    lo = cfg->cycles;
    hi = upto;
    if (!fits(cfg, lo, scratch)) {
        return lo; /* the configuration itself does not fit: its own error comes when it is used */
    }
    for (k = 0u; k < MGW_SEPARATION_STEPS; ++k) {
        mgw_real mid = MGW_C(0.5) * (lo + hi);
        if (fits(cfg, mid, scratch)) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return lo;
}

mgw_real mgw_separation_cycles(const mgw_mode_config *cfg, mgw_real power, const mgw_line *lines,
                               uint32_t n_lines, const mgw_line *harmonics, uint32_t n_harmonics,
                               mgw_mode *scratch)
{
    mgw_real need, other, cap, cycles;
    if (cfg == NULL || scratch == NULL) {
        return (mgw_real)NAN;
    }
    need = mgw_separation_needed(cfg->f0, power, lines, n_lines, MGW_SEPARATION_LEAK);
    other = mgw_separation_needed(cfg->f0, power, harmonics, n_harmonics, MGW_SEPARATION_LINE_LEAK);
    if (other > need) {
        need = other;
    }
    cycles = cfg->cycles;
    if (!(need > cycles)) {
        return cycles;
    }
    cap = MGW_SEPARATION_ROOM * mgw_separation_largest(cfg, need / MGW_SEPARATION_ROOM, scratch);
    if (cap < need) {
        need = cap;
    }
    return (need > cycles) ? need : cycles;
}
