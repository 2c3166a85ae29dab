/**
 * @file mgw_frames.h
 * @brief The CAN frames of gateway/protocol/modal_gateway.dbc with their AUTOSAR E2E protection.
 *
 * Pack and unpack of every classic frame (TuneRequest, TuneAck, RawSample, FlightCondition,
 * FilteredSample_M00..15, ModalResultA/B, FlutterWarning, FlutterMargin, Heartbeat_DAQ/ACCEL/GATEWAY) and of the two CAN FD frames (RawSampleFD,
 * FilteredSampleFD), byte for byte as the Python side builds them (gateway.protocol.Encoder,
 * i.e. cantools encode plus the E2E CRC and counter), and a receive-side E2E checker with the
 * semantics of gateway.protocol.E2EChecker. docs/protocol.md describes the protocol; the DBC
 * is the single source of truth, and tests/test_c_frames.py checks this file against it.
 *
 * Three files do the work:
 *  - mgw_dbc.[ch]: the bit layout, generated from the DBC by `cantools generate_c_source`
 *    (scripts/generate_frames_c.py, `make frames-c`; never edited by hand, and
 *    tests/test_frames_generated.py fails when they are not the DBC's). The CAN IDs, lengths
 *    and cycle times below come from its header;
 *  - mgw_e2e.[ch]: the CRCs, where each profile keeps CRC and counter, and the checker
 *    (included here, so that this header declares everything);
 *  - mgw_frames.c: this API over the two: the value checks, the scaling and clamping policy
 *    of the Encoder, the E2E CRC and counter around the generated pack and unpack.
 *
 * Layout: every signal of the DBC is Intel (little-endian, '@1'); the generated code assembles
 * the bytes with shifts, so nothing depends on the host's byte order. Bits no signal covers
 * are sent as 0 and ignored on receive.
 *
 * Values. The structures hold physical values:
 *  - float32 signals (RawSample/FilteredSample Value, the FD samples) are `float`, moved
 *    bit for bit (memcpy of the IEEE 754 pattern);
 *  - scaled signals (FreqHz, Cycles, FreqSigma, Damping, DampingSigma) are `mgw_real`. They
 *    are encoded as cantools does, in double precision whatever mgw_real is:
 *    raw = round_half_even(value / scale) (all offsets are 0), after cantools' strict range
 *    check [min - |scale| * 1e-6, max + |scale| * 1e-6]. Decoding is raw * scale in double,
 *    then converted to mgw_real. In the float build a decoded FreqHz above 1024 Hz is only as
 *    precise as a float (ulp 1.2e-4 Hz, more than the 1e-4 Hz step);
 *  - integer signals use fixed-width types. Wrapping fields are reduced as the Encoder does
 *    (RawSample index mod 2^20, TuneId mod 8, Pending and EndOfStream as booleans, E2EErrors
 *    saturating at 65535); the narrower ones simply by their C type (uint8_t RequestId...).
 *
 * Pack functions return MGW_FRAME_OK, MGW_FRAME_CLAMPED (modal results only: a value outside
 * its field, +-inf included, was clamped, and the Status bit FREQ_CLAMPED / DAMPING_CLAMPED
 * set, as Encoder.modal_result does) or MGW_FRAME_BAD_VALUE for everything the Python Encoder
 * rejects with ValueError (NaN, +-inf where not clamped, a scaled value outside its range, a
 * mode or node without a message, AckStatus not 0..2, an alive counter outside 0..14, FD
 * sample count or IndexStep out of range); `out` is not written then. The CRC and counter
 * are always written by the pack function; the caller keeps one counter per stream
 * ((message, mode): 0..14 then 0 for classic frames, 0..255 for FD frames).
 *
 * Unpack functions return, in the order the Python Decoder checks: MGW_FRAME_WRONG_LENGTH
 * (dlc/len is not the DBC length), MGW_FRAME_WRONG_CRC, then MGW_FRAME_BAD_VALUE (the CRC is
 * right but a float is NaN/inf, the counter is 15, or an FD Count/IndexStep is outside its
 * DBC range; the structure and counter are filled all the same, like the Decoder's signals)
 * or MGW_FRAME_OK. On WRONG_LENGTH and WRONG_CRC nothing is written. `counter` may be NULL.
 * Deviation kept on purpose, as in the Decoder: an AckStatus of 3..15 unpacks as OK (the DBC
 * range is 0..15; only 0..2 have names).
 *
 * Sending (one alive counter per stream, advanced only when the pack succeeded):
 *
 *     static uint8_t ctr_a[MGW_NUM_MODES], ctr_b[MGW_NUM_MODES];
 *     uint8_t fa[8], fb[8];
 *     if (mgw_pack_modal_result(&r, ctr_a[m], ctr_b[m], fa, fb) >= 0) {
 *         ctr_a[m] = (uint8_t)((ctr_a[m] + 1u) % MGW_P11_COUNTER_MODULUS);
 *         ctr_b[m] = (uint8_t)((ctr_b[m] + 1u) % MGW_P11_COUNTER_MODULUS);
 *         can_send(MGW_ID_MODAL_RESULT_A, fa, 8u);
 *         can_send(MGW_ID_MODAL_RESULT_B, fb, 8u);
 *     }
 *
 * Receiving (one mgw_e2e_checker per stream, mgw_e2e_init_msg once at start-up):
 *
 *     uint8_t mode, counter, lost;
 *     mgw_filtered_sample fs;
 *     if (mgw_frame_classify(id, is_ext, &mode) == MGW_MSG_FILTERED_SAMPLE) {
 *         int st = mgw_unpack_filtered_sample(data, dlc, mode, &fs, &counter);
 *         if (st == MGW_FRAME_WRONG_CRC) {
 *             (void)mgw_e2e_record_wrong_crc(&chk[mode]);
 *         } else if (st != MGW_FRAME_WRONG_LENGTH) {
 *             int e2e = mgw_e2e_check_counter(&chk[mode], counter, now_ticks, &lost);
 *             if (st == MGW_FRAME_OK && (e2e == MGW_E2E_OK || e2e == MGW_E2E_OK_SOME_LOST)) {
 *                 use(&fs); // lost > 0: frames were lost before this one
 *             }
 *         }
 *     }
 *
 * Cost: the scaled signals need a few double operations per frame (software double on a
 * Cortex-M4F or Nios II: a few hundred cycles); float32 signals and the CRCs (4-bit tables)
 * are integer code. Build without -ffinite-math-only / -ffast-math: NaN and inf must be seen.
 * Build mgw_frames.c, mgw_e2e.c and mgw_dbc.c; on a target compile with -ffunction-sections
 * and link with --gc-sections, which drops the generated functions mgw_frames.c does not call.
 *
 * C99, no heap, no stdio, no global mutable state; <math.h> for floor, isfinite and isnan.
 */
#ifndef MGW_FRAMES_H
#define MGW_FRAMES_H

#include <stddef.h>
#include <stdint.h>

#include "mgw_config.h"
#include "mgw_dbc.h"
#include "mgw_e2e.h" /* MGW_FRAME_OK ... MGW_FRAME_ERR_NULL, the CRCs, mgw_e2e_checker */

/** @name Message kinds (mgw_frame_classify, mgw_frame_info_get) */
/**@{*/
#define MGW_MSG_NONE 0
#define MGW_MSG_TUNE_REQUEST 1
#define MGW_MSG_TUNE_ACK 2
#define MGW_MSG_RAW_SAMPLE 3
#define MGW_MSG_RAW_SAMPLE_FD 4
#define MGW_MSG_FILTERED_SAMPLE 5     /**< sub = mode (CAN ID 0x200 + mode) */
#define MGW_MSG_FILTERED_SAMPLE_FD 6
#define MGW_MSG_MODAL_RESULT_A 7
#define MGW_MSG_MODAL_RESULT_B 8
#define MGW_MSG_HEARTBEAT 9           /**< sub = node id (CAN ID 0x700 + node) */
#define MGW_MSG_FLIGHT_CONDITION 10
#define MGW_MSG_FLUTTER_WARNING 11
#define MGW_MSG_FLUTTER_MARGIN 12
#define MGW_MSG_SCAN_REQUEST 13
#define MGW_MSG_SCAN_BIN 14
#define MGW_MSG_RESCAN_REQUEST 15
#define MGW_MSG_RESCAN_RESULT 16
/**@}*/

/** @name CAN IDs (standard 11-bit; from the generated mgw_dbc.h), E2E Data IDs, lengths */
/**@{*/
#define MGW_ID_TUNE_REQUEST MGW_DBC_TUNE_REQUEST_FRAME_ID     /* 0x080 */
#define MGW_ID_TUNE_ACK MGW_DBC_TUNE_ACK_FRAME_ID             /* 0x081 */
#define MGW_ID_SCAN_REQUEST MGW_DBC_SCAN_REQUEST_FRAME_ID     /* 0x082 */
#define MGW_ID_SCAN_BIN MGW_DBC_SCAN_BIN_FRAME_ID             /* 0x083 */
#define MGW_ID_RESCAN_REQUEST MGW_DBC_RESCAN_REQUEST_FRAME_ID /* 0x084 */
#define MGW_ID_RESCAN_RESULT MGW_DBC_RESCAN_RESULT_FRAME_ID   /* 0x085 */
#define MGW_ID_RAW_SAMPLE MGW_DBC_RAW_SAMPLE_FRAME_ID         /* 0x100 */
#define MGW_ID_RAW_SAMPLE_FD MGW_DBC_RAW_SAMPLE_FD_FRAME_ID   /* 0x101 */
/** 0x200 + mode: FilteredSample_M<mode> (scripts/generate_frames_c.py checks the DBC). */
#define MGW_ID_FILTERED_SAMPLE(mode) (MGW_DBC_FILTERED_SAMPLE_M00_FRAME_ID + (unsigned)(mode))
#define MGW_ID_FILTERED_SAMPLE_FD MGW_DBC_FILTERED_SAMPLE_FD_FRAME_ID /* 0x210 */
#define MGW_ID_MODAL_RESULT_A MGW_DBC_MODAL_RESULT_A_FRAME_ID /* 0x300 */
#define MGW_ID_MODAL_RESULT_B MGW_DBC_MODAL_RESULT_B_FRAME_ID /* 0x301 */
#define MGW_ID_FLIGHT_CONDITION MGW_DBC_FLIGHT_CONDITION_FRAME_ID /* 0x180 */
#define MGW_ID_FLUTTER_WARNING MGW_DBC_FLUTTER_WARNING_FRAME_ID   /* 0x302 */
#define MGW_ID_FLUTTER_MARGIN MGW_DBC_FLUTTER_MARGIN_FRAME_ID     /* 0x303 */
/** 0x700 + node: Heartbeat_DAQ (node 1), _ACCEL (2), _GATEWAY (3). */
#define MGW_ID_HEARTBEAT(node) \
    (MGW_DBC_HEARTBEAT_DAQ_FRAME_ID - MGW_NODE_DAQ + (unsigned)(node))
/** E2EDataID of every message: 0x5000 + its CAN ID (never sent, enters the CRC only). */
#define MGW_DATA_ID(can_id) ((uint16_t)(0x5000u + (unsigned)(can_id)))
#define MGW_CLASSIC_LEN 8u
#define MGW_FD_LEN 64u
#define MGW_NUM_MODES 16u                /**< modes 0..15 */
#define MGW_NODE_DAQ 1u
#define MGW_NODE_ACCEL 2u
#define MGW_NODE_GATEWAY 3u
#define MGW_RAW_SAMPLE_FD_SLOTS 14u      /**< Sample00..13 */
#define MGW_FILTERED_SAMPLE_FD_SLOTS 13u /**< Sample00..12 */
/**@}*/

/** @name Scales and ranges of the scaled signals (DBC; all offsets are 0, all minima 0) */
/**@{*/
#define MGW_FREQ_HZ_SCALE 0.0001       /**< TuneRequest.FreqHz, ModalResultA.FreqHz */
#define MGW_FREQ_HZ_MAX 1677.7215
#define MGW_CYCLES_SCALE 0.001         /**< TuneRequest.Cycles */
#define MGW_CYCLES_MAX 65.535
#define MGW_FREQ_SIGMA_SCALE 1e-05     /**< ModalResultA.FreqSigma */
#define MGW_FREQ_SIGMA_MAX 0.65535
#define MGW_DAMPING_SCALE 2e-05        /**< ModalResultB.Damping */
#define MGW_DAMPING_MAX 1.3107
#define MGW_DAMPING_SIGMA_SCALE 1e-05  /**< ModalResultB.DampingSigma */
#define MGW_DAMPING_SIGMA_MAX 0.65535
#define MGW_AIRSPEED_SCALE 0.01        /**< FlightCondition.Airspeed, m/s */
#define MGW_AIRSPEED_MAX 655.35
#define MGW_SCAN_SCALE 0.01            /**< ScanRequest.LoHz, HiHz (Hz) and Seconds (s) */
#define MGW_SCAN_MAX 655.35
#define MGW_ENVELOPE_SCALE 0.001       /**< ScanBin.Envelope */
#define MGW_ENVELOPE_MAX 1.023
#define MGW_SCAN_BINS 512u             /**< ScanBin.Bin: 0 .. 511 */
#define MGW_FLUTTER_SPEED_SCALE 0.01   /**< FlutterWarning.FlutterSpeed, Lo, Hi, m/s */
#define MGW_FLUTTER_SPEED_MAX 655.34   /**< raw 65535 is NotAvailable */
#define MGW_SIGMA_RATIO_SCALE 0.001    /**< FlutterMargin.MarginSigmaRatio */
#define MGW_SIGMA_RATIO_MAX 65.534     /**< raw 65535 is NotAvailable */
#define MGW_NOT_AVAILABLE_RAW 0xFFFFu  /**< the NotAvailable raw value of those 16-bit fields */
/**@}*/

/** @name TuneAck.AckStatus (DBC value table) */
/**@{*/
#define MGW_ACK_APPLIED 0u
#define MGW_ACK_REJECTED_OUT_OF_RANGE 1u
#define MGW_ACK_REJECTED_BUSY 2u
/**@}*/

/** @name ModalResultB.Status bits */
/**@{*/
#define MGW_RESULT_VALID 0x01u           /**< the estimator has converged for this mode */
#define MGW_RESULT_RETUNING 0x02u        /**< a filter transition is in progress */
#define MGW_RESULT_FREQ_CLAMPED 0x04u    /**< FreqHz or FreqSigma was clamped to its field */
#define MGW_RESULT_DAMPING_CLAMPED 0x08u /**< Damping or DampingSigma was clamped to its field */
/**@}*/

/** TuneRequest (0x080, GATEWAY -> ACCEL): retune one mode's filter. */
typedef struct {
    mgw_real freq_hz;   /**< new centre frequency, 0 .. 1677.7215 Hz, 1e-4 Hz steps */
    mgw_real cycles;    /**< new wavelet bandwidth, 0 .. 65.535 cycles, 1e-3 steps */
    uint8_t mode;       /**< 0..15 */
    uint8_t request_id; /**< echoed in TuneAck; its low 3 bits become the new TuneId */
} mgw_tune_request;

/** TuneAck (0x081, ACCEL -> GATEWAY): answer to a TuneRequest. */
typedef struct {
    uint32_t effective_index; /**< first input sample (mod 2^32) processed by the new filter */
    uint8_t mode;             /**< 0..15 */
    uint8_t request_id;       /**< RequestId being answered */
    uint8_t ack_status;       /**< MGW_ACK_*; pack accepts 0..2, unpack gives 0..15 */
} mgw_tune_ack;

/** @name RescanResult.Outcome */
/**@{*/
#define MGW_RESCAN_MOVED 0u   /**< the filter is retuned to freq_hz */
#define MGW_RESCAN_KEPT 1u    /**< the filter at its centre sees more power: nothing changed */
#define MGW_RESCAN_REFUSED 2u /**< the accelerator cannot scan now: nothing changed */
#define MGW_RESCAN_HISTORY_MAX 256u /**< RescanResult.History's DBC maximum */
/**@}*/

/** RescanRequest (0x084, GATEWAY -> ACCEL): re-acquire a mode that left its filter's band by a
 *  scan of the accelerator's raw history (docs/protocol.md, "Re-acquisition scan"). */
typedef struct {
    mgw_real freq_hz;   /**< the short guide's frequency, 0 .. 1677.7215 Hz, 1e-4 Hz steps */
    uint16_t instants;  /**< decimated instants of output power per filter, 3 .. 65535 */
    uint8_t mode;       /**< 0..15 */
    uint8_t request_id; /**< echoed in RescanResult and TuneAck; low 3 bits: the new TuneId */
} mgw_rescan_request;

/** RescanResult (0x085, ACCEL -> GATEWAY): answer to a RescanRequest. */
typedef struct {
    mgw_real freq_hz;   /**< the new centre (MOVED), 0 .. 1677.7215 Hz, 1e-4 Hz steps */
    uint16_t history;   /**< outputs of the new filter before its first active one that follow */
    uint8_t mode;       /**< 0..15 */
    uint8_t request_id; /**< RequestId being answered */
    uint8_t outcome;    /**< MGW_RESCAN_*; pack accepts 0..2, unpack gives 0..15 */
} mgw_rescan_result;

/** ScanRequest (0x082, GATEWAY -> ACCEL): scan the first `seconds` of raw samples with the
 *  accelerator's filter bank, bin k at lo_hz * 2^(k/48) up to hi_hz (gateway/scan.py). */
typedef struct {
    mgw_real lo_hz;   /**< 0 .. 655.35 Hz, 0.01 Hz steps */
    mgw_real hi_hz;   /**< 0 .. 655.35 Hz, 0.01 Hz steps */
    mgw_real seconds; /**< 0 .. 655.35 s, 0.01 s steps */
    uint8_t scan_id;  /**< sent mod 16 */
} mgw_scan_request;

/** ScanBin (0x083, ACCEL -> GATEWAY): one filter of the scan bank. */
typedef struct {
    float power;       /**< mean square of the band's component, IEEE 754 float32, finite */
    mgw_real envelope; /**< envelope statistic, 0 .. 1.023, 0.001 steps */
    uint16_t bin;      /**< 0 .. 511 */
    uint8_t last;      /**< nonzero on the scan's highest bin (sent as 1) */
} mgw_scan_bin;

/** RawSample (0x100, DAQ -> ACCEL): one raw sample. */
typedef struct {
    uint32_t sample_index; /**< sent mod 2^20 */
    float value;           /**< IEEE 754 float32, finite */
} mgw_raw_sample;

/** FilteredSample_M<mode> (0x200 + mode, ACCEL -> GATEWAY): one decimated filter output. */
typedef struct {
    float value;           /**< IEEE 754 float32, finite */
    uint16_t sample_index; /**< input sample index mod 2^16 */
    uint8_t mode;          /**< 0..15: selects the CAN ID and Data ID; not in the payload */
    uint8_t tune_id;       /**< filter generation, sent mod 8 */
    uint8_t pending;       /**< nonzero: output of the pending filter during a transition */
} mgw_filtered_sample;

/** ModalResultA (0x300, GATEWAY -> any): frequency part of one estimate. */
typedef struct {
    mgw_real freq_hz;    /**< natural frequency, clamped to 0 .. 1677.7215 Hz */
    mgw_real freq_sigma; /**< its standard deviation, clamped to 0 .. 0.65535 Hz */
    uint8_t mode;        /**< 0..15 */
    uint8_t index_tag;   /**< low 8 bits of the sample index, or a sequence number; as in B */
} mgw_modal_result_a;

/** ModalResultB (0x301, GATEWAY -> any): damping part of one estimate. */
typedef struct {
    mgw_real damping;       /**< damping ratio, clamped to 0 .. 1.3107 */
    mgw_real damping_sigma; /**< its standard deviation, clamped to 0 .. 0.65535 */
    uint8_t mode;           /**< 0..15 */
    uint8_t index_tag;      /**< same value as in A */
    uint8_t status;         /**< MGW_RESULT_* bits */
} mgw_modal_result_b;

/** One estimate as Encoder.modal_result takes it: packs into ModalResultA and B. */
typedef struct {
    mgw_real freq_hz;
    mgw_real freq_sigma;
    mgw_real damping;
    mgw_real damping_sigma;
    uint8_t mode;
    uint8_t index_tag;
    uint8_t status; /**< MGW_RESULT_* bits; the pack adds the CLAMPED bits */
} mgw_modal_result;

/** FlightCondition (0x180, DAQ -> GATEWAY): the airspeed at one raw sample, every 100 ms. */
typedef struct {
    mgw_real airspeed;     /**< true airspeed, 0 .. 655.35 m/s, 0.01 m/s steps */
    uint32_t sample_index; /**< raw sample index (mod 2^32) of the measurement */
} mgw_flight_condition;

/** One flutter monitor update as it is sent: FlutterWarning and FlutterMargin of one Method.
 *  Pack policy: a speed that is NaN or +inf is sent as NotAvailable (a hi of +inf: no upper
 *  bound), one above 655.34 m/s as 655.34, a negative one is BAD_VALUE; a NaN margin is sent
 *  as MarginValid 0 with Margin 0, a margin that is +-inf or overflows float32 is BAD_VALUE;
 *  MarginSigmaRatio is margin_sigma / |margin|, clamped to 65.534, NotAvailable when the
 *  margin or its sigma is NaN or the margin is 0; a negative sigma is BAD_VALUE. */
typedef struct {
    mgw_real margin;        /**< zw: F, (rad/s)^4; damping: a damping ratio; NaN: none */
    mgw_real margin_sigma;  /**< its standard deviation; NaN: not available */
    mgw_real speed;         /**< predicted flutter speed, m/s; NaN: no prediction */
    mgw_real speed_lo;      /**< lower end of the 95 % interval */
    mgw_real speed_hi;      /**< upper end; +inf: no upper bound */
    uint8_t method;         /**< 0 zw, 1 damping */
    uint8_t level;          /**< 0 none, 1 advisory, 2 warning */
} mgw_flutter_report;

/** FlutterWarning (0x302, GATEWAY -> any) as unpacked: NotAvailable speeds are NaN, and a
 *  FlutterSpeedHi of NotAvailable is +inf (no upper bound; the prediction exists only where
 *  speed is not NaN). */
typedef struct {
    mgw_real speed, speed_lo, speed_hi;
    uint8_t method, level;
} mgw_flutter_warning;

/** FlutterMargin (0x303, GATEWAY -> any) as unpacked: the signals, with a NotAvailable
 *  MarginSigmaRatio as NaN (Margin as sent: 0 where MarginValid is 0). */
typedef struct {
    mgw_real margin;
    mgw_real sigma_ratio;
    uint8_t method, margin_valid;
} mgw_flutter_margin_msg;

/** Heartbeat_DAQ / _ACCEL / _GATEWAY (0x700 + node): every 100 ms. */
typedef struct {
    uint32_t frames_sent;   /**< frames sent by the node, mod 2^32 */
    uint32_t e2e_errors;    /**< E2E errors seen as receiver; sent saturated at 65535 */
    uint8_t node;           /**< MGW_NODE_*: selects the CAN ID and Data ID */
    uint8_t end_of_stream;  /**< nonzero: the node has sent its last data frame */
} mgw_heartbeat;

/** RawSampleFD (0x101, CAN FD 64 bytes, Profile 5): 1..14 consecutive raw samples. */
typedef struct {
    uint32_t first_index;                    /**< index of samples[0], mod 2^32 */
    float samples[MGW_RAW_SAMPLE_FD_SLOTS];  /**< [0, count) finite; the rest is sent as 0 */
    uint8_t count;                           /**< 1..14 */
} mgw_raw_sample_fd;

/** FilteredSampleFD (0x210, CAN FD 64 bytes, Profile 5): 1..13 outputs of one filter. */
typedef struct {
    uint32_t first_index;                        /**< input index of samples[0], mod 2^32 */
    float samples[MGW_FILTERED_SAMPLE_FD_SLOTS]; /**< [0, count) finite; the rest sent as 0 */
    uint8_t mode;                                /**< 0..15 (in the payload) */
    uint8_t count;                               /**< 1..13 */
    uint8_t tune_id;                             /**< sent mod 8 */
    uint8_t pending;                             /**< nonzero: pending filter */
    uint8_t index_step;                          /**< 1..255: input samples between outputs */
} mgw_filtered_sample_fd;

/** What the DBC says about one message. */
typedef struct {
    uint16_t can_id;
    uint16_t data_id;
    uint16_t cycle_ms;         /**< GenMsgCycleTime; 0 = event-driven */
    uint8_t length;            /**< 8 or 64 bytes */
    uint8_t profile;           /**< MGW_E2E_P11 or MGW_E2E_P05 */
    uint8_t max_delta_counter; /**< E2EMaxDeltaCounter */
    uint8_t is_fd;
} mgw_frame_info;

/**
 * @brief Which message a received standard CAN ID carries.
 * @param can_id the arbitration ID
 * @param is_extended nonzero for a 29-bit ID (none is in the DBC)
 * @param sub the mode of FilteredSample, the node of Heartbeat, else 0 (out, may be NULL)
 * @return MGW_MSG_*, MGW_MSG_NONE for an unknown ID
 */
int mgw_frame_classify(uint32_t can_id, int is_extended, uint8_t *sub);

/** @brief IDs, length and E2E parameters of message `msg`; `sub` is the mode of
 *  FilteredSample or the node of Heartbeat, and is ignored for the other messages.
 *  @return MGW_FRAME_OK, MGW_FRAME_BAD_VALUE (no such message), MGW_FRAME_ERR_NULL */
int mgw_frame_info_get(int msg, uint8_t sub, mgw_frame_info *info);

/** @name Pack and unpack. out/in: 8 bytes (classic) or 64 bytes (FD). */
/**@{*/
int mgw_pack_tune_request(const mgw_tune_request *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_tune_request(const uint8_t in[8], uint8_t dlc, mgw_tune_request *msg,
                            uint8_t *counter);

int mgw_pack_tune_ack(const mgw_tune_ack *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_tune_ack(const uint8_t in[8], uint8_t dlc, mgw_tune_ack *msg, uint8_t *counter);

int mgw_pack_rescan_request(const mgw_rescan_request *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_rescan_request(const uint8_t in[8], uint8_t dlc, mgw_rescan_request *msg,
                              uint8_t *counter);

int mgw_pack_rescan_result(const mgw_rescan_result *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_rescan_result(const uint8_t in[8], uint8_t dlc, mgw_rescan_result *msg,
                             uint8_t *counter);

int mgw_pack_raw_sample(const mgw_raw_sample *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_raw_sample(const uint8_t in[8], uint8_t dlc, mgw_raw_sample *msg,
                          uint8_t *counter);

/** The CAN ID is MGW_ID_FILTERED_SAMPLE(msg->mode). */
int mgw_pack_filtered_sample(const mgw_filtered_sample *msg, uint8_t counter, uint8_t out[8]);
/** `mode` comes from the CAN ID (mgw_frame_classify); it selects the Data ID of the CRC and
 *  is copied into msg->mode. A mode above 15 gives MGW_FRAME_BAD_VALUE. */
int mgw_unpack_filtered_sample(const uint8_t in[8], uint8_t dlc, uint8_t mode,
                               mgw_filtered_sample *msg, uint8_t *counter);

/** Clamps as Encoder.modal_result; MGW_FRAME_CLAMPED when it did (then set
 *  MGW_RESULT_FREQ_CLAMPED in the matching ModalResultB, or use mgw_pack_modal_result). */
int mgw_pack_modal_result_a(const mgw_modal_result_a *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_modal_result_a(const uint8_t in[8], uint8_t dlc, mgw_modal_result_a *msg,
                              uint8_t *counter);

/** Clamps as Encoder.modal_result and then sets MGW_RESULT_DAMPING_CLAMPED in the Status. */
int mgw_pack_modal_result_b(const mgw_modal_result_b *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_modal_result_b(const uint8_t in[8], uint8_t dlc, mgw_modal_result_b *msg,
                              uint8_t *counter);

/** Both frames of one estimate, exactly as Encoder.modal_result builds them (same IndexTag,
 *  CLAMPED bits in B's Status); all-or-nothing: on BAD_VALUE neither frame is written. */
int mgw_pack_modal_result(const mgw_modal_result *msg, uint8_t counter_a, uint8_t counter_b,
                          uint8_t out_a[8], uint8_t out_b[8]);

/** The CAN ID is MGW_ID_HEARTBEAT(msg->node); nodes 1..3. */
int mgw_pack_heartbeat(const mgw_heartbeat *msg, uint8_t counter, uint8_t out[8]);
/** `node` comes from the CAN ID; it selects the Data ID and is copied into msg->node. */
int mgw_unpack_heartbeat(const uint8_t in[8], uint8_t dlc, uint8_t node, mgw_heartbeat *msg,
                         uint8_t *counter);

int mgw_pack_scan_request(const mgw_scan_request *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_scan_request(const uint8_t in[8], uint8_t dlc, mgw_scan_request *msg, uint8_t *counter);
int mgw_pack_scan_bin(const mgw_scan_bin *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_scan_bin(const uint8_t in[8], uint8_t dlc, mgw_scan_bin *msg, uint8_t *counter);

int mgw_pack_flight_condition(const mgw_flight_condition *msg, uint8_t counter, uint8_t out[8]);
int mgw_unpack_flight_condition(const uint8_t in[8], uint8_t dlc, mgw_flight_condition *msg,
                                uint8_t *counter);

/** Both frames of one update (FlutterWarning into out_w, FlutterMargin into out_m), as
 *  Encoder.flutter_report builds them; all-or-nothing: on BAD_VALUE neither is written. */
int mgw_pack_flutter_report(const mgw_flutter_report *msg, uint8_t counter_w, uint8_t counter_m,
                            uint8_t out_w[8], uint8_t out_m[8]);
int mgw_unpack_flutter_warning(const uint8_t in[8], uint8_t dlc, mgw_flutter_warning *msg,
                               uint8_t *counter);
/** Method above 1 or Level above 2 (outside their DBC ranges), a Margin that is NaN or inf,
 *  with a right CRC: MGW_FRAME_BAD_VALUE (msg filled all the same, as the Decoder's signals). */
int mgw_unpack_flutter_margin(const uint8_t in[8], uint8_t dlc, mgw_flutter_margin_msg *msg,
                              uint8_t *counter);

/** FD: counter 0..255; len is the number of data bytes (64), not the DLC code (15). */
int mgw_pack_raw_sample_fd(const mgw_raw_sample_fd *msg, uint8_t counter, uint8_t out[64]);
int mgw_unpack_raw_sample_fd(const uint8_t in[64], uint8_t len, mgw_raw_sample_fd *msg,
                             uint8_t *counter);

int mgw_pack_filtered_sample_fd(const mgw_filtered_sample_fd *msg, uint8_t counter,
                                uint8_t out[64]);
int mgw_unpack_filtered_sample_fd(const uint8_t in[64], uint8_t len, mgw_filtered_sample_fd *msg,
                                  uint8_t *counter);
/**@}*/

/** @name E2E: the checker of one message (the rest of the E2E API is in mgw_e2e.h) */
/**@{*/
/** @brief mgw_e2e_init with the Data ID, profile and max delta of message `msg` (sub: mode of
 *  FilteredSample, node of Heartbeat). */
int mgw_e2e_init_msg(mgw_e2e_checker *chk, int msg, uint8_t sub, uint32_t timeout);
/**@}*/

#endif /* MGW_FRAMES_H */
