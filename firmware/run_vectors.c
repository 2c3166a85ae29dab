/**
 * @file run_vectors.c
 * @brief The test driver: settings -> mgw_tracker_init -> mgw_tracker_process per sample.
 *
 * Output lines (fields separated by one space; reals are hex bit patterns, see report.h):
 *
 *     MGW-FW 1 <bits of mgw_real: 32 | 64>
 *     SIZES <sizeof(mgw_tracker)> <sizeof(mgw_mode)> <MGW_MAX_TAPS> <MGW_MAX_HIST>
 *     INPUT <samples> <FNV-1a 32 of the sample bit patterns, hex>
 *     CASE <name> <decimation> <taps of the initial filter>
 *     E <index, hex> <freq_hz> <damping> <freq_sigma_hz> <damping_sigma> <wavelet_freq_hz> <status, hex>
 *     END <name> <estimates> <retunes>
 *     ERROR <name> <what> [<negated MGW_ERR_* code>]
 *     DONE <failed cases>
 *
 * CASE ... END repeats once per case; E repeats once per estimate.
 */
#include "run_vectors.h"

#include "mgw_tracker.h"
#include "report.h"
#include "vectors.h"

#include <string.h>

/* One tracker reused by the cases in turn: a static object, as firmware would hold it. */
static mgw_tracker tracker;

/* FNV-1a over the four bytes of each sample, least significant first (endian-independent). */
static uint32_t input_checksum(void)
{
    uint32_t h = 2166136261u, i, bits;
    unsigned b;
    for (i = 0u; i < fw_vec_len; ++i) {
        memcpy(&bits, &fw_vec_x[i], sizeof bits);
        for (b = 0u; b < 4u; ++b) {
            h ^= (bits >> (8u * b)) & 0xFFu;
            h *= 16777619u;
        }
    }
    return h;
}

static void emit_header(fw_emit_fn emit)
{
    rpt_line l;
    rpt_begin(&l, "MGW-FW");
    rpt_u32(&l, 1u);
    rpt_u32(&l, (uint32_t)(8u * sizeof(mgw_real)));
    emit(rpt_end(&l));
    rpt_begin(&l, "SIZES");
    rpt_u32(&l, (uint32_t)sizeof(mgw_tracker));
    rpt_u32(&l, (uint32_t)sizeof(mgw_mode));
    rpt_u32(&l, (uint32_t)MGW_MAX_TAPS);
    rpt_u32(&l, (uint32_t)MGW_MAX_HIST);
    emit(rpt_end(&l));
    rpt_begin(&l, "INPUT");
    rpt_u32(&l, fw_vec_len);
    rpt_hex(&l, input_checksum(), 8u);
    emit(rpt_end(&l));
}

static void emit_error(fw_emit_fn emit, const char *name, const char *what, int rc)
{
    rpt_line l;
    rpt_begin(&l, "ERROR");
    rpt_str(&l, name);
    rpt_str(&l, what);
    if (rc < 0) {
        rpt_u32(&l, (uint32_t)-rc);
    }
    emit(rpt_end(&l));
}

static void emit_estimate(fw_emit_fn emit, const mgw_estimate *e)
{
    rpt_line l;
    rpt_begin(&l, "E");
    rpt_hex(&l, e->index, 16u);
    rpt_real(&l, e->freq_hz);
    rpt_real(&l, e->damping);
    rpt_real(&l, e->freq_sigma_hz);
    rpt_real(&l, e->damping_sigma);
    rpt_real(&l, e->wavelet_freq_hz);
    rpt_hex(&l, e->status, 4u);
    emit(rpt_end(&l));
}

static int all_finite(const mgw_estimate *e)
{
    return isfinite(e->freq_hz) && isfinite(e->damping) && isfinite(e->freq_sigma_hz) &&
           isfinite(e->damping_sigma) && isfinite(e->wavelet_freq_hz);
}

void fw_case_config(const fw_case *c, mgw_mode_config *cfg)
{
    /* The calling sequence of csrc/README.md: defaults, edit, (then) init. */
    mgw_mode_config_default(cfg, fw_vec_fs, c->f0);
    cfg->cycles = c->cycles;
    cfg->memory_s = c->memory_s;
    cfg->tolerance = c->tolerance;
    cfg->min_retune_s = c->min_retune_s;
    cfg->samples_per_period = c->samples_per_period;
    cfg->estimator = c->estimator;
    cfg->adapt = c->adapt;
}

/* One case; returns 0 when it ran to the end with the expected number of finite estimates. */
static int run_case(fw_emit_fn emit, const fw_case *c)
{
    mgw_mode_config cfg;
    mgw_estimate est;
    uint32_t i, count = 0u, bad = 0u;
    rpt_line l;
    int rc;

    fw_case_config(c, &cfg);
    rc = mgw_tracker_init(&tracker, &cfg);
    if (rc != MGW_OK) {
        emit_error(emit, c->name, "init", rc);
        return 1;
    }
    rpt_begin(&l, "CASE");
    rpt_str(&l, c->name);
    rpt_u32(&l, tracker.mode.decim);
    rpt_u32(&l, tracker.filt[tracker.active].len);
    emit(rpt_end(&l));

    /* One sample per call, as in an ADC interrupt: at most one estimate comes out. */
    for (i = 0u; i < fw_vec_len; ++i) {
        mgw_real x = (mgw_real)fw_vec_x[i];
        if (mgw_tracker_process(&tracker, &x, 1u, &est, 1u, NULL) == 1u) {
            emit_estimate(emit, &est);
            ++count;
            if (!all_finite(&est)) {
                ++bad;
            }
        }
    }

    rpt_begin(&l, "END");
    rpt_str(&l, c->name);
    rpt_u32(&l, count);
    rpt_u32(&l, tracker.mode.retunes);
    emit(rpt_end(&l));
    if (count != fw_vec_len / tracker.mode.decim) {
        emit_error(emit, c->name, "count", 0);
        return 1;
    }
    if (bad != 0u) {
        emit_error(emit, c->name, "non-finite", 0);
        return 1;
    }
    return 0;
}

uint32_t fw_run_vectors(fw_emit_fn emit, const char *only)
{
    uint32_t k, ran = 0u, failed = 0u;
    rpt_line l;

    emit_header(emit);
    for (k = 0u; k < fw_case_count; ++k) {
        if (only == NULL || strcmp(only, fw_cases[k].name) == 0) {
            failed += (uint32_t)run_case(emit, &fw_cases[k]);
            ++ran;
        }
    }
    if (ran == 0u) {
        emit_error(emit, (only != NULL) ? only : "-", "no-such-case", 0);
        ++failed;
    }
    rpt_begin(&l, "DONE");
    rpt_u32(&l, failed);
    emit(rpt_end(&l));
    return failed;
}
