/**
 * @file mgw_scanner.c
 * @brief The gateway's side of a scan (mgw_scanner.h).
 */
#include "mgw_scanner.h"

#include <string.h>

#define TICKS_PER_SECOND 1000000.0

/** Whether @p now is at or after @p when (clock readings less than 2^31 ticks apart). */
static int reached(uint32_t now, uint32_t when)
{
    return (uint32_t)(now - when) < 0x80000000u;
}

/** Pack the request with the next alive counter and mark it to be sent. */
static int make_request(mgw_scanner *sc)
{
    mgw_scan_request rq;
    rq.lo_hz = sc->cfg.band.lo_hz;
    rq.hi_hz = sc->cfg.band.hi_hz;
    rq.seconds = sc->cfg.band.seconds;
    rq.scan_id = sc->cfg.scan_id;
    if (mgw_pack_scan_request(&rq, sc->counter, sc->request) != MGW_FRAME_OK) {
        return MGW_SCANNER_ERR_CONFIG; /* not reached: init packed the same request */
    }
    sc->counter = (uint8_t)((sc->counter + 1u) % MGW_P11_COUNTER_MODULUS);
    sc->send = 1u;
    sc->stats.requests++;
    return MGW_SCANNER_OK;
}

/** Every bin has come: the peaks, and their lines for the separation rule. */
static void finish(mgw_scanner *sc)
{
    uint32_t k, n = 0u, found = 0u;
    sc->active = 0u;
    sc->complete = 1u;
    /* the band is the request's (checked at init), n_bins its bins, cap enough for all */
    (void)mgw_scan_peaks(&sc->cfg.band, sc->power, sc->envelope, sc->n_bins, sc->peaks, sc->cap, &found);
    sc->n_peaks = found < sc->cap ? found : sc->cap;
    for (k = 0u; k < sc->n_peaks; ++k) {
        if (!sc->peaks[k].line) {
            sc->lines[n].freq_hz = sc->peaks[k].freq_hz;
            sc->lines[n].power = sc->peaks[k].power;
            ++n;
        }
    }
    sc->n_mode_lines = n;
    for (k = 0u; k < sc->n_peaks; ++k) {
        if (sc->peaks[k].line) {
            sc->lines[n].freq_hz = sc->peaks[k].freq_hz;
            sc->lines[n].power = sc->peaks[k].power;
            ++n;
        }
    }
}

void mgw_scanner_config_default(mgw_scanner_config *cfg, mgw_real lo_hz, mgw_real hi_hz, mgw_real seconds)
{
    double bound;
    if (cfg == NULL) {
        return;
    }
    memset(cfg, 0, sizeof *cfg);
    cfg->band.lo_hz = lo_hz;
    cfg->band.hi_hz = hi_hz;
    cfg->band.seconds = seconds;
    cfg->scan_id = 0u;
    cfg->retry = (uint32_t)(5.0 * TICKS_PER_SECOND);
    bound = ((double)seconds + 5.0 + 0.2 * (double)seconds + 30.0) * TICKS_PER_SECOND;
    /* a record that cannot be scanned is refused by init; keep the bound in range meanwhile */
    cfg->timeout = (bound >= 1.0 && bound < 2147483647.0) ? (uint32_t)bound : 0u;
}

int mgw_scanner_init(mgw_scanner *sc, const mgw_scanner_config *cfg, mgw_real *power, mgw_real *envelope,
                     uint32_t n_bins, mgw_scan_peak *peaks, mgw_line *lines, uint32_t cap)
{
    mgw_scan_request rq;
    uint8_t data[8], counter = 0u;
    uint32_t k;
    if (sc == NULL || cfg == NULL || power == NULL || envelope == NULL || peaks == NULL || lines == NULL) {
        return MGW_SCANNER_ERR_NULL;
    }
    rq.lo_hz = cfg->band.lo_hz;
    rq.hi_hz = cfg->band.hi_hz;
    rq.seconds = cfg->band.seconds;
    rq.scan_id = cfg->scan_id;
    if (cfg->scan_id > 15u || cfg->retry == 0u || cfg->retry >= 0x40000000u || cfg->timeout == 0u ||
        cfg->timeout >= 0x80000000u ||
        mgw_pack_scan_request(&rq, 0u, data) != MGW_FRAME_OK ||
        mgw_unpack_scan_request(data, 8u, &rq, &counter) != MGW_FRAME_OK) {
        return MGW_SCANNER_ERR_CONFIG;
    }
    memset(sc, 0, sizeof *sc);
    sc->cfg = *cfg;
    /* the band as the accelerator reads it off the wire (0.01 steps): its bins are those */
    sc->cfg.band.lo_hz = rq.lo_hz;
    sc->cfg.band.hi_hz = rq.hi_hz;
    sc->cfg.band.seconds = rq.seconds;
    if (!(rq.seconds > MGW_C(0.0)) || mgw_scan_bin_count(rq.lo_hz, rq.hi_hz) == 0u ||
        n_bins != mgw_scan_bin_count(rq.lo_hz, rq.hi_hz) || n_bins > MGW_SCAN_MAX_BINS ||
        cap < MGW_SCANNER_PEAKS(n_bins)) {
        return MGW_SCANNER_ERR_CONFIG;
    }
    if (mgw_e2e_init_msg(&sc->chk, MGW_MSG_SCAN_BIN, 0u, 0u) != MGW_FRAME_OK) {
        return MGW_SCANNER_ERR_CONFIG;
    }
    sc->power = power;
    sc->envelope = envelope;
    sc->n_bins = n_bins;
    sc->peaks = peaks;
    sc->lines = lines;
    sc->cap = cap;
    for (k = 0u; k < n_bins; ++k) {
        power[k] = (mgw_real)NAN; /* not measured: in no peak, valley or median */
        envelope[k] = (mgw_real)NAN;
    }
    return MGW_SCANNER_OK;
}

int mgw_scanner_start(mgw_scanner *sc, uint32_t now)
{
    uint32_t k;
    if (sc == NULL || sc->power == NULL || sc->envelope == NULL) {
        return MGW_SCANNER_ERR_NULL;
    }
    /* a fresh scan: no bin held (a scan started again after an earlier one takes its bins anew) */
    for (k = 0u; k < sc->n_bins; ++k) {
        sc->power[k] = (mgw_real)NAN;
        sc->envelope[k] = (mgw_real)NAN;
    }
    memset(sc->have, 0, sizeof sc->have);
    sc->stats.bins = 0u;
    sc->n_peaks = 0u;
    sc->n_mode_lines = 0u;
    sc->send = 0u;
    sc->active = 1u;
    sc->complete = 0u;
    sc->started = now;
    sc->quiet_since = now;
    sc->wait = sc->cfg.retry;
    return make_request(sc);
}

int mgw_scanner_bin(mgw_scanner *sc, const uint8_t *data, size_t len, uint32_t now)
{
    mgw_scan_bin b;
    uint8_t counter = 0u, lost = 0u;
    int st, e2e;
    uint32_t k, bit;
    if (sc == NULL || (data == NULL && len > 0u)) {
        return MGW_SCANNER_ERR_NULL;
    }
    sc->send = 0u;
    if (len != 8u) {
        sc->stats.rejected++;
        return MGW_SCANNER_IGNORED;
    }
    st = mgw_unpack_scan_bin(data, 8u, &b, &counter);
    if (st == MGW_FRAME_WRONG_CRC) {
        (void)mgw_e2e_record_wrong_crc(&sc->chk);
        sc->stats.rejected++;
        return MGW_SCANNER_IGNORED;
    }
    e2e = mgw_e2e_check_counter(&sc->chk, counter, now, &lost);
    if (st != MGW_FRAME_OK || !mgw_e2e_new_data(e2e) || !sc->active ||
        b.bin >= sc->n_bins) {
        sc->stats.rejected++;
        return MGW_SCANNER_IGNORED;
    }
    k = b.bin;
    bit = 1u << (k % 32u);
    if ((sc->have[k / 32u] & bit) != 0u) {
        sc->stats.repeats++;
        return MGW_SCANNER_IGNORED;
    }
    sc->have[k / 32u] |= bit;
    sc->power[k] = (mgw_real)b.power;
    sc->envelope[k] = b.envelope;
    sc->stats.bins++;
    sc->quiet_since = now;
    if (sc->stats.bins < sc->n_bins) {
        return MGW_SCANNER_OK;
    }
    finish(sc);
    return MGW_SCANNER_COMPLETE;
}

int mgw_scanner_tick(mgw_scanner *sc, uint32_t now)
{
    if (sc == NULL) {
        return MGW_SCANNER_ERR_NULL;
    }
    sc->send = 0u;
    if (!sc->active) {
        return MGW_SCANNER_OK;
    }
    if (!reached(sc->started + sc->cfg.timeout, now)) { /* now - started > timeout */
        sc->active = 0u;
        return MGW_SCANNER_ERR_TIMEOUT;
    }
    if (!reached(sc->quiet_since + sc->wait, now)) { /* now - quiet_since > wait */
        sc->wait = 2u * sc->wait < 0x40000000u ? 2u * sc->wait : 0x40000000u;
        sc->quiet_since = now;
        return make_request(sc);
    }
    return MGW_SCANNER_OK;
}
