/**
 * @file mgw_tracker.h
 * @brief One mode end to end: wavelet filter (decimating) followed by mgw_mode.
 *
 * The host-side (offline) equivalent of FPGA filter + Nios II software. The filter is only
 * evaluated at the decimated instants (every D-th input), so filtering costs len / D
 * multiply-adds per input sample. During a retune the old and the new filter both run.
 *
 * Lifecycle: mgw_mode_config_default() / edit, mgw_tracker_init(), then mgw_tracker_process()
 * on blocks of any length (1 included). No destroy: the state is caller-owned memory.
 */
#ifndef MGW_TRACKER_H
#define MGW_TRACKER_H

#include "mgw_mode.h"
#include "mgw_wavelet.h"

/** State of one tracked mode including its filters (caller-owned). */
typedef struct {
    mgw_mode mode;          /**< software part */
    mgw_ring ring;          /**< input history */
    mgw_wavelet filt[2];    /**< active and pending filters */
    uint32_t active;        /**< index of the active filter in filt */
    int pending;            /**< filt[1 - active] runs in parallel */
    uint32_t phase;         /**< inputs since the last decimated instant */
    uint64_t index;         /**< inputs consumed so far */
} mgw_tracker;

/**
 * @brief Initialise a tracker.
 * @param t state (caller-owned)
 * @param cfg configuration (see mgw_mode_init for the checks)
 * @return MGW_OK or a negative MGW_ERR_* code
 */
int mgw_tracker_init(mgw_tracker *t, const mgw_mode_config *cfg);

/**
 * @brief Upper bound on the estimates that @p n more input samples can produce.
 * @param t tracker
 * @param n number of input samples
 */
size_t mgw_tracker_max_estimates(const mgw_tracker *t, size_t n);

/**
 * @brief Process a block of input samples.
 *
 * A non-finite sample is replaced by zero and the next estimate is flagged MGW_ST_BAD_INPUT.
 * Processing stops early, before the sample whose estimate would not fit in @p out.
 *
 * @param t tracker
 * @param x input samples
 * @param n number of samples
 * @param out estimates (one per decimated instant)
 * @param cap capacity of @p out
 * @param consumed number of input samples consumed (out), may be NULL
 * @return number of estimates written
 */
size_t mgw_tracker_process(mgw_tracker *t, const mgw_real *x, size_t n, mgw_estimate *out,
                           size_t cap, size_t *consumed);

#endif /* MGW_TRACKER_H */
