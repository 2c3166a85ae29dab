/*
 * libFuzzer harness for the C kernel (csrc/): arbitrary configurations and sample streams.
 *
 * Input layout: byte 0 selects how the configuration is read (bit 0: raw IEEE doubles for
 * every real field, so NaN, inf, negative and huge values reach mgw_*_init; else the fields
 * are mapped from bytes onto plausible ranges, so most inputs initialise) and the sample
 * encoding (bit 1: float32 samples, else float64; bit 2: also drive mgw_mode directly with
 * the samples as filtered outputs, with pending outputs and retargets, as the gateway does).
 * Then the configuration (9 bytes mapped, or 7 doubles + 2 bytes raw), then the samples.
 *
 * Checks: init returns MGW_OK or one of the documented MGW_ERR_* codes and never crashes;
 * a config the kernel accepted produces estimates whose real fields are all finite and
 * whose index advances by the decimation; mgw_tracker_process consumes everything when the
 * output capacity is the advertised bound. ASan/UBSan catch memory and UB errors.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz_input.h"
#include "mgw_tracker.h"

#define MAX_SAMPLES 6000u

static mgw_tracker tracker; /* large (filter taps): static, reset by init */
static mgw_mode mode;
static mgw_estimate est[MAX_SAMPLES + 1];
static mgw_real xs[MAX_SAMPLES];

static void check_estimate(const mgw_estimate *e)
{
    if (!isfinite(e->freq_hz) || !isfinite(e->damping) || !isfinite(e->freq_sigma_hz) ||
        !isfinite(e->damping_sigma) || !isfinite(e->wavelet_freq_hz)) {
        __builtin_trap();
    }
}

static void read_config(mgw_mode_config *c, uint8_t how, const uint8_t **p, size_t *n)
{
    if (how & 1u) { /* raw: anything, invalid values included */
        c->fs = (mgw_real)take_double(p, n);
        c->f0 = (mgw_real)take_double(p, n);
        c->cycles = (mgw_real)take_double(p, n);
        c->memory_s = (mgw_real)take_double(p, n);
        c->tolerance = (mgw_real)take_double(p, n);
        c->min_retune_s = (mgw_real)take_double(p, n);
        c->samples_per_period = (mgw_real)take_double(p, n);
        c->estimator = (int)(int8_t)take_u8(p, n);
        c->adapt = (int)(int8_t)take_u8(p, n);
        c->rescan = (int)(((uint8_t)c->adapt >> 1) & 1u); /* from the same byte: seeds keep their meaning */
        return;
    }
    /* mapped: fs 10 Hz .. 100 kHz, f0 up to 0.6 fs (above Nyquist sometimes) ... */
    double fs = pow(10.0, 1.0 + 4.0 * take_u8(p, n) / 255.0);
    double f0 = fs * 0.6 * (take_u16(p, n) + 1.0) / 65536.0;
    mgw_mode_config_default(c, (mgw_real)fs, (mgw_real)f0);
    c->cycles = (mgw_real)(take_u8(p, n) / 16.0);
    c->memory_s = (mgw_real)pow(10.0, take_u8(p, n) / 64.0 - 2.0);
    c->tolerance = (mgw_real)(take_u8(p, n) / 200.0);
    c->min_retune_s = (mgw_real)(take_u8(p, n) / 32.0);
    c->samples_per_period = (mgw_real)(take_u8(p, n) / 6.0);
    uint8_t e = take_u8(p, n);
    c->estimator = (int)(e % 3u); /* 2 is not an estimator */
    c->adapt = (int)((e >> 2) & 1u);
    c->rescan = (int)(((e >> 3) & 1u) ^ 1u); /* on unless bit 3 (the default's setting) */
}

static int known_error(int rc)
{
    return rc == MGW_OK || (rc <= MGW_ERR_NULL && rc >= MGW_ERR_INTERVAL);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const uint8_t *p = data;
    size_t n = size;
    mgw_mode_config cfg;
    uint8_t how = take_u8(&p, &n);
    size_t count = 0, i, k, consumed = 0;

    memset(&cfg, 0, sizeof cfg);
    read_config(&cfg, how, &p, &n);

    /* Samples: float32 or float64 patterns, as they come (NaN and inf included). */
    while (count < MAX_SAMPLES && n >= ((how & 2u) ? 4u : 8u)) {
        if (how & 2u) {
            float f;
            memcpy(&f, p, 4);
            p += 4;
            n -= 4;
            xs[count++] = (mgw_real)f;
        } else {
            xs[count++] = (mgw_real)take_double(&p, &n);
        }
    }

    int rc = mgw_tracker_init(&tracker, &cfg);
    if (!known_error(rc)) {
        __builtin_trap();
    }
    if (rc == MGW_OK) {
        /* in two blocks, so the phase carries across calls */
        size_t half = count / 2, got = 0, cap, total = 0;
        uint64_t last = 0;
        for (k = 0; k < 2; ++k) {
            size_t len = k == 0 ? half : count - half;
            const mgw_real *x = xs + (k == 0 ? 0 : half);
            cap = mgw_tracker_max_estimates(&tracker, len);
            if (cap > MAX_SAMPLES + 1) {
                __builtin_trap();
            }
            got = mgw_tracker_process(&tracker, x, len, est, cap, &consumed);
            if (consumed != len || got > cap) {
                __builtin_trap();
            }
            for (i = 0; i < got; ++i) {
                check_estimate(&est[i]);
                if (total > 0 && est[i].index != last + tracker.mode.decim) {
                    __builtin_trap();
                }
                last = est[i].index;
                ++total;
            }
        }
    }

    if (how & 4u) { /* the software part alone, as behind the CAN gateway */
        rc = mgw_mode_init(&mode, &cfg);
        if (!known_error(rc)) {
            __builtin_trap();
        }
        if (rc == MGW_OK) {
            int pending = 0;
            for (i = 0; i + 1 < count; i += 2) {
                mgw_estimate e;
                int action = mgw_mode_update(&mode, xs[i], xs[i + 1], pending, &e);
                check_estimate(&e);
                if (action == MGW_ACT_START) {
                    /* the gateway rounds the request: retarget to a nearby value (may fail) */
                    (void)mgw_mode_retarget(&mode, mode.fw_pending * (mgw_real)1.0001);
                    pending = (int)(((uint64_t)i * 2654435761u >> 7) & 1u);
                } else if (action == MGW_ACT_SWAP) {
                    pending = 0;
                } else if (mode.pending && ((i >> 3) & 7u) == 5u) {
                    mgw_mode_cancel_retune(&mode);
                    pending = 0;
                }
                if (mode.pending && !pending && ((i >> 2) & 3u) == 1u) {
                    pending = 1; /* the accelerator acknowledged: pending outputs from now on */
                }
            }
        }
    }
    return 0;
}
