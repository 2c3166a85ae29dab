/**
 * @file mgw_link.h
 * @brief One mode's path from a received FilteredSample frame to its ModalResult frames.
 *
 * The common case of the gateway's per-frame work, in one call: a classic FilteredSample
 * frame of the active filter, with the next alive counter and the next decimated instant,
 * while no filter transition is in progress. mgw_link_filtered() unpacks it (CRC), counts it
 * in the stream's E2E checker, feeds the value to the mode's estimator (mgw_mode_update) and,
 * when the estimator asks for nothing, packs the estimate into ModalResultA and B.
 *
 * Everything else (the first frame of a stream, a lost or repeated frame, a gap in the
 * sample indices, a pending-filter output, a bad value, a filter transition) is left to the
 * caller's general path: mgw_link_filtered() then returns MGW_LINK_DEFER having changed
 * nothing, so the caller handles the frame as if this function did not exist. The result is
 * the same bytes and the same estimator state either way (tests/test_link_fastpath.py).
 *
 * The io struct carries the mode's place in its stream from call to call: the caller sets it
 * up once (and again whenever its general path has handled a frame of the mode), then calls
 * per received frame of FilteredSample_Mxx (mode = xx):
 *
 *     io.now = clock in the checker's ticks;
 *     rc = mgw_link_filtered(&mode_state, &checker, data, dlc, &io);
 *     MGW_LINK_DONE:  one more estimate (io.est at io.index); if io.published, send
 *                     io.frame_a (0x300) and io.frame_b (0x301): io.counter_a/b advanced
 *     MGW_LINK_FED:   the estimator took io.value at io.index and returned io.action / io.est;
 *                     start the retune (MGW_ACT_START) or handle the swap, then publish io.est
 *     MGW_LINK_DEFER: decode and handle the frame on the general path
 *
 * On DONE and FED, io.last_index, io.unwrap_prev, io.value and io.previous move on to the
 * instant just fed; on DONE io.estimates counts it. Setting up io (all "in" and "in/out"
 * fields) from the general path's state:
 *
 *     io.last_index = index of the last instant fed; io.unwrap_prev = last unwrapped index
 *     of the stream; io.value, io.previous = the last two values fed (newest first);
 *     io.counter_a/b = alive counters of the next ModalResult A/B; io.estimates = estimates so
 *     far; io.publish_every; io.allow_pending and io.defer_after (retune in flight).
 *
 * C99, no heap, no stdio, no global state.
 */
#ifndef MGW_LINK_H
#define MGW_LINK_H

#include <stddef.h>
#include <stdint.h>

#include "mgw_config.h"
#include "mgw_frames.h"
#include "mgw_mode.h"

#define MGW_LINK_DONE 0  /**< fed, estimate packed into frame_a / frame_b, counters advanced */
#define MGW_LINK_FED 1   /**< fed; the caller acts on io->action and publishes io->est itself */
#define MGW_LINK_DEFER 2 /**< not handled here: nothing was changed */
#define MGW_LINK_ERR_NULL -1

/** Inputs and outputs of one mgw_link_filtered() call (caller-owned, one per mode). */
typedef struct {
    /* in */
    uint32_t now;            /**< caller's clock in the checker's ticks */
    uint32_t invalid_mask;   /**< estimate status bits that clear MGW_RESULT_VALID */
    uint32_t retuning_mask;  /**< estimate status bits that set MGW_RESULT_RETUNING */
    uint32_t publish_every;  /**< pack the estimates number 0, N, 2N, ... (counting io.estimates);
                                  0: pack none */
    int64_t defer_after;     /**< decline an instant with an index above this one (the caller's
                                  retry of a tune request is due there); INT64_MAX: none */
    uint8_t mode;            /**< 0..15: the frame's CAN ID is MGW_ID_FILTERED_SAMPLE(mode) */
    uint8_t allow_pending;   /**< nonzero: the estimator's retune has been requested but not yet
                                  acknowledged, so the active filter's output is fed alone */
    /* in and out */
    uint8_t counter_a;       /**< alive counter of the next ModalResultA of this mode */
    uint8_t counter_b;       /**< ... and of ModalResultB; both advanced when published */
    int64_t last_index;      /**< input sample index of the last instant fed to the estimator */
    int64_t unwrap_prev;     /**< last unwrapped SampleIndex of this stream (any frame) */
    uint64_t estimates;      /**< estimates of this mode so far; one more on MGW_LINK_DONE */
    mgw_real value;          /**< the filtered sample fed last */
    mgw_real previous;       /**< the one fed before it */
    /* out (DONE and FED) */
    int action;              /**< what mgw_mode_update returned (MGW_ACT_*) */
    int64_t index;           /**< unwrapped sample index of the instant: last_index + D */
    mgw_estimate est;        /**< the estimator's output for it */
    uint8_t published;       /**< DONE: frame_a and frame_b hold this estimate's ModalResult */
    uint8_t frame_a[8];      /**< ModalResultA (DONE, published) */
    uint8_t frame_b[8];      /**< ModalResultB (DONE, published) */
} mgw_link_io;

/**
 * @brief Handle one received FilteredSample frame on the common path, or decline it.
 * @param m the mode's estimator (mgw_mode_init'ed)
 * @param chk the E2E checker of this mode's FilteredSample stream (mgw_e2e_init_msg'ed)
 * @param data the frame's data bytes, len of them
 * @param io the call's inputs and outputs
 * @return MGW_LINK_DONE, MGW_LINK_FED, MGW_LINK_DEFER, or MGW_LINK_ERR_NULL
 *
 * It declines (MGW_LINK_DEFER, nothing written but io->action = MGW_ACT_NONE) unless: len is
 * 8 and the CRC is right; the value is finite and the counter valid; the checker is
 * synchronised and the counter is its last + 1; Pending is 0; the estimator has no retune
 * pending (unless io->allow_pending); and the sample index is io->last_index + D modulo 2^16,
 * at most io->defer_after, with io->unwrap_prev close enough to it (less than 2^15 away) for
 * the stream's unwrapping to agree.
 * It returns MGW_LINK_FED instead of DONE when the estimator asks for an action or an
 * estimate field is not finite: publishing is then the caller's.
 */
int mgw_link_filtered(mgw_mode *m, mgw_e2e_checker *chk, const uint8_t *data, size_t len,
                      mgw_link_io *io);

#endif /* MGW_LINK_H */
