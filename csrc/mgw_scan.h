/**
 * @file mgw_scan.h
 * @brief The modes in an accelerator's scan (ScanRequest / ScanBin, docs/protocol.md): the
 *        gateway's decision, as the gateway node or its firmware takes it.
 *
 * The scan is a constant-Q bank of complex Morlet filters over the first seconds of the raw
 * samples: MGW_SCAN_BINS_PER_OCTAVE bins per octave from the request's lo_hz (bin k at
 * lo_hz 2^(k / MGW_SCAN_BINS_PER_OCTAVE), up to at most hi_hz), MGW_SCAN_CYCLES cycles each,
 * and per bin the mean power of the filter's output and its envelope statistic
 * mean|c|^4 / (mean|c|^2)^2 - 1 (about 1 for a random-excited mode, about 0 for a sinusoid).
 *
 * A peak is a bin k (not the band's first or last) whose power is above its lower neighbour's
 * and at least its upper one's, and
 *  - has at least MGW_SCAN_MIN_AVERAGES independent averages behind it (mgw_scan_averages);
 *  - stands out of its valleys: the deeper side's lowest power between the bin and the next
 *    higher bin that way (or the band's edge) is under power / (1 + MGW_SCAN_PROMINENCE_SIGMAS
 *    s), s the bin estimate's relative standard deviation 1 / sqrt(averages);
 *  - has MGW_SCAN_CONTRAST times the median power of the bins within half an octave of it.
 * Its frequency is interpolated by a parabola through the log powers of the three bins; it is
 * a harmonic line, not a mode, when its envelope statistic is under MGW_SCAN_LINE_ENVELOPE.
 * A bin whose power is not finite and positive was not measured: it is in no peak, no valley
 * and no median.
 *
 * C99, no heap, no stdio, no state. gateway/scan.py calls it; tests/scan_oracle.py is the
 * independent check.
 */
#ifndef MGW_SCAN_H
#define MGW_SCAN_H

#include "mgw_config.h"

/** @name The bank (what the accelerator and the gateway agree on) and the peak rules */
/**@{*/
#define MGW_SCAN_BINS_PER_OCTAVE 48u
#define MGW_SCAN_MAX_BINS 512u            /**< ScanBin's 9-bit Bin */
#define MGW_SCAN_CYCLES MGW_C(60.0)       /**< cycles of each filter's Morlet envelope */
#define MGW_SCAN_SUPPORT MGW_C(3.0)       /**< envelope half-width of a filter, in sigmas */
#define MGW_SCAN_PROMINENCE_SIGMAS MGW_C(4.0)
#define MGW_SCAN_CONTRAST MGW_C(4.0)
#define MGW_SCAN_MIN_AVERAGES MGW_C(4.0)
#define MGW_SCAN_LINE_ENVELOPE MGW_C(0.35)
/**@}*/

/** The band and record a scan answers (ScanRequest's LoHz, HiHz, Seconds). */
typedef struct {
    mgw_real lo_hz;   /**< lowest bin's centre, Hz, > 0 */
    mgw_real hi_hz;   /**< highest bin at most this, Hz, > lo_hz */
    mgw_real seconds; /**< record scanned, s, > 0 */
} mgw_scan_band;

/** One peak of the scan. */
typedef struct {
    mgw_real freq_hz;  /**< interpolated frequency */
    mgw_real contrast; /**< power over the median of the half octave around */
    mgw_real envelope; /**< the bin's envelope statistic */
    mgw_real power;    /**< the bin's power */
    uint32_t bin;      /**< the bin */
    int line;          /**< 1: a harmonic line (envelope under MGW_SCAN_LINE_ENVELOPE), 0: a mode */
    int chosen;        /**< 1: a mode among those kept (mgw_scan_choose; 0 from mgw_scan_peaks) */
} mgw_scan_peak;

/** @name Return codes (besides MGW_OK and MGW_ERR_NULL) */
/**@{*/
#define MGW_SCAN_ERR_REQUEST -20 /**< lo_hz, hi_hz or seconds not finite and in order, or more
                                      than MGW_SCAN_MAX_BINS bins */
#define MGW_SCAN_ERR_BINS -21    /**< the number of bins given is not the request's */
/**@}*/

/**
 * @brief Number of bins of a scan from @p lo_hz up to at most @p hi_hz (0 if not 0 < lo < hi,
 *        both finite).
 */
uint32_t mgw_scan_bin_count(mgw_real lo_hz, mgw_real hi_hz);

/** @brief Centre frequency of bin @p k, lo_hz 2^(k / MGW_SCAN_BINS_PER_OCTAVE). */
mgw_real mgw_scan_bin_freq(mgw_real lo_hz, mgw_real k);

/**
 * @brief Independent averages behind a bin's mean power over @p seconds of a random process:
 *        the record's used length (seconds minus the filter's span) times the filter's noise
 *        bandwidth, sqrt(pi) f / MGW_SCAN_CYCLES.
 */
mgw_real mgw_scan_averages(mgw_real f_hz, mgw_real seconds);

/**
 * @brief The peaks of a scan, in the order of their bins.
 * @param band the request the bins answer
 * @param power mean power per bin (n values; not finite or not positive: not measured)
 * @param envelope envelope statistic per bin (n values)
 * @param n number of bins: mgw_scan_bin_count(band->lo_hz, band->hi_hz)
 * @param out where the peaks go (cap entries; may be NULL when cap is 0)
 * @param cap capacity of @p out
 * @param found number of peaks (out; those beyond cap are counted, not written)
 * @return MGW_OK, MGW_ERR_NULL, MGW_SCAN_ERR_REQUEST or MGW_SCAN_ERR_BINS
 */
int mgw_scan_peaks(const mgw_scan_band *band, const mgw_real *power, const mgw_real *envelope, uint32_t n,
                   mgw_scan_peak *out, uint32_t cap, uint32_t *found);

/**
 * @brief Keep the @p most strongest modes of a scan's peaks (all of them when @p most is 0):
 *        their chosen is set to 1, every other peak's to 0. The strongest is the highest
 *        power; of equal powers the lower bin. Harmonic lines are never chosen.
 * @param peaks the peaks of mgw_scan_peaks (n of them; NULL only when n is 0)
 * @return the number of modes chosen
 */
uint32_t mgw_scan_choose(mgw_scan_peak *peaks, uint32_t n, uint32_t most);

#endif /* MGW_SCAN_H */
