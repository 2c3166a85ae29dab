/**
 * @file channel_vectors.h
 * @brief Frame-sequence vectors of the gateway channel, shared by the firmware image and the
 *        host builds of the channel driver (run_channel.c).
 *
 * The data (channel_data.c) is generated on the host by make_channel_vectors.py: per sequence
 * the tracker settings of its modes (literals of the kernel's real type, as in vectors.h) and
 * the events a host runner applies, in order, with their arrival ticks (microseconds).
 */
#ifndef FW_CHANNEL_VECTORS_H
#define FW_CHANNEL_VECTORS_H

#include "mgw_config.h"

#include <stdint.h>

/** @name Event kinds (fw_ch_event.kind) */
/**@{*/
#define FW_CH_FRAME 0u  /**< a received frame the node routes to a channel (by ID or payload) */
#define FW_CH_CHECK 1u  /**< the receive loop's stale check of every mode */
#define FW_CH_FINISH 2u /**< the accelerator's end of stream: every channel finishes */
#define FW_CH_BUSOFF 3u /**< the controller went bus-off: modes with samples marked stale */
/**@}*/

/** One event of a sequence. */
typedef struct {
    uint32_t tick;   /**< arrival tick, microseconds */
    uint32_t data;   /**< FRAME: offset of its data bytes in fw_ch_bytes */
    uint16_t can_id; /**< FRAME: 11-bit CAN ID */
    uint8_t kind;    /**< FW_CH_* */
    uint8_t len;     /**< FRAME: data bytes (8 classic, 64 FD) */
} fw_ch_event;

/** Settings of one mode: the fields of mgw_mode_config besides fs. */
typedef struct {
    mgw_real f0, cycles, memory_s, tolerance, min_retune_s, samples_per_period;
    int estimator;
    int adapt;
} fw_ch_mode;

/** One recorded sequence: a gateway node with n_modes channels fed its events. */
typedef struct {
    const char *name;
    mgw_real fs;
    uint32_t n_modes;
    const fw_ch_mode *modes;
    uint32_t n_events;
    const fw_ch_event *events;
} fw_ch_seq;

extern const fw_ch_seq fw_ch_seqs[];
extern const uint32_t fw_ch_seq_count;
extern const uint8_t fw_ch_bytes[];

#endif /* FW_CHANNEL_VECTORS_H */
