/**
 * @file run_channel.h
 * @brief Replay the frame sequences of channel_vectors.h into one mgw_channel per mode and
 *        report every row and frame they produce.
 *
 * Portable C99, like run_vectors.h: the same code runs in the firmware image and on the host.
 */
#ifndef FW_RUN_CHANNEL_H
#define FW_RUN_CHANNEL_H

#include <stdint.h>

#include "run_vectors.h" /* fw_emit_fn */

/**
 * @brief Replay every sequence (or the one named @p only).
 * @return number of failed sequences (0: all ran; the outputs are checked on the host)
 */
uint32_t fw_run_channel(fw_emit_fn emit, const char *only);

#endif /* FW_RUN_CHANNEL_H */
