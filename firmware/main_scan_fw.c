/**
 * @file main_scan_fw.c
 * @brief Scan decision test image: each recorded scan through mgw_scan_peaks, every peak
 *        printed by semihosting (compare_scan.py checks them against the double build through
 *        the Python binding).
 *
 * Lines (reals as the bit pattern of mgw_real, report.h):
 *
 *     SCAN <bits of mgw_real> <cases>
 *     CASE <case> <return code + 100> <peaks found>
 *     PEAK <case> <bin> <line> <freq_hz> <contrast>
 *     DONE <cases>
 *
 * The exit status is 0, or 1 when a scan was refused.
 */
#include "mgw_scan.h"
#include "report.h"
#include "scan_vectors.h"
#include "semihost.h"

static mgw_scan_peak peaks[MGW_SCAN_MAX_BINS];

int main(void)
{
    rpt_line l;
    uint32_t c, k;
    int failed = 0;
    rpt_begin(&l, "SCAN");
    rpt_u32(&l, (uint32_t)(8u * sizeof(mgw_real)));
    rpt_u32(&l, fw_scan_n_cases);
    semihost_write0(rpt_end(&l));
    for (c = 0u; c < fw_scan_n_cases; ++c) {
        const fw_scan_case *s = &fw_scan_cases[c];
        mgw_scan_band band;
        uint32_t found = 0u;
        int rc;
        band.lo_hz = s->lo_hz;
        band.hi_hz = s->hi_hz;
        band.seconds = s->seconds;
        rc = mgw_scan_peaks(&band, &fw_scan_power[s->first], &fw_scan_envelope[s->first], s->n, peaks,
                            MGW_SCAN_MAX_BINS, &found);
        failed |= rc != MGW_OK;
        rpt_begin(&l, "CASE");
        rpt_u32(&l, c);
        rpt_u32(&l, (uint32_t)(rc + 100));
        rpt_u32(&l, found);
        semihost_write0(rpt_end(&l));
        for (k = 0u; k < found && k < MGW_SCAN_MAX_BINS; ++k) {
            rpt_begin(&l, "PEAK");
            rpt_u32(&l, c);
            rpt_u32(&l, peaks[k].bin);
            rpt_u32(&l, (uint32_t)peaks[k].line);
            rpt_real(&l, peaks[k].freq_hz);
            rpt_real(&l, peaks[k].contrast);
            semihost_write0(rpt_end(&l));
        }
    }
    rpt_begin(&l, "DONE");
    rpt_u32(&l, fw_scan_n_cases);
    semihost_write0(rpt_end(&l));
    return failed;
}
