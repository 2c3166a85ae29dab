/**
 * @file mgw_gateway.h
 * @brief The gateway node: one mgw_channel per mode behind one bus, frames in, frames and
 *        estimate rows out.
 *
 * What runs on the paper's soft processor next to the FPGA filter bank, for all its modes: it
 * routes each received frame to the channel of its mode (FilteredSample_Mxx by its CAN ID,
 * FilteredSampleFD and TuneAck by the mode in the payload, after their CRC), counts the FD and
 * TuneAck frames whose CRC is wrong (their mode cannot be trusted), runs the start-up
 * handshake (every mode's TuneRequest with RequestId 0, resent while unacknowledged, except to
 * a mode that streams, not stale, on a retune the node has asked: it runs on the accelerator's
 * own configuration, and a resend would set its filter back to the start; then
 * Heartbeat_GATEWAY, repeated until the first filtered sample) and, on the caller's ticks, the
 * stale marks and the E2E supervision. Time comes in as an argument (ticks, microseconds in
 * the Python runner); no clock, heap or stdio.
 *
 * With cfg.flutter it also runs the flutter monitor (mgw_flutter_monitor.h) on two of its
 * modes: every row of those modes (valid: no MGW_ST_INVALID_MASK bit), at time
 * time_index / fs, and every intact FlightCondition frame, at time SampleIndex / fs (the index
 * unwrapped), go to the monitor; each update it makes is published as FlutterWarning and
 * FlutterMargin and handed to the caller in out.flutter. mgw_gateway_finish ends the
 * monitor's stream at the newest row. Without cfg.flutter, FlightCondition is not routed.
 *
 * With cfg.pair it also runs the pair estimator (mgw_pair.h, two close modes from the raw
 * response, e.g. a flutter pair with a heavily damped mode) on the RawSample and RawSampleFD
 * frames the DAQ sends the accelerator, which the node overhears: after their E2E check, each
 * sample in index order (indices unwrapped; a gap of up to MGW_GATEWAY_PAIR_MAX_GAP missing
 * samples is filled with NaN, which the estimator flags; a longer one or a jump back restarts
 * it). Its estimates go out through two more channels, modes n_modes and n_modes + 1 (lower
 * frequency first): rows, ModalResult frames, and the flutter monitor if it is their pair.
 * The caller then gives n_modes + 2 channels and channel settings. Without cfg.pair,
 * RawSample and RawSampleFD are not routed.
 *
 * With cfg.acquire the node first finds its modes itself (run --mode auto): mgw_gateway_start
 * sends the ScanRequest of the scanner given to mgw_gateway_init_scan (mgw_scanner.h; repeats
 * and bound on the ticks), the ScanBin answers go to it, and once every bin has come the node
 * keeps the cfg.n_modes strongest modes of the scan (all of them, up to cfg.n_modes;
 * mgw_scan_choose), in frequency order as modes 0 .. n - 1, each configured as channel_cfgs[0]
 * (the template, whose f0 is only a stand-in) at the peak's frequency on the TuneRequest's
 * 1e-4 Hz grid, with, with cfg.separate, the cycles of mgw_separation_cycles against the
 * scan's other lines (the template's are the least; at most the TuneRequest's 65.535, unless
 * the template's are more) on its 1e-3 grid; then it runs the
 * start-up handshake in the same call. Until then cfg.n_modes reads 0 (no channel is in use)
 * and max_modes holds the limit; mode_peak[m] is the peak of mode m. A scan with no mode,
 * fewer modes than the flutter pair needs, a mode the template cannot be configured at, or no
 * complete scan within the scanner's bound fails the start-up (MGW_GATEWAY_ERR_NO_MODES,
 * _FEW_MODES, _MODE, _NO_SCAN). With cfg.pair as well, the pair's channels follow the scan's
 * modes (n_modes and n_modes + 1 once the scan is in), set as channel_cfgs[1] and [2] (given
 * as modes 1 and 2); with cfg.pair_from_scan the pair's two frequencies are the two strongest
 * of the modes kept (lower first, their peaks in pair_peak; fewer than two kept fail with
 * _FEW_MODES, a pair the estimator does not take with _PAIR), else pair_cfg's. A flutter pair
 * by index names two of the scan's modes (flutter_on_pair: the pair's). Raw
 * samples that come before the scan is in are counted (stats.raw_early), not estimated from:
 * the pair's channels do not exist yet.
 *
 * Lifecycle (the caller owns every buffer):
 *
 *     mgw_gateway gw; mgw_gateway_config gcfg; mgw_channel ch[N]; mgw_channel_config cc[N];
 *     mgw_gateway_config_default(&gcfg, N);           // and mgw_channel_config_default per mode
 *     mgw_gateway_init(&gw, &gcfg, ch, cc, rows, n_rows, frames, n_frames);
 *     with gcfg.acquire: mgw_scanner_init(&sc, ...); mgw_gateway_init_scan(&gw, &sc);
 *     mgw_gateway_start(&gw, now);                    // the start-up handshake (if gcfg.configure)
 *     per received standard-ID data frame: mgw_gateway_receive(&gw, id, data, len, now)
 *         (MGW_GATEWAY_NOT_ROUTED: not the channels'; the host decodes it, if it wants)
 *     about every 0.2 s:     mgw_gateway_tick(&gw, now)
 *     controller bus-off:    mgw_gateway_bus_off(&gw, now)
 *     bus failed, reopened:  mgw_gateway_bus_failed(&gw)
 *     end of stream:         mgw_gateway_finish(&gw)
 *     after each call:       gw.out.n_rows rows (each with its mode) to store, gw.out.n_frames
 *                            frames to send; gw.out.n_marked modes were marked stale;
 *                            gw.out.n_flutter flutter monitor updates.
 *
 * A negative return of start, receive or tick is the start-up handshake failing (see the
 * MGW_GATEWAY_ERR_* codes); the caller reports it (gw.fail_mode, gw.fail_status, gw.unacked).
 *
 * C99, no heap, no stdio, no global state.
 */
#ifndef MGW_GATEWAY_H
#define MGW_GATEWAY_H

#include <stddef.h>
#include <stdint.h>

#include "mgw_channel.h"
#include "mgw_flutter_monitor.h"
#include "mgw_pair.h"
#include "mgw_scanner.h"

/** The longest run of missing raw samples the pair estimator is given as NaN (flagged bad
 *  input); a longer one restarts it. */
#define MGW_GATEWAY_PAIR_MAX_GAP 50u
/** Raw samples one call gives the pair estimator at most: a gap and an FD frame's 14. */
#define MGW_GATEWAY_PAIR_SAMPLES (MGW_GATEWAY_PAIR_MAX_GAP + MGW_RAW_SAMPLE_FD_SLOTS)
/** Rows one gateway call can make with @p n modes (one channel's call, or one row per mode,
 *  or two per pair estimate of a raw-sample frame). */
#define MGW_GATEWAY_ROWS_PER_CALL(max_bridge, n) \
    (MGW_CHANNEL_ROWS_PER_CALL(max_bridge) + (uint32_t)(n) + 2u * MGW_GATEWAY_PAIR_SAMPLES)
/** Frames one gateway call can make: one channel's call, or three per mode, and a heartbeat;
 *  and the flutter monitor's (FlutterWarning and FlutterMargin per update). */
#define MGW_GATEWAY_FRAMES_PER_CALL(max_bridge, n) \
    (MGW_CHANNEL_FRAMES_PER_CALL(max_bridge) + 3u * (uint32_t)(n) + 1u + 2u * MGW_MONITOR_MAX_OUT + \
     4u * MGW_GATEWAY_PAIR_SAMPLES)

/** @name Return codes (beyond MGW_CHANNEL_OK, _ERR_NULL, _ERR_CONFIG, _ERR_BUFFER) */
/**@{*/
#define MGW_GATEWAY_NOT_ROUTED 2      /**< no channel's frame: an ID, length or mode not served */
#define MGW_GATEWAY_ERR_REQUEST -4    /**< mode fail_mode's f0 or cycles do not fit a TuneRequest */
#define MGW_GATEWAY_ERR_REJECTED -5   /**< the accelerator rejected mode fail_mode (fail_status) */
#define MGW_GATEWAY_ERR_SILENT -6     /**< no TuneAck for the modes in unacked, and no filtered
                                           sample, within configure_timeout */
#define MGW_GATEWAY_ERR_NO_STREAM -7  /**< every mode acknowledged, but no filtered sample within
                                           configure_timeout after the heartbeat */
#define MGW_GATEWAY_ERR_NO_SCAN -8    /**< (cfg.acquire) the scan was not complete within the
                                           scanner's bound (scanner->stats.bins of its n_bins) */
#define MGW_GATEWAY_ERR_NO_MODES -9   /**< (cfg.acquire) the scan holds no mode */
#define MGW_GATEWAY_ERR_FEW_MODES -10 /**< (cfg.acquire) fewer modes than the flutter pair or the
                                           pair_from_scan needs */
#define MGW_GATEWAY_ERR_MODE -11      /**< (cfg.acquire) the template cannot be configured at mode
                                           fail_mode's frequency (its channel's init code in
                                           fail_code) */
#define MGW_GATEWAY_ERR_PAIR -12      /**< (cfg.acquire, cfg.pair_from_scan) the pair estimator does
                                           not take the scan's two modes (pair_cfg's f_lo and f_hi;
                                           its init code in fail_code) */
/**@}*/

/** Settings of the node (ticks of the caller's clock). */
typedef struct {
    uint32_t n_modes;             /**< 1 .. MGW_NUM_MODES channels */
    uint8_t configure;            /**< nonzero: mgw_gateway_start runs the start-up handshake */
    uint32_t configure_retry;     /**< first wait before an unacknowledged request is resent */
    uint32_t configure_retry_max; /**< the wait doubles up to this */
    uint32_t configure_timeout;   /**< bound on each phase of the handshake */
    uint32_t heartbeat_repeat;    /**< Heartbeat_GATEWAY again while no filtered sample has come */
    uint8_t flutter;              /**< nonzero: the flutter monitor on the modes flutter_pair,
                                       fed their rows and the FlightCondition frames */
    uint8_t flutter_pair[2];      /**< two different modes below n_modes (+ 2 with pair; with
                                       acquire, two of the scan's modes) */
    uint8_t flutter_on_pair;      /**< nonzero (with flutter and pair): the monitor's modes are the
                                       pair's two, wherever they are (with acquire: known after the
                                       scan); flutter_pair is then set by the node */
    mgw_flutter_monitor_config flutter_cfg;
    uint8_t pair;                 /**< nonzero: the pair estimator on the RawSample(FD) frames the
                                       node overhears, its two modes n_modes and n_modes + 1 */
    mgw_pair_config pair_cfg;
    uint8_t acquire;              /**< nonzero: find the modes in a scan first (file doc);
                                       n_modes is then the most modes kept */
    uint8_t separate;             /**< with acquire: each mode's cycles by the separation rule */
    uint8_t pair_from_scan;       /**< with acquire and pair: the pair's f_lo and f_hi are the scan's
                                       two strongest modes (pair_cfg's, which must be a valid pair,
                                       stand in until then) */
} mgw_gateway_config;

/** Counters of the node itself (the channels count theirs). */
typedef struct {
    uint32_t rejected_frames;     /**< FD and TuneAck frames with a wrong CRC (no mode to give) */
    uint32_t heartbeats;          /**< Heartbeat_GATEWAY frames sent */
    uint32_t configure_requests;  /**< start-up TuneRequests sent (first sends and resends) */
    uint32_t configure_retries;   /**< of which resends */
    uint32_t configure_unanswered;/**< modes never acknowledged by an accelerator that streamed */
    uint8_t configured;           /**< every mode acknowledged and the stream started */
    uint32_t airspeeds;           /**< FlightCondition frames given to the flutter monitor */
    uint32_t flutter_updates;     /**< its updates (each sent as FlutterWarning and FlutterMargin) */
    uint32_t flutter_frames;      /**< those frames */
    uint32_t raw_samples;         /**< raw samples given to the pair estimator (gaps' NaN included) */
    uint32_t raw_gaps;            /**< runs of missing raw samples filled with NaN */
    uint32_t raw_restarts;        /**< longer gaps or jumps back: the pair estimator restarted */
    uint32_t raw_late;            /**< raw samples older than the newest one, dropped */
    uint32_t raw_early;           /**< (acquire) raw samples before the scan was in: not estimated */
    uint8_t acquired;             /**< (cfg.acquire) the modes were configured from the scan */
} mgw_gateway_stats;

/** What one call produced (points into the caller's buffers). */
typedef struct {
    mgw_channel_row *rows;
    mgw_channel_frame *frames;
    uint32_t rows_cap, frames_cap;
    uint32_t n_rows, n_frames;
    uint32_t n_marked;            /**< modes marked stale by this call */
    mgw_flutter_update flutter[MGW_MONITOR_MAX_OUT]; /**< the flutter monitor's updates */
    uint32_t n_flutter;
} mgw_gateway_out;

/** State of the node (caller-owned; fields read-only for the caller, except host_errors). */
typedef struct {
    mgw_gateway_config cfg;
    mgw_channel *channels;        /**< cfg.n_modes channels, mode m at [m] */
    mgw_gateway_out out;
    mgw_gateway_stats stats;
    mgw_e2e_checker crc_fd, crc_ack; /**< wrong-CRC counts of FD and TuneAck frames */
    mgw_e2e_checker crc_rescan;      /**< ... of RescanResult frames */
    mgw_e2e_checker chk_fc;       /**< FlightCondition (with cfg.flutter) */
    mgw_flutter_monitor flutter;  /**< (with cfg.flutter) */
    mgw_real fs;                  /**< the pair's sampling rate: times are indices / fs */
    int64_t fc_index;             /**< the last FlightCondition's unwrapped SampleIndex */
    int64_t last_time_index;      /**< the newest row's time index (the stream's end) */
    mgw_pair pair;                /**< (with cfg.pair) */
    mgw_e2e_checker chk_raw, chk_raw_fd; /**< RawSample, RawSampleFD (with cfg.pair) */
    int64_t raw_next;             /**< the unwrapped index of the next raw sample expected */
    int64_t raw_base;             /**< the stream index of the pair estimator's sample 0 */
    uint32_t host_errors;         /**< errors the host counted in frames it decoded itself (other
                                       IDs): added to the heartbeat's E2EErrors */
    uint32_t deadline, next_send, interval;
    uint32_t sends;               /**< times each unacknowledged start-up request was sent */
    uint32_t acked;               /**< bit m: mode m acknowledged its start-up request */
    uint32_t unacked;             /**< bit m: mode m unacknowledged (MGW_GATEWAY_ERR_SILENT) */
    mgw_scanner *scanner;         /**< (cfg.acquire) mgw_gateway_init_scan's */
    mgw_channel_config template_cfg; /**< (cfg.acquire) channel_cfgs[0] */
    mgw_channel_config pair_channel_cfg[2]; /**< (cfg.acquire with cfg.pair) channel_cfgs[1], [2] */
    uint32_t max_modes;           /**< (cfg.acquire) the most modes kept (cfg.n_modes at init) */
    uint16_t mode_peak[MGW_NUM_MODES]; /**< (cfg.acquire) mode m's peak in scanner->peaks */
    uint16_t pair_peak[2];        /**< (cfg.pair_from_scan) the pair's two peaks, lower first */
    uint8_t acquiring;            /**< the scan is in progress */
    int fail_code;                /**< the channel's init code of ERR_MODE, the pair's of ERR_PAIR */
    int fail_mode;                /**< the mode of ERR_REQUEST / ERR_REJECTED / ERR_MODE */
    uint8_t fail_status;          /**< its AckStatus (ERR_REJECTED) */
    uint8_t request_ids;          /**< the RequestId counter of all channels (1..255) */
    uint8_t starting;             /**< the start-up handshake is in progress */
    uint8_t heartbeat_sent;       /**< ... and in its second phase: waiting for the stream */
    uint8_t streaming;            /**< a filtered sample has come during it */
    uint8_t counter_hb;           /**< Heartbeat_GATEWAY alive counter */
    uint8_t counter_fw, counter_fm; /**< FlutterWarning, FlutterMargin alive counters */
    uint8_t have_fc, have_rows, have_raw;
} mgw_gateway;

/** @brief Default node settings for @p n_modes modes, in microsecond ticks: configure, first
 *         resend after 0.2 s doubling up to 2 s, 10 s bounds, heartbeat repeated every 0.2 s;
 *         no flutter monitor (its pair 0 and 1, its settings the monitor's defaults). */
void mgw_gateway_config_default(mgw_gateway_config *cfg, uint32_t n_modes);

/**
 * @brief Start the node and its channels.
 * @param gw state (caller-owned)
 * @param cfg node settings (copied)
 * @param channels cfg->n_modes channel states (+ 2 with cfg->pair; caller-owned, initialised here)
 * @param channel_cfgs their settings: channel_cfgs[m].mode must be m; request_ids is replaced
 *        by the node's shared counter; with cfg->acquire the template only (+ the pair's two)
 * @param rows, rows_cap, frames, frames_cap output buffers shared by all channels, at least
 *        MGW_GATEWAY_ROWS_PER_CALL / MGW_GATEWAY_FRAMES_PER_CALL(largest max_bridge, n_modes)
 * @return MGW_CHANNEL_OK, MGW_CHANNEL_ERR_CONFIG (n_modes, a channel's settings, a zero time
 *         setting, the flutter pair or its monitor's settings, a monitor of more than one
 *         sensor: the node feeds it its own rows), MGW_CHANNEL_ERR_BUFFER,
 *         MGW_CHANNEL_ERR_NULL
 */
int mgw_gateway_init(mgw_gateway *gw, const mgw_gateway_config *cfg, mgw_channel *channels,
                     const mgw_channel_config *channel_cfgs, mgw_channel_row *rows, uint32_t rows_cap,
                     mgw_channel_frame *frames, uint32_t frames_cap);

/**
 * @brief With cfg.acquire: the scanner whose scan gives the modes (initialised, not started;
 *        caller-owned, for the node's lifetime: its ScanBin stream's E2E counters are in
 *        mgw_gateway_e2e_totals).
 * @return MGW_CHANNEL_OK, MGW_CHANNEL_ERR_CONFIG (no cfg.acquire, the scan already begun, a
 *         scanner not initialised or already started), MGW_CHANNEL_ERR_NULL
 */
int mgw_gateway_init_scan(mgw_gateway *gw, mgw_scanner *scanner);

/** @brief Send every mode's start-up TuneRequest (nothing if cfg.configure is 0); with
 *         cfg.acquire, the scan's first ScanRequest instead (the requests follow the scan).
 *  @return MGW_CHANNEL_OK, MGW_GATEWAY_ERR_REQUEST, MGW_CHANNEL_ERR_CONFIG (cfg.acquire
 *          without a scanner) */
int mgw_gateway_start(mgw_gateway *gw, uint32_t now);

/**
 * @brief One received standard-ID data frame (classic or FD; the caller drops extended,
 *        remote and error frames, and decodes controller errors itself).
 * @return MGW_CHANNEL_OK (a channel or the scanner took it, as data or as a rejected frame),
 *         MGW_GATEWAY_NOT_ROUTED (no byte of the node or its channels changed), or a start-up
 *         failure (MGW_GATEWAY_ERR_REJECTED; after the scan's last bin _NO_MODES, _FEW_MODES,
 *         _MODE, _PAIR, _REQUEST)
 */
int mgw_gateway_receive(mgw_gateway *gw, uint32_t can_id, const uint8_t *data, size_t len, uint32_t now);

/** @brief The periodic check: stale marks (published), the E2E polls after a mark, the
 *         scan's repeats and bound, the start-up handshake's resends, heartbeats and bounds.
 *  @return MGW_CHANNEL_OK or a start-up failure (MGW_GATEWAY_ERR_SILENT, _ERR_NO_STREAM,
 *          _ERR_NO_SCAN) */
int mgw_gateway_tick(mgw_gateway *gw, uint32_t now);

/** @brief The controller is bus-off: every mode that has had samples and is not stale is
 *         marked stale at once, unpublished (nothing can be sent). */
int mgw_gateway_bus_off(mgw_gateway *gw, uint32_t now);

/** @brief The bus failed and was reopened: every mode's next estimate is flagged stale. */
int mgw_gateway_bus_failed(mgw_gateway *gw);

/** @brief End of stream: every channel's mgw_channel_finish, in mode order; then the
 *         flutter monitor's end (its last test points). */
int mgw_gateway_finish(mgw_gateway *gw);

/** @brief The E2E counters of every stream the node checks (channels and wrong-CRC counts). */
void mgw_gateway_e2e_totals(const mgw_gateway *gw, mgw_e2e_counters *total);

/** @brief E2E errors (repeated, wrong sequence, wrong CRC, no new data) of the node's streams
 *         plus host_errors: the heartbeat's E2EErrors before saturation. */
uint32_t mgw_gateway_error_count(const mgw_gateway *gw);

#endif /* MGW_GATEWAY_H */
