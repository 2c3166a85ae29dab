/**
 * @file mgw_channel.h
 * @brief The gateway's whole logic for one mode: frames in, frames and estimate rows out.
 *
 * What the paper's soft processor runs next to the FPGA filter for one tracked mode. The
 * channel owns everything about the mode: the E2E checkers of its streams (FilteredSample_Mxx,
 * the mode's FilteredSampleFD and TuneAck frames), index unwrapping, the bridging of short
 * gaps with the last model's prediction, resynchronisation after a jump, the retune handshake
 * (TuneRequest, acknowledge, retries, abandon), the old and new filters' paired outputs
 * during a transition (a lost one of either predicted, so that the swap stays in step with
 * the accelerator's), the re-acquisition scan a re-acquisition asks of the accelerator
 * (RescanRequest, RescanResult, the new filter's history; mode_cfg.rescan), stale marking, publish_every, the mapping of the estimate's status to
 * ModalResult flags, and its counters. Time comes in as an argument (ticks of the caller's
 * clock, microseconds in the Python runner); no clock, heap or stdio.
 *
 * Lifecycle (CMSIS style: the caller owns the state and the output buffers):
 *
 *     mgw_channel ch; mgw_channel_config cfg;
 *     mgw_channel_config_default(&cfg, &mode_cfg, mode);
 *     mgw_channel_init(&ch, &cfg, rows, n_rows, frames, n_frames);   // buffers: see below
 *     per received frame of the mode (mgw_gateway.h routes them and calls all of these):
 *         mgw_channel_filtered(&ch, data, len, now)       FilteredSample_Mxx (classic)
 *         mgw_channel_filtered_fd(&ch, &fd, counter, now) FilteredSampleFD of this mode
 *         mgw_channel_ack(&ch, &ack, counter, now)        TuneAck of this mode
 *         mgw_channel_rescan_result(&ch, &r, counter, now) RescanResult of this mode
 *     or raw samples filtered in software (a DAQ's signal): mgw_channel_samples(&ch, &tracker, x, n, &used)
 *     before streaming:   mgw_channel_configure(&ch) (the start-up TuneRequest; resend until acked)
 *     about every 0.2 s:  mgw_channel_stale_due(&ch, now) -> mgw_channel_mark_stale(&ch, 1)
 *     controller bus-off: mgw_channel_mark_stale(&ch, 0) (if it has had samples)
 *     bus failed, reopened: mgw_channel_bus_failed(&ch)
 *     end of stream:      mgw_channel_finish(&ch)
 *     after each call:    ch.out.n_rows rows (estimates, in order) to store;
 *                         ch.out.n_frames frames (TuneRequest or RescanRequest,
 *                         ModalResultA/B) to send.
 *
 * Output capacity: one call makes at most MGW_CHANNEL_ROWS_PER_CALL(max_bridge) rows and
 * MGW_CHANNEL_FRAMES_PER_CALL(max_bridge) frames; mgw_channel_init refuses smaller buffers.
 *
 * C99, no heap, no stdio, no global state.
 */
#ifndef MGW_CHANNEL_H
#define MGW_CHANNEL_H

#include <stddef.h>
#include <stdint.h>

#include "mgw_config.h"
#include "mgw_frames.h"
#include "mgw_mode.h"
#include "mgw_tracker.h"

/** @name Status bits the channel sets (beyond the kernel's MGW_ST_*) */
/**@{*/
#define MGW_ST_STALE 0x0400u     /**< no fresh filtered sample for stale_after ticks */
#define MGW_ST_BRIDGED 0x0800u   /**< this instant's sample was lost: predicted, not measured */
#define MGW_ST_RESYNC 0x1000u    /**< the stream jumped: the estimator started afresh */
#define MGW_ST_NONFINITE 0x2000u /**< a non-finite estimate field was replaced by 0 */
/** An estimate with any of these bits is published without MGW_RESULT_VALID. */
#define MGW_ST_NODE_INVALID_MASK (MGW_ST_INVALID_MASK | MGW_ST_STALE | MGW_ST_BRIDGED | MGW_ST_NONFINITE)
/**@}*/

/** Largest max_bridge (lost instants predicted) a channel accepts. */
#define MGW_CHANNEL_MAX_BRIDGE 1024u
/** Instants an FD output may wait for its partner from the other filter during a transition
 *  (each filter's outputs come in FilteredSampleFD frames of their own, so the two streams are
 *  a frame apart, either way, from an accelerator that sends each when full; one that sends a
 *  block's frames filter by filter, two or more): four frames' worth. */
#define MGW_CHANNEL_WINDOW (4u * MGW_FILTERED_SAMPLE_FD_SLOTS)
/** Rows one call can make: every sample of an FD frame may bridge a gap, plus a stash, plus
 *  the instants waiting in the FD window. */
#define MGW_CHANNEL_ROWS_PER_CALL(max_bridge) \
    ((uint32_t)MGW_FILTERED_SAMPLE_FD_SLOTS * ((uint32_t)(max_bridge) + 2u) + 1u + MGW_CHANNEL_WINDOW)
/** Frames one call can make: a TuneRequest (or RescanRequest) and ModalResult A and B per row,
 *  and a stale mark. */
#define MGW_CHANNEL_FRAMES_PER_CALL(max_bridge) (3u * MGW_CHANNEL_ROWS_PER_CALL(max_bridge) + 2u)

/** @name Return codes */
/**@{*/
#define MGW_CHANNEL_OK 0
#define MGW_CHANNEL_IGNORED 1        /**< the frame was not new intact data (counted, not used) */
#define MGW_CHANNEL_ERR_NULL -1
#define MGW_CHANNEL_ERR_CONFIG -2    /**< a setting out of range (see mgw_channel_init) */
#define MGW_CHANNEL_ERR_BUFFER -3    /**< an output buffer smaller than one call can fill */
/**@}*/

/** Settings of one channel (fixed at init). */
typedef struct {
    mgw_mode_config mode_cfg;   /**< the estimator's configuration */
    uint8_t mode;               /**< 0..15: CAN IDs and the Mode signal */
    uint8_t publish;            /**< nonzero: send ModalResult frames */
    uint8_t max_retries;        /**< TuneRequest resends before a retune is abandoned (RescanRequest
                                     resends before the ordinary retune to the guide instead) */
    uint32_t publish_every;     /**< >= 1: publish estimates number 0, N, 2N, ... */
    uint32_t ack_timeout;       /**< decimated instants without TuneAck before a resend */
    uint32_t max_bridge;        /**< longest gap (lost instants) bridged; longer: resync */
    uint32_t stale_after;       /**< ticks without a filtered sample before the stale mark */
    uint32_t timeout_classic;   /**< E2E NO_NEW_DATA supervision of FilteredSample_Mxx, ticks (0: none) */
    uint32_t timeout_fd;        /**< ... of the mode's FilteredSampleFD stream */
    uint32_t timeout_ack;       /**< ... of its TuneAck stream (and of its RescanResult stream) */
    uint8_t *request_ids;       /**< shared RequestId counter (1..255) of the gateway's channels;
                                     NULL: the channel counts its own */
} mgw_channel_config;

/** One estimate for the results (caller-owned buffer). */
typedef struct {
    int64_t index;      /**< unwrapped sample index of the instant (IndexTag: its low 8 bits) */
    int64_t time_index; /**< index + the stream's offset: the row's time is time_index / fs */
    mgw_estimate est;   /**< estimate; status carries the MGW_ST_* channel bits */
    uint8_t mode;       /**< the channel's mode */
    uint8_t n_frames;   /**< frames its estimate sent (ModalResult A and B when published): the
                             last n_frames of the call's frames when the row was made */
} mgw_channel_row;

/** One classic frame to send. */
typedef struct {
    uint16_t can_id;
    uint8_t len;
    uint8_t mode;       /**< the mode whose channel made it (MGW_FRAME_NO_MODE: the node's) */
    uint8_t data[8];
} mgw_channel_frame;

/** mgw_channel_frame.mode of a frame that is no mode's (Heartbeat_GATEWAY). */
#define MGW_FRAME_NO_MODE 0xFFu

/** Counters of one channel (read them; the channel writes them). */
typedef struct {
    uint64_t frames;           /**< frames of this mode handed to the channel */
    uint64_t rejected_frames;  /**< of which not new intact data (E2E, CRC, value, length) */
    uint64_t estimates;
    uint64_t published;        /**< estimates sent as ModalResult A and B */
    uint32_t retunes;
    uint32_t tune_requests;
    uint32_t tune_retries;
    uint32_t tunes_abandoned;
    uint32_t transitions_lost;
    uint32_t samples_bridged;  /**< lost instants predicted */
    uint32_t gaps;             /**< gaps bridged */
    uint32_t late_samples;     /**< repeated or out-of-order instants dropped */
    uint32_t resyncs;
    uint32_t stale_events;
    uint32_t nonfinite;
    uint32_t frames_sent;
    uint32_t pack_failures;    /**< frames that could not be packed (not expected) */
    uint32_t rescan_requests;  /**< re-acquisitions asked of the accelerator's scan (resends not counted) */
    uint32_t rescans_kept;     /**< of which the scan found the mode at the filter's centre */
    uint32_t rescan_fallbacks; /**< of which refused or unanswered: the ordinary retune to the guide */
    uint32_t pending_unused;   /**< new-filter outputs no instant took: none in a transition wanted
                                    them, their instant was fed or was never reached, or a repeat */
} mgw_channel_stats;

/** What one call produced (points into the caller's buffers). */
typedef struct {
    mgw_channel_row *rows;
    mgw_channel_frame *frames;
    uint32_t rows_cap, frames_cap;
    uint32_t n_rows, n_frames;
} mgw_channel_out;

/** State of one channel (caller-owned; fields read-only for the caller). */
typedef struct {
    mgw_channel_config cfg;
    mgw_mode est;
    mgw_e2e_checker chk;        /**< FilteredSample_Mxx */
    mgw_e2e_checker chk_crc;    /**< FilteredSample_Mxx frames with a wrong CRC */
    mgw_e2e_checker chk_fd;     /**< FilteredSampleFD of this mode */
    mgw_e2e_checker chk_ack;    /**< TuneAck of this mode */
    mgw_e2e_checker chk_rescan; /**< RescanResult of this mode */
    mgw_channel_out out;
    mgw_channel_stats stats;
    mgw_estimate latest;        /**< the last estimate stored (stale mark, bridging model) */
    int64_t latest_time_index;
    int64_t unwrap_prev, unwrap_fd_prev;
    int64_t last_index, offset;
    int64_t stash_index, early_index;
    int64_t request_index, ack_index;
    int64_t rescan_first;       /**< index of the new filter's first history output */
    uint64_t estimates;         /**< for publish_every */
    mgw_real hist_y1, hist_y2;  /**< the last two active outputs fed, newest first */
    mgw_real stash_y, early_y;
    /* FD frames: outputs waiting for their partner, for the instants last_index + D * (1 +
       k), k = 0 .. MGW_CHANNEL_WINDOW - 1, at slot (win_head + k) % MGW_CHANNEL_WINDOW */
    mgw_real win_active[MGW_CHANNEL_WINDOW], win_pending[MGW_CHANNEL_WINDOW];
    uint8_t win_has[MGW_CHANNEL_WINDOW]; /**< WIN_ACTIVE | WIN_PENDING bits per slot */
    int64_t win_newest_active;  /**< newest active FD output received (fed or waiting) */
    int64_t win_newest_pending; /**< newest pending FD output received */
    mgw_real gap_a1, gap_a2;    /**< the bridging model of the gap being fed from the window */
    uint8_t win_head, have_win_active, have_win_pending, win_in_gap;
    mgw_real request_freq;
    uint32_t last_rx;           /**< tick of the last filtered sample */
    uint32_t carry;             /**< channel status bits for the next estimate */
    uint8_t own_request_ids;
    uint8_t request_id;         /**< of the retune in flight; 0: none */
    uint8_t retries;
    uint8_t counter_a, counter_b, counter_tune, counter_rescan;
    uint8_t rescan;             /**< the request in flight is a RescanRequest: 1 unanswered,
                                     2 moved, its history to come */
    uint16_t rescan_need, rescan_got; /**< history outputs of the new filter: announced, received */
    uint16_t rescan_head;       /**< of them lost before the first received (predicted backwards) */
    uint8_t have_unwrap, have_unwrap_fd, have_last, have_hist, have_stash, have_early;
    uint8_t have_ack, have_rx, have_latest, stale;
} mgw_channel;

/**
 * @brief Default settings for mode @p mode with estimator configuration @p mode_cfg: publish
 *        every estimate, ack_timeout 25 instants, 3 retries, max_bridge 64, stale after 1 s
 *        and E2E supervision at 5 cycle times of the DBC, in microsecond ticks.
 */
void mgw_channel_config_default(mgw_channel_config *cfg, const mgw_mode_config *mode_cfg, uint8_t mode);

/**
 * @brief Check the settings and start a channel.
 * @param ch state (caller-owned)
 * @param cfg settings (copied)
 * @param rows, rows_cap, frames, frames_cap output buffers (kept by the channel)
 * @return MGW_CHANNEL_OK, MGW_CHANNEL_ERR_CONFIG (mode > 15, publish_every 0, max_bridge above
 *         MGW_CHANNEL_MAX_BRIDGE, or mgw_mode_init refused mode_cfg), MGW_CHANNEL_ERR_BUFFER,
 *         MGW_CHANNEL_ERR_NULL
 */
int mgw_channel_init(mgw_channel *ch, const mgw_channel_config *cfg, mgw_channel_row *rows,
                     uint32_t rows_cap, mgw_channel_frame *frames, uint32_t frames_cap);

/** @brief A received FilteredSample_Mxx frame of this mode (@p len data bytes). */
int mgw_channel_filtered(mgw_channel *ch, const uint8_t *data, size_t len, uint32_t now);

/** @brief A FilteredSampleFD frame of this mode, unpacked with a right CRC (MGW_FRAME_OK or
 *         MGW_FRAME_BAD_VALUE from mgw_unpack_filtered_sample_fd: @p unpack_status). */
int mgw_channel_filtered_fd(mgw_channel *ch, const mgw_filtered_sample_fd *fd, uint8_t counter,
                            int unpack_status, uint32_t now);

/** @brief A TuneAck frame of this mode, unpacked with a right CRC (@p unpack_status as above). */
int mgw_channel_ack(mgw_channel *ch, const mgw_tune_ack *ack, uint8_t counter, int unpack_status,
                    uint32_t now);

/**
 * @brief A RescanResult frame of this mode, unpacked with a right CRC (@p unpack_status as
 *        above). MOVED: the mode follows the accelerator's filter to its new centre, at once
 *        with the history that follows, or in parallel (History 0); KEPT: the re-acquisition
 *        is cancelled (mgw_mode_reject_reacquisition); REFUSED: the ordinary retune to the
 *        guide's frequency instead.
 */
int mgw_channel_rescan_result(mgw_channel *ch, const mgw_rescan_result *r, uint8_t counter,
                              int unpack_status, uint32_t now);

/**
 * @brief An estimate made elsewhere (the filter and estimator in software: mgw_tracker, for
 *        a DAQ's signal) through the channel's output: the non-finite check, publish_every,
 *        the status mapping and the ModalResult frames, and its row (index = est->index).
 */
int mgw_channel_estimate(mgw_channel *ch, const mgw_estimate *est);

/**
 * @brief Raw samples filtered in software instead of by the accelerator: @p tracker
 *        (caller-owned, initialised with this channel's mode_cfg) runs on x[0..n), and each
 *        of its estimates goes out through the channel as mgw_channel_estimate sends one
 *        (the non-finite check, publish_every, the status mapping, the ModalResult frames,
 *        its row). The tracker retunes its own filters: the channel's estimator and retune
 *        handshake are not used on this path. Stops before an estimate that would not fit
 *        in the output buffers; call again with the rest after reading the output.
 * @param consumed samples taken (out): n, or fewer when the output is full
 * @return MGW_CHANNEL_OK or MGW_CHANNEL_ERR_NULL
 */
int mgw_channel_samples(mgw_channel *ch, mgw_tracker *tracker, const mgw_real *x, size_t n,
                        size_t *consumed);

/** RequestId of the start-up configuration (retunes use 1..255; see docs/protocol.md). */
#define MGW_CHANNEL_STARTUP_REQUEST_ID 0u

/**
 * @brief The start-up TuneRequest of this mode (RequestId 0, f0 on the request's 1e-4 Hz grid,
 *        the configured cycles) into the output, with the mode's TuneRequest alive counter.
 *        The caller sends it (again while unacknowledged) before the stream starts; the
 *        accelerator's TuneAck with RequestId 0 answers it (mgw_channel_ack ignores it: the
 *        caller reads the unpacked frame).
 * @return MGW_CHANNEL_OK, or MGW_CHANNEL_ERR_CONFIG if f0 or cycles do not fit the frame
 */
int mgw_channel_configure(mgw_channel *ch);

/** @brief 1 if the mode has had samples, none for more than stale_after ticks, and is not
 *         marked stale yet. @p now may be a reading taken before the last sample's (not late
 *         then); readings compared must be less than 2^31 ticks apart. */
int mgw_channel_stale_due(const mgw_channel *ch, uint32_t now);

/** @brief Flag the last estimate stale until fresh data (and republish it so flagged if
 *         @p publish and the channel publishes); counts a stale event. */
int mgw_channel_mark_stale(mgw_channel *ch, int publish);

/** @brief The bus failed and was reopened: the next estimate carries MGW_ST_STALE. */
int mgw_channel_bus_failed(mgw_channel *ch);

/** @brief End of stream: an active output still waiting for its pending partner is fed alone. */
int mgw_channel_finish(mgw_channel *ch);

/** @brief Poll the channel's E2E checkers for NO_NEW_DATA at @p now. */
void mgw_channel_poll(mgw_channel *ch, uint32_t now);

/** @brief The channel's E2E counters added up (all its streams). */
void mgw_channel_e2e_totals(const mgw_channel *ch, mgw_e2e_counters *total);

#endif /* MGW_CHANNEL_H */
