/**
 * @file ram_probe.c
 * @brief Compiled, never linked: `nm -S` on this object reports sizeof of the per-mode state.
 *
 * Build it with the firmware flags and the MGW_MAX_TAPS / MGW_MAX_HIST under study; the size
 * of each symbol is the RAM one tracked mode needs in that configuration (size_table.py).
 */
#include "mgw_tracker.h"

mgw_tracker ram_probe_tracker; /* filtering in software: mgw_tracker_process */
mgw_mode ram_probe_mode;       /* filtering elsewhere (FPGA): mgw_mode_update only */
