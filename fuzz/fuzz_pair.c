/*
 * libFuzzer harness for the pair estimator (csrc/mgw_pair.c): arbitrary configurations and
 * sample streams.
 *
 * Input layout: byte 0 bit 0 selects raw IEEE doubles for the configuration's reals (NaN, inf,
 * negative, huge values reach mgw_pair_init), else bytes mapped onto plausible ranges so that
 * most inputs initialise; bit 1 selects float32 samples (else float64); bits 2-3 a block size
 * (1, 7, 64 or everything). Then the configuration (5 doubles + 2 bytes raw, or 7 bytes mapped),
 * then the samples.
 *
 * Checks: init returns MGW_OK or a documented MGW_ERR_* code; an accepted configuration gives
 * estimates whose reals are all finite, sigmas >= 0, indices advancing by the decimation,
 * frequencies in increasing order where both modes are valid; the advertised capacity is
 * exact (everything consumed). ASan/UBSan catch memory and UB errors.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz_input.h"
#include "mgw_pair.h"

#define MAX_SAMPLES 6000u

static mgw_pair pair;
static mgw_pair_estimate est[MAX_SAMPLES + 1];
static mgw_real xs[MAX_SAMPLES];

static void check(const mgw_pair_estimate *e)
{
    int k;
    for (k = 0; k < 2; ++k) {
        if (!isfinite(e->freq_hz[k]) || !isfinite(e->damping[k]) || !isfinite(e->freq_sigma_hz[k]) ||
            !isfinite(e->damping_sigma[k]) || e->freq_sigma_hz[k] < 0 || e->damping_sigma[k] < 0) {
            __builtin_trap();
        }
    }
    if (!(e->status[0] & MGW_ST_INVALID_MASK) && !(e->status[1] & MGW_ST_INVALID_MASK) &&
        e->freq_hz[0] > e->freq_hz[1]) {
        __builtin_trap();
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const uint8_t *p = data;
    size_t n = size, count = 0, got = 0, i, block;
    uint8_t how = take_u8(&p, &n);
    mgw_pair_config c;
    uint64_t last = 0;
    int rc;

    if (how & 1u) {
        c.fs = (mgw_real)take_double(&p, &n);
        c.f_lo = (mgw_real)take_double(&p, &n);
        c.f_hi = (mgw_real)take_double(&p, &n);
        c.memory_s = (mgw_real)take_double(&p, &n);
        c.samples_per_period = (mgw_real)take_double(&p, &n);
        c.lag = take_u8(&p, &n);
        c.instruments = (uint32_t)(take_u8(&p, &n) % 20u); /* 4..16 valid */
    } else {
        double fs = pow(10.0, 1.0 + 4.0 * take_u8(&p, &n) / 255.0);
        uint8_t mem;
        c.fs = (mgw_real)fs;
        c.f_lo = (mgw_real)(fs * 0.3 * (take_u8(&p, &n) + 1) / 256.0);
        c.f_hi = (mgw_real)(c.f_lo * (1.0 + 3.0 * take_u8(&p, &n) / 255.0) + fs * 1e-6);
        mem = take_u8(&p, &n);
        c.memory_s = (mgw_real)(mem == 255 ? INFINITY : 0.05 + 0.2 * mem);
        c.samples_per_period = (mgw_real)(2.0 + 32.0 * take_u8(&p, &n) / 255.0);
        c.lag = (uint32_t)(take_u8(&p, &n) % 20u);
        c.instruments = (uint32_t)(take_u8(&p, &n) % 20u); /* 4..16 valid */
    }
    rc = mgw_pair_init(&pair, &c);
    if (rc != MGW_OK) {
        if (rc != MGW_ERR_FS && rc != MGW_ERR_FREQ && rc != MGW_ERR_SPP && rc != MGW_ERR_MEMORY &&
            rc != MGW_ERR_TAPS) {
            __builtin_trap();
        }
        return 0;
    }
    if (how & 2u) {
        for (; n >= 4 && count < MAX_SAMPLES; ++count, p += 4, n -= 4) {
            float f;
            memcpy(&f, p, 4);
            xs[count] = (mgw_real)f;
        }
    } else {
        for (; n >= 8 && count < MAX_SAMPLES; ++count, p += 8, n -= 8) {
            double d;
            memcpy(&d, p, 8);
            xs[count] = (mgw_real)d;
        }
    }
    block = (size_t[]){1u, 7u, 64u, MAX_SAMPLES}[(how >> 2) & 3u];
    for (i = 0; i < count; i += block) {
        size_t m = (count - i < block) ? count - i : block, used = 0, k, cap;
        cap = mgw_pair_max_estimates(&pair, m);
        k = mgw_pair_process(&pair, xs + i, m, est, cap, &used);
        if (used != m || k != cap) {
            __builtin_trap();
        }
        for (size_t j = 0; j < k; ++j) {
            check(&est[j]);
            if (got > 0 && est[j].index != last + pair.decim) {
                __builtin_trap();
            }
            last = est[j].index;
            ++got;
        }
    }
    return 0;
}
