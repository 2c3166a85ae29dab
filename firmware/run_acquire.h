/**
 * @file run_acquire.h
 * @brief The gateway node finding its modes in each recorded scan exchange of scan_vectors.h,
 *        every mode and frame reported.
 *
 * Portable C99, like run_channel.h: the same code runs in the firmware image and on the host.
 */
#ifndef FW_RUN_ACQUIRE_H
#define FW_RUN_ACQUIRE_H

#include <stdint.h>

#include "run_vectors.h" /* fw_emit_fn */

/**
 * @brief Run every exchange.
 * @return number of exchanges whose modes were not configured (the outputs are checked on the host)
 */
uint32_t fw_run_acquire(fw_emit_fn emit);

#endif /* FW_RUN_ACQUIRE_H */
