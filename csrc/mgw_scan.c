/**
 * @file mgw_scan.c
 * @brief The modes in an accelerator's scan: peaks of the bins' powers (mgw_scan.h).
 */
#include "mgw_scan.h"

/* Bins within half an octave either side of a peak: the window of its median. */
#define HALF_OCTAVE (MGW_SCAN_BINS_PER_OCTAVE / 2u)
#define WINDOW (2u * HALF_OCTAVE + 1u)

static int measured(mgw_real p)
{
    return isfinite(p) && p > MGW_C(0.0);
}

uint32_t mgw_scan_bin_count(mgw_real lo_hz, mgw_real hi_hz)
{
    mgw_real octaves;
    if (!(lo_hz > MGW_C(0.0)) || !(hi_hz > lo_hz) || !isfinite(hi_hz)) {
        return 0u;
    }
    octaves = MGW_LOG2(hi_hz / lo_hz);
    if (!(octaves < MGW_C(64.0))) {
        return 0u;
    }
    return (uint32_t)MGW_FLOOR((mgw_real)MGW_SCAN_BINS_PER_OCTAVE * octaves + MGW_C(1e-9)) + 1u;
}

mgw_real mgw_scan_bin_freq(mgw_real lo_hz, mgw_real k)
{
    return lo_hz * MGW_POW(MGW_C(2.0), k / (mgw_real)MGW_SCAN_BINS_PER_OCTAVE);
}

mgw_real mgw_scan_averages(mgw_real f_hz, mgw_real seconds)
{
    /* the filter's taps span 2 SUPPORT envelope sigmas: SUPPORT CYCLES / (pi f) seconds */
    mgw_real span = MGW_C(2.0) * MGW_SCAN_SUPPORT * MGW_SCAN_CYCLES / (MGW_C(2.0) * MGW_PI * f_hz);
    mgw_real used = seconds - span;
    if (!(used > MGW_C(0.0))) {
        used = MGW_C(0.0);
    }
    return used * MGW_SQRT(MGW_PI) * f_hz / MGW_SCAN_CYCLES;
}

/* The lowest measured power between bin k and the next higher bin (or the band's edge) in
   the direction step. */
static mgw_real valley(const mgw_real *power, uint32_t n, uint32_t k, int step)
{
    mgw_real low = power[k];
    uint32_t j = k;
    for (;;) {
        uint32_t next;
        if (step < 0) {
            if (j == 0u) {
                break;
            }
            next = j - 1u;
        } else {
            if (j + 1u >= n) {
                break;
            }
            next = j + 1u;
        }
        if (measured(power[next]) && power[next] > power[k]) {
            break;
        }
        j = next;
        if (measured(power[j]) && power[j] < low) {
            low = power[j];
        }
    }
    return low;
}

/* Median of the measured powers of bins lo..hi (at most WINDOW of them; the peak's own bin is
   one, so there is at least one: 0 if none). */
static mgw_real median(const mgw_real *power, uint32_t lo, uint32_t hi)
{
    mgw_real v[WINDOW] = {MGW_C(0.0)};
    uint32_t m = 0u, i, j;
    for (i = lo; i <= hi; ++i) {
        mgw_real p = power[i];
        if (!measured(p)) {
            continue;
        }
        /* insertion sort as they come */
        for (j = m; j > 0u && v[j - 1u] > p; --j) {
            v[j] = v[j - 1u];
        }
        v[j] = p;
        ++m;
    }
    if (m == 0u) {
        return MGW_C(0.0);
    }
    if (m % 2u == 1u) {
        return v[m / 2u];
    }
    return MGW_C(0.5) * (v[m / 2u - 1u] + v[m / 2u]);
}

int mgw_scan_peaks(const mgw_scan_band *band, const mgw_real *power, const mgw_real *envelope, uint32_t n,
                   mgw_scan_peak *out, uint32_t cap, uint32_t *found)
{
    uint32_t k, count = 0u, bins;

    if (band == NULL || found == NULL || (n > 0u && (power == NULL || envelope == NULL)) ||
        (cap > 0u && out == NULL)) {
        return MGW_ERR_NULL;
    }
    *found = 0u;
    bins = mgw_scan_bin_count(band->lo_hz, band->hi_hz);
    if (bins == 0u || bins > MGW_SCAN_MAX_BINS || !(band->seconds > MGW_C(0.0)) || !isfinite(band->seconds)) {
        return MGW_SCAN_ERR_REQUEST;
    }
    if (n != bins) {
        return MGW_SCAN_ERR_BINS;
    }
    for (k = 1u; k + 1u < n; ++k) {
        mgw_real f, avg, deep, lo_side, hi_side, contrast, curvature, shift, l0, l1, l2;
        uint32_t first, last;
        if (!measured(power[k - 1u]) || !measured(power[k]) || !measured(power[k + 1u]) ||
            !(power[k] > power[k - 1u]) || !(power[k] >= power[k + 1u])) {
            continue;
        }
        f = mgw_scan_bin_freq(band->lo_hz, (mgw_real)k);
        avg = mgw_scan_averages(f, band->seconds);
        if (avg < MGW_SCAN_MIN_AVERAGES) {
            continue;
        }
        lo_side = valley(power, n, k, -1);
        hi_side = valley(power, n, k, +1);
        deep = (lo_side > hi_side) ? lo_side : hi_side;
        /* the bin estimate's relative standard deviation is 1 / sqrt(avg) */
        if (power[k] / deep < MGW_C(1.0) + MGW_SCAN_PROMINENCE_SIGMAS / MGW_SQRT(avg)) {
            continue;
        }
        first = (k > HALF_OCTAVE) ? k - HALF_OCTAVE : 0u;
        last = (k + HALF_OCTAVE < n) ? k + HALF_OCTAVE : n - 1u;
        contrast = power[k] / median(power, first, last);
        if (contrast < MGW_SCAN_CONTRAST) {
            continue;
        }
        l0 = MGW_LOG(power[k - 1u]);
        l1 = MGW_LOG(power[k]);
        l2 = MGW_LOG(power[k + 1u]);
        curvature = l0 - MGW_C(2.0) * l1 + l2;
        shift = (curvature < MGW_C(0.0)) ? MGW_C(0.5) * (l0 - l2) / curvature : MGW_C(0.0);
        if (count < cap) {
            mgw_scan_peak *p = &out[count];
            p->freq_hz = mgw_scan_bin_freq(band->lo_hz, (mgw_real)k + shift);
            p->contrast = contrast;
            p->envelope = envelope[k];
            p->power = power[k];
            p->bin = k;
            p->line = envelope[k] < MGW_SCAN_LINE_ENVELOPE;
            p->chosen = 0;
        }
        ++count;
    }
    *found = count;
    return MGW_OK;
}

uint32_t mgw_scan_choose(mgw_scan_peak *peaks, uint32_t n, uint32_t most)
{
    uint32_t k, chosen = 0u;
    if (peaks == NULL) {
        return 0u;
    }
    for (k = 0u; k < n; ++k) {
        peaks[k].chosen = 0;
    }
    for (;;) {
        uint32_t best = n;
        if (most != 0u && chosen == most) {
            break;
        }
        for (k = 0u; k < n; ++k) { /* the strongest not yet chosen; the lower bin of equals */
            if (!peaks[k].line && !peaks[k].chosen && (best == n || peaks[k].power > peaks[best].power)) {
                best = k;
            }
        }
        if (best == n) {
            break;
        }
        peaks[best].chosen = 1;
        ++chosen;
    }
    return chosen;
}
