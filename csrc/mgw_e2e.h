/**
 * @file mgw_e2e.h
 * @brief AUTOSAR E2E protection of the modal-gateway CAN frames: the two CRCs, where each
 *        profile keeps its CRC and alive counter, and the receive checker.
 *
 * The half of the frame code that is written by hand (the bit layout of the frames is
 * generated from the DBC into mgw_dbc.[ch], and mgw_frames.[ch] joins the two). Semantics as
 * gateway.protocol.e2e (E2EProfile, E2EChecker); docs/protocol.md describes the protocol.
 *
 *  - Profile 11 variant 11A (= Profile 1 mode BOTH), classic 8-byte frames: CRC-8 poly 0x1D in
 *    byte 0, alive counter 0..14 in the low nibble of byte 1;
 *  - Profile 5, 64-byte CAN FD frames: CRC-16/CCITT-FALSE little-endian in bytes 0..1, alive
 *    counter 0..255 in byte 2.
 *
 * mgw_frames.h includes this header, so including mgw_frames.h is enough for callers of both.
 * C99, no heap, no stdio, no global mutable state.
 */
#ifndef MGW_E2E_H
#define MGW_E2E_H

#include <stddef.h>
#include <stdint.h>

/** @name Status of pack and unpack (mgw_frames.h), and of mgw_e2e_init */
/**@{*/
#define MGW_FRAME_OK 0
#define MGW_FRAME_CLAMPED 1        /**< pack of a modal result: written, with a value clamped */
#define MGW_FRAME_WRONG_LENGTH -1  /**< unpack: not the DBC length */
#define MGW_FRAME_WRONG_CRC -2     /**< unpack: CRC mismatch (corruption, other Data ID) */
#define MGW_FRAME_BAD_VALUE -3     /**< pack: value rejected; unpack: decoded, but unusable */
#define MGW_FRAME_ERR_NULL -4      /**< null pointer */
/**@}*/

/** @name E2E: CRCs */
/**@{*/
#define MGW_E2E_P11 11u /**< Profile 11 variant 11A (= Profile 1 mode BOTH): CRC-8, counter 0..14 */
#define MGW_E2E_P05 5u  /**< Profile 5: CRC-16, counter 0..255 */
#define MGW_P11_COUNTER_MODULUS 15u
#define MGW_P05_COUNTER_MODULUS 256u

/** Standard CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, final XOR 0xFF): "123456789" -> 0x4B. */
uint8_t mgw_crc8_sae_j1850(const uint8_t *data, size_t len);
/** Profile 11A CRC of a frame: CRC-8 poly 0x1D, start 0x00, no final XOR, over the Data ID
 *  low byte, high byte, then data[1 .. len-1] (byte 0 is the CRC itself). */
uint8_t mgw_e2e_p11_crc(const uint8_t *data, size_t len, uint16_t data_id);
/** Profile 5 CRC of a frame: CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over
 *  data[2 .. len-1], then the Data ID low and high byte. It is sent little-endian in bytes 0..1. */
uint16_t mgw_e2e_p05_crc(const uint8_t *data, size_t len, uint16_t data_id);
/**@}*/

/** @name E2E: protect a packed frame, verify a received one (E2EProfile.protect, .crc_ok) */
/**@{*/
/** Write the Profile 11 CRC of data[1 .. len-1] into data[0] (counter already in place). */
void mgw_e2e_p11_protect(uint8_t *data, size_t len, uint16_t data_id);
/** Write the Profile 5 CRC of data[2 .. len-1] into data[0..1] (len >= 4). */
void mgw_e2e_p05_protect(uint8_t *data, size_t len, uint16_t data_id);
/** Nonzero when the frame reaches past the counter byte and its CRC matches. */
int mgw_e2e_p11_crc_ok(const uint8_t *data, size_t len, uint16_t data_id);
/** Nonzero when the frame has at least 4 bytes (cantools' Profile 5 CRC) and its CRC matches. */
int mgw_e2e_p05_crc_ok(const uint8_t *data, size_t len, uint16_t data_id);
/**@}*/

/** @name E2E: receive check, as gateway.protocol.E2EChecker */
/**@{*/
#define MGW_E2E_NONE -1 /**< mgw_e2e_poll: deadline not passed, or no supervision */
#define MGW_E2E_OK 0             /**< counter = last + 1, or the first good frame */
#define MGW_E2E_REPEATED 1       /**< counter = last */
#define MGW_E2E_OK_SOME_LOST 2   /**< counter = last + 2 .. last + max_delta_counter */
#define MGW_E2E_WRONG_SEQUENCE 3 /**< larger jump, or counter 15 under Profile 11 */
#define MGW_E2E_WRONG_CRC 4      /**< CRC mismatch */
#define MGW_E2E_NO_NEW_DATA 5    /**< mgw_e2e_poll: no new frame for `timeout` ticks */

/** How often each result occurred, plus the frames lost (E2ECounters). */
typedef struct {
    uint32_t ok;
    uint32_t repeated;
    uint32_t ok_some_lost;
    uint32_t wrong_sequence;
    uint32_t wrong_crc;
    uint32_t no_new_data;
    uint32_t lost;
} mgw_e2e_counters;

/** One checker per received stream: (message, mode) or (message, none). Initialise with
 *  mgw_e2e_init or mgw_e2e_init_msg (mgw_frames.h); the fields are read-only for the caller. */
typedef struct {
    mgw_e2e_counters counters;
    uint32_t timeout;      /**< ticks; 0 = no timeout supervision */
    uint32_t deadline;     /**< tick of the next NO_NEW_DATA, valid when `armed` */
    uint16_t data_id;
    uint8_t profile;       /**< MGW_E2E_P11 or MGW_E2E_P05 */
    uint8_t max_delta;     /**< largest counter jump still OK_SOME_LOST */
    uint8_t last_counter;  /**< last valid counter, when `synced` */
    uint8_t synced;        /**< a frame with a good CRC and a valid counter has been seen */
    uint8_t armed;         /**< timeout supervision running (since the first new frame) */
} mgw_e2e_checker;

/**
 * @brief Start a checker (counters zero, not synchronised).
 * @param timeout ticks of the caller's clock without a new frame before NO_NEW_DATA; 0 for
 *        none (event messages). The Decoder uses 5 x GenMsgCycleTime.
 * @return MGW_FRAME_OK, MGW_FRAME_BAD_VALUE (unknown profile, max_delta_counter not in
 *         1 .. modulus-1), MGW_FRAME_ERR_NULL
 */
int mgw_e2e_init(mgw_e2e_checker *chk, uint16_t data_id, uint8_t profile,
                 uint8_t max_delta_counter, uint32_t timeout);

/**
 * @brief Check one received frame (E2EChecker.check): CRC, then the counter.
 * @param data the frame's data bytes, len of them (the CRC covers all of them)
 * @param now the caller's clock in ticks (wraps mod 2^32; intervals must stay below 2^31)
 * @param lost frames found missing before this one (out, may be NULL)
 * @return MGW_E2E_OK, _REPEATED, _OK_SOME_LOST, _WRONG_SEQUENCE, _WRONG_CRC;
 *         MGW_FRAME_ERR_NULL for a null checker or data
 */
int mgw_e2e_check(mgw_e2e_checker *chk, const uint8_t *data, size_t len, uint32_t now,
                  uint8_t *lost);
/** @brief The counter part of mgw_e2e_check, for a frame whose CRC mgw_unpack_* has verified
 *  (it returned MGW_FRAME_OK or MGW_FRAME_BAD_VALUE); `counter` as unpacked. */
int mgw_e2e_check_counter(mgw_e2e_checker *chk, uint8_t counter, uint32_t now, uint8_t *lost);
/** @brief Count a frame whose unpack gave MGW_FRAME_WRONG_CRC; returns MGW_E2E_WRONG_CRC. */
int mgw_e2e_record_wrong_crc(mgw_e2e_checker *chk);
/** @brief MGW_E2E_NO_NEW_DATA if the deadline has passed at `now` (and re-arm it for another
 *  `timeout`), else MGW_E2E_NONE. REPEATED frames do not move the deadline. */
int mgw_e2e_poll(mgw_e2e_checker *chk, uint32_t now);

/**
 * @brief Whether a frame with this check result carries data to use: OK, OK_SOME_LOST, or
 *        WRONG_SEQUENCE (an intact frame after a longer run of lost ones, or the first of a
 *        restarted sender: its counter cannot say how many were lost, the frame's own index
 *        does). REPEATED, WRONG_CRC and NO_NEW_DATA do not.
 * @param e2e a result of mgw_e2e_check or mgw_e2e_check_counter
 */
static inline int mgw_e2e_new_data(int e2e)
{
    return e2e == MGW_E2E_OK || e2e == MGW_E2E_OK_SOME_LOST || e2e == MGW_E2E_WRONG_SEQUENCE;
}
/** @brief E2E errors: repeated + wrong sequence + wrong CRC + no new data (saturating). */
uint32_t mgw_e2e_errors(const mgw_e2e_counters *counters);
/** @brief Add @p c's counts to @p total (each wraps modulo 2^32). */
void mgw_e2e_counters_add(mgw_e2e_counters *total, const mgw_e2e_counters *c);
/**@}*/

#endif /* MGW_E2E_H */
