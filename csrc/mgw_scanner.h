/**
 * @file mgw_scanner.h
 * @brief The gateway's side of a scan (docs/protocol.md, "Scan before the configuration"):
 *        ScanRequest out, the ScanBin answers in, the peaks of the complete scan.
 *
 * The gateway asks an accelerator that waits for its configuration for a scan of its first
 * raw samples; the accelerator answers one ScanBin per bin of the request. The scanner sends
 * the request, repeats it (the same ScanId and band: an accelerator answers a repeat with the
 * same bins, it does not scan again) after cfg.retry ticks without a new bin while bins are
 * missing, the wait doubling each time, collects each bin once (after its CRC and alive
 * counter; a bin outside the request or already held is counted and dropped), and once every
 * bin has come finds the scan's peaks (mgw_scan_peaks) and its spectral lines for the
 * separation rule (mgw_separation_cycles). cfg.timeout ticks after the first request without
 * every bin it gives up. Time comes in as an argument (ticks of the caller's clock, wrapping
 * mod 2^32; intervals below 2^31).
 *
 * Lifecycle (the caller owns the state and every buffer):
 *
 *     mgw_scanner sc; mgw_scanner_config cfg;
 *     mgw_scanner_config_default(&cfg, lo_hz, hi_hz, seconds);   // and cfg.scan_id
 *     n = mgw_scan_bin_count(lo_hz, hi_hz);
 *     mgw_scanner_init(&sc, &cfg, power, envelope, n, peaks, lines, MGW_SCANNER_PEAKS(n));
 *     mgw_scanner_start(&sc, now);                        // sc.send: send sc.request
 *     per received ScanBin (ID MGW_ID_SCAN_BIN): mgw_scanner_bin(&sc, data, len, now)
 *         MGW_SCANNER_COMPLETE: sc.n_peaks peaks in peaks, sc.n_mode_lines mode lines then
 *         the harmonic lines in lines
 *     about every 0.2 s: mgw_scanner_tick(&sc, now)      // a repeat (sc.send) or the timeout
 *     after each call: sc.send nonzero: send sc.request (MGW_ID_SCAN_REQUEST, 8 bytes)
 *
 * mgw_gateway.h runs one before its start-up configuration (cfg.acquire).
 *
 * C99, no heap, no stdio, no global state.
 */
#ifndef MGW_SCANNER_H
#define MGW_SCANNER_H

#include <stddef.h>
#include <stdint.h>

#include "mgw_e2e.h"
#include "mgw_frames.h"
#include "mgw_scan.h"
#include "mgw_separation.h"

/** Peaks (and lines) a scan of @p n bins can have: no two neighbouring bins are both peaks. */
#define MGW_SCANNER_PEAKS(n) ((uint32_t)(n) / 2u + 1u)

/** @name Return codes */
/**@{*/
#define MGW_SCANNER_OK 0
#define MGW_SCANNER_COMPLETE 1     /**< this bin was the last missing one: the peaks are found */
#define MGW_SCANNER_IGNORED 2      /**< not new intact data, a bin outside the request or held
                                        already, or no scan in progress (counted, not used) */
#define MGW_SCANNER_ERR_NULL -1
#define MGW_SCANNER_ERR_CONFIG -2  /**< a band that is no scan (mgw_scan_bin_count), that does
                                        not fit ScanRequest, n not its bins, a buffer too small,
                                        a zero retry or timeout, a retry of 2^30 ticks or more, a
                                        timeout of 2^31 ticks or more */
#define MGW_SCANNER_ERR_TIMEOUT -3 /**< cfg.timeout passed without every bin */
/**@}*/

/** Settings of one scan (ticks of the caller's clock). */
typedef struct {
    mgw_scan_band band; /**< LoHz, HiHz, Seconds of the request (0.01 steps on the wire) */
    uint8_t scan_id;    /**< 0 .. 15: a fresh one per run */
    uint32_t retry;     /**< first wait without a new bin before the request is repeated
                             (below 2^30; it doubles up to 2^30) */
    uint32_t timeout;   /**< bound from the first request to the last bin (checked on the
                             ticks: a bin before the tick that finds the bound passed still
                             counts) */
} mgw_scanner_config;

/** Counters of a scan. */
typedef struct {
    uint32_t requests; /**< ScanRequests sent (the first and the repeats) */
    uint32_t bins;     /**< distinct bins received */
    uint32_t repeats;  /**< bins received again (answers to a repeated request) */
    uint32_t rejected; /**< ScanBin frames that were not new intact data, or outside the request */
} mgw_scanner_stats;

/** State of a scan (caller-owned; fields read-only for the caller, except counter before start). */
typedef struct {
    mgw_scanner_config cfg;
    mgw_real *power;          /**< per bin: mean power (n_bins; NaN until it has come) */
    mgw_real *envelope;       /**< per bin: envelope statistic */
    uint32_t n_bins;
    mgw_scan_peak *peaks;     /**< the complete scan's peaks, in bin order */
    mgw_line *lines;          /**< their lines: [0, n_mode_lines) modes, then the harmonic lines */
    uint32_t cap;             /**< entries of peaks and of lines */
    uint32_t n_peaks;         /**< peaks found (all fit: cap is MGW_SCANNER_PEAKS(n_bins) or more) */
    uint32_t n_mode_lines;
    uint32_t have[MGW_SCAN_MAX_BINS / 32u]; /**< bit k: bin k has come */
    mgw_e2e_checker chk;      /**< ScanBin's CRC and alive counter */
    mgw_scanner_stats stats;
    uint32_t started;         /**< tick of the first request */
    uint32_t quiet_since;     /**< tick of the last request or new bin */
    uint32_t wait;            /**< current wait before a repeat */
    uint8_t request[8];       /**< the ScanRequest to send when send is nonzero */
    uint8_t send;             /**< the last call made a request: send request */
    uint8_t counter;          /**< the next ScanRequest's alive counter (0 after init; a caller
                                   that has sent ScanRequests before may continue its count) */
    uint8_t active;           /**< started, not complete, not timed out */
    uint8_t complete;         /**< every bin has come and the peaks are found */
} mgw_scanner;

/** @brief Default settings for a scan of @p seconds from @p lo_hz to @p hi_hz, in microsecond
 *         ticks: ScanId 0, a repeat after 5 s without a new bin, a bound of the record's
 *         length plus the time a software accelerator may take (5 s + 0.2 s per second
 *         scanned) plus 30 s. */
void mgw_scanner_config_default(mgw_scanner_config *cfg, mgw_real lo_hz, mgw_real hi_hz, mgw_real seconds);

/**
 * @brief Start a scanner (nothing sent yet).
 * @param sc state (caller-owned)
 * @param cfg settings (copied)
 * @param power, envelope n_bins values each (caller-owned)
 * @param n_bins mgw_scan_bin_count(cfg->band.lo_hz, cfg->band.hi_hz)
 * @param peaks, lines cap entries each (caller-owned), cap at least MGW_SCANNER_PEAKS(n_bins)
 * @return MGW_SCANNER_OK, MGW_SCANNER_ERR_CONFIG, MGW_SCANNER_ERR_NULL
 */
int mgw_scanner_init(mgw_scanner *sc, const mgw_scanner_config *cfg, mgw_real *power, mgw_real *envelope,
                     uint32_t n_bins, mgw_scan_peak *peaks, mgw_line *lines, uint32_t cap);

/** @brief Make the first ScanRequest (sc.send) and start the timers; every bin is missing
 *         (a scanner started again scans afresh, with the same ScanId and band).
 *  @return MGW_SCANNER_OK, MGW_SCANNER_ERR_NULL (also for a scanner never initialised) */
int mgw_scanner_start(mgw_scanner *sc, uint32_t now);

/**
 * @brief One received ScanBin frame (standard ID MGW_ID_SCAN_BIN).
 * @return MGW_SCANNER_OK (a new bin), MGW_SCANNER_COMPLETE (the last one: peaks and lines
 *         are found), MGW_SCANNER_IGNORED, MGW_SCANNER_ERR_NULL
 */
int mgw_scanner_bin(mgw_scanner *sc, const uint8_t *data, size_t len, uint32_t now);

/** @brief The timers: a repeat of the request (sc.send) when due, or the bound.
 *  @return MGW_SCANNER_OK, MGW_SCANNER_ERR_TIMEOUT (once; the scan is over), MGW_SCANNER_ERR_NULL */
int mgw_scanner_tick(mgw_scanner *sc, uint32_t now);

#endif /* MGW_SCANNER_H */
