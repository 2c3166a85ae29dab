/**
 * @file mgw_e2e.c
 * @brief AUTOSAR E2E Profile 11 / Profile 5 CRCs and the receive checker (see mgw_e2e.h).
 *
 * Written by hand; tests/test_c_frames.py checks it against gateway.protocol.e2e (CRC check
 * values, random frames, counter sequences, timeouts).
 */
#include "mgw_e2e.h"

#include <string.h>

#define P05_CRC_MIN_LEN 4u /* cantools' compute_profile5_crc needs 4 bytes */

/* --- CRCs ----------------------------------------------------------------------------------- */

/* CRC-8 poly 0x1D, MSB first, four bits at a time: entry n is n << 4 shifted through 4 steps. */
static const uint8_t crc8_nibble[16] = {0x00u, 0x1Du, 0x3Au, 0x27u, 0x74u, 0x69u, 0x4Eu, 0x53u,
                                        0xE8u, 0xF5u, 0xD2u, 0xCFu, 0x9Cu, 0x81u, 0xA6u, 0xBBu};

/* CRC-16/CCITT poly 0x1021, MSB first, four bits at a time. */
static const uint16_t crc16_nibble[16] = {0x0000u, 0x1021u, 0x2042u, 0x3063u, 0x4084u, 0x50A5u,
                                          0x60C6u, 0x70E7u, 0x8108u, 0x9129u, 0xA14Au, 0xB16Bu,
                                          0xC18Cu, 0xD1ADu, 0xE1CEu, 0xF1EFu};

static uint8_t crc8_update(uint8_t crc, uint8_t byte)
{
    unsigned reg = (unsigned)crc ^ byte;
    reg = ((reg << 4) & 0xFFu) ^ crc8_nibble[reg >> 4];
    reg = ((reg << 4) & 0xFFu) ^ crc8_nibble[reg >> 4];
    return (uint8_t)reg;
}

static uint16_t crc16_update(uint16_t crc, uint8_t byte)
{
    unsigned reg = crc;
    reg = ((reg << 4) & 0xFFFFu) ^ crc16_nibble[(reg >> 12) ^ ((unsigned)byte >> 4)];
    reg = ((reg << 4) & 0xFFFFu) ^ crc16_nibble[(reg >> 12) ^ ((unsigned)byte & 0x0Fu)];
    return (uint16_t)reg;
}

uint8_t mgw_crc8_sae_j1850(const uint8_t *data, size_t len)
{
    uint8_t crc = 0xFFu;
    size_t i;
    for (i = 0u; i < len; i++) {
        crc = crc8_update(crc, data[i]);
    }
    return (uint8_t)(crc ^ 0xFFu);
}

uint8_t mgw_e2e_p11_crc(const uint8_t *data, size_t len, uint16_t data_id)
{
    uint8_t crc = 0x00u;
    size_t i;
    crc = crc8_update(crc, (uint8_t)(data_id & 0xFFu));
    crc = crc8_update(crc, (uint8_t)(data_id >> 8));
    for (i = 1u; i < len; i++) {
        crc = crc8_update(crc, data[i]);
    }
    return crc;
}

uint16_t mgw_e2e_p05_crc(const uint8_t *data, size_t len, uint16_t data_id)
{
    uint16_t crc = 0xFFFFu;
    size_t i;
    for (i = 2u; i < len; i++) {
        crc = crc16_update(crc, data[i]);
    }
    crc = crc16_update(crc, (uint8_t)(data_id & 0xFFu));
    return crc16_update(crc, (uint8_t)(data_id >> 8));
}

/* --- where the profiles keep CRC and counter (E2EProfile.protect, .crc_ok) ----------------- */

void mgw_e2e_p11_protect(uint8_t *data, size_t len, uint16_t data_id)
{
    data[0] = mgw_e2e_p11_crc(data, len, data_id);
}

void mgw_e2e_p05_protect(uint8_t *data, size_t len, uint16_t data_id)
{
    uint16_t crc = mgw_e2e_p05_crc(data, len, data_id);
    data[0] = (uint8_t)(crc & 0xFFu);
    data[1] = (uint8_t)(crc >> 8);
}

/* The frame must reach past the counter byte (byte 1), as E2EProfile.crc_ok. */
int mgw_e2e_p11_crc_ok(const uint8_t *data, size_t len, uint16_t data_id)
{
    return len >= 2u && data[0] == mgw_e2e_p11_crc(data, len, data_id);
}

/* Past the counter byte (byte 2), and cantools' Profile 5 CRC is defined from 4 bytes on. */
int mgw_e2e_p05_crc_ok(const uint8_t *data, size_t len, uint16_t data_id)
{
    uint16_t crc;
    if (len < P05_CRC_MIN_LEN) {
        return 0;
    }
    crc = mgw_e2e_p05_crc(data, len, data_id);
    return data[0] == (uint8_t)(crc & 0xFFu) && data[1] == (uint8_t)(crc >> 8);
}

/* --- E2E receive check ---------------------------------------------------------------------- */

static unsigned counter_modulus(uint8_t profile)
{
    return (profile == MGW_E2E_P05) ? MGW_P05_COUNTER_MODULUS : MGW_P11_COUNTER_MODULUS;
}

int mgw_e2e_init(mgw_e2e_checker *chk, uint16_t data_id, uint8_t profile,
                 uint8_t max_delta_counter, uint32_t timeout)
{
    if (chk == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if ((profile != MGW_E2E_P11 && profile != MGW_E2E_P05) || max_delta_counter < 1u ||
        max_delta_counter >= counter_modulus(profile)) {
        return MGW_FRAME_BAD_VALUE;
    }
    memset(chk, 0, sizeof *chk);
    chk->data_id = data_id;
    chk->profile = profile;
    chk->max_delta = max_delta_counter;
    chk->timeout = timeout;
    return MGW_FRAME_OK;
}

/* E2EChecker._classify, the reference update and the deadline of check(). */
int mgw_e2e_check_counter(mgw_e2e_checker *chk, uint8_t counter, uint32_t now, uint8_t *lost)
{
    unsigned modulus, delta;
    int result;
    uint8_t n_lost = 0u;
    if (chk == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    modulus = counter_modulus(chk->profile);
    if (counter >= modulus) {
        result = MGW_E2E_WRONG_SEQUENCE; /* a value the profile never sends */
    } else if (!chk->synced) {
        result = MGW_E2E_OK;
    } else {
        delta = (counter + modulus - chk->last_counter) % modulus;
        if (delta == 0u) {
            result = MGW_E2E_REPEATED;
        } else if (delta == 1u) {
            result = MGW_E2E_OK;
        } else if (delta <= chk->max_delta) {
            result = MGW_E2E_OK_SOME_LOST;
            n_lost = (uint8_t)(delta - 1u);
        } else {
            result = MGW_E2E_WRONG_SEQUENCE;
        }
    }
    if (counter < modulus) {
        chk->last_counter = counter;
        chk->synced = 1u;
    }
    if (result != MGW_E2E_REPEATED && chk->timeout != 0u) {
        chk->deadline = now + chk->timeout;
        chk->armed = 1u;
    }
    switch (result) {
    case MGW_E2E_OK:
        chk->counters.ok++;
        break;
    case MGW_E2E_REPEATED:
        chk->counters.repeated++;
        break;
    case MGW_E2E_OK_SOME_LOST:
        chk->counters.ok_some_lost++;
        break;
    default:
        chk->counters.wrong_sequence++;
        break;
    }
    chk->counters.lost += n_lost;
    if (lost != NULL) {
        *lost = n_lost;
    }
    return result;
}

int mgw_e2e_record_wrong_crc(mgw_e2e_checker *chk)
{
    if (chk == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    chk->counters.wrong_crc++;
    return MGW_E2E_WRONG_CRC;
}

int mgw_e2e_check(mgw_e2e_checker *chk, const uint8_t *data, size_t len, uint32_t now,
                  uint8_t *lost)
{
    int crc_ok;
    if (chk == NULL || data == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    if (lost != NULL) {
        *lost = 0u;
    }
    crc_ok = (chk->profile == MGW_E2E_P05) ? mgw_e2e_p05_crc_ok(data, len, chk->data_id)
                                           : mgw_e2e_p11_crc_ok(data, len, chk->data_id);
    if (!crc_ok) {
        return mgw_e2e_record_wrong_crc(chk);
    }
    return mgw_e2e_check_counter(chk,
                                 chk->profile == MGW_E2E_P05 ? data[2] : (uint8_t)(data[1] & 0x0Fu),
                                 now, lost);
}

int mgw_e2e_poll(mgw_e2e_checker *chk, uint32_t now)
{
    if (chk == NULL) {
        return MGW_FRAME_ERR_NULL;
    }
    /* now < deadline, modulo 2^32 */
    if (!chk->armed || (uint32_t)(now - chk->deadline) >= 0x80000000u) {
        return MGW_E2E_NONE;
    }
    chk->deadline = now + chk->timeout;
    chk->counters.no_new_data++;
    return MGW_E2E_NO_NEW_DATA;
}

void mgw_e2e_counters_add(mgw_e2e_counters *total, const mgw_e2e_counters *c)
{
    if (total == NULL || c == NULL) {
        return;
    }
    total->ok += c->ok;
    total->repeated += c->repeated;
    total->ok_some_lost += c->ok_some_lost;
    total->wrong_sequence += c->wrong_sequence;
    total->wrong_crc += c->wrong_crc;
    total->no_new_data += c->no_new_data;
    total->lost += c->lost;
}

uint32_t mgw_e2e_errors(const mgw_e2e_counters *counters)
{
    uint32_t parts[4];
    uint32_t sum = 0u;
    unsigned k;
    if (counters == NULL) {
        return 0u;
    }
    parts[0] = counters->repeated;
    parts[1] = counters->wrong_sequence;
    parts[2] = counters->wrong_crc;
    parts[3] = counters->no_new_data;
    for (k = 0u; k < 4u; k++) {
        sum = (parts[k] > 0xFFFFFFFFu - sum) ? 0xFFFFFFFFu : sum + parts[k];
    }
    return sum;
}
