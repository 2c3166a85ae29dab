/**
 * @file run_vectors.h
 * @brief Run every test case of vectors.h through mgw_tracker and report the estimates.
 *
 * Portable C99: the same code runs in the firmware image (lines go out by semihosting) and on
 * the host (lines go to stdout), so both outputs can be compared line by line.
 */
#ifndef FW_RUN_VECTORS_H
#define FW_RUN_VECTORS_H

#include <stdint.h>

#include "mgw_mode.h"
#include "vectors.h"

/** Receives one NUL-terminated output line, '\n' included. */
typedef void (*fw_emit_fn)(const char *line);

/**
 * @brief Track every case, one input sample per call as an ADC interrupt would.
 * @param emit line sink
 * @param only name of the single case to run, or NULL for all of them
 * @return number of failed cases (0: all ran; the numbers themselves are checked on the host)
 */
uint32_t fw_run_vectors(fw_emit_fn emit, const char *only);

/**
 * @brief The tracker configuration of a case, by the calling sequence of csrc/README.md
 *        (defaults, then the case's settings).
 * @param c the case
 * @param cfg configuration to fill
 */
void fw_case_config(const fw_case *c, mgw_mode_config *cfg);

#endif /* FW_RUN_VECTORS_H */
