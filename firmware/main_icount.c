/**
 * @file main_icount.c
 * @brief Instruction-count image: mgw_tracker_process over the test vectors, call by call.
 *
 * Run under QEMU with icount_plugin.c, which counts the instructions of every call of
 * mgw_tracker_process from its first instruction to its return (callees included) and nothing
 * of this harness: icount_feed() is the only caller, and its address range ends each call's
 * count. icount_mark() separates the groups of calls. icount_report.py pairs the plugin's
 * counts with the lines printed here:
 *
 *     ICOUNT 1 <bits of mgw_real>
 *     INPUT <samples>
 *     PROBE <calls> <instructions per call by construction>
 *     CASE <name> <decimation> <taps of the initial filter>
 *     SAMPLES <name> <calls> <estimates> <retunes> <calls whose estimate count was unexpected>
 *     DESIGN <name> <call index>     a call that designed a new filter (retune started)
 *     SWAP <name> <call index>       a call that made the new filter the active one
 *     BLOCK <name> <samples> <estimates> <retunes>
 *     ERROR <name> <what> [<negated MGW_ERR_* code>]
 *     DONE <failed cases>
 *
 * Groups of calls, each closed by icount_mark(): the probe (icount_probe, a fixed instruction
 * sequence that checks the counting), then per case one call per input sample (as an ADC
 * interrupt would call it) and one call with the whole block.
 */
#include "mgw_tracker.h"
#include "report.h"
#include "semihost.h"
#include "vectors.h"

#include <stddef.h>

/** Samples the static buffers hold (the vectors have 30 000). */
#define ICOUNT_MAX_SAMPLES 40000u
/** Estimates one call may return (the whole block at D >= 10). */
#define ICOUNT_MAX_EST 4096u
/** DESIGN / SWAP events recorded per case. */
#define ICOUNT_MAX_EVENTS 64u
/** Calls of the probe, and its instructions per call (see icount_probe below). */
#define ICOUNT_PROBE_CALLS 16u
#define ICOUNT_PROBE_INSNS 26u

typedef size_t (*icount_fn)(mgw_tracker *t, const mgw_real *x, size_t n, mgw_estimate *out,
                            size_t cap, size_t *consumed);

/* Called only through icount_feed; also entry points for the plugin (external linkage). */
size_t icount_probe(mgw_tracker *t, const mgw_real *x, size_t n, mgw_estimate *out, size_t cap,
                    size_t *consumed);
void icount_mark(void);
uint32_t icount_feed(icount_fn fn, uint32_t n, uint32_t step, uint32_t d);

/* A fixed sequence, 26 instructions whatever the arguments: 1 + 10 x (subs, bne) + cmp, it,
   a conditional mov whose condition fails (issued, so counted), mov, return. */
__asm__(".section .text.icount_probe,\"ax\",%progbits\n"
        "\t.global icount_probe\n"
        "\t.type icount_probe, %function\n"
        "\t.syntax unified\n"
        "\t.thumb\n"
        "\t.thumb_func\n"
        "icount_probe:\n"
        "\tmovs r3, #10\n"
        "1:\tsubs r3, r3, #1\n"
        "\tbne 1b\n"
        "\tcmp r3, #0\n"
        "\tit ne\n"
        "\tmovne r0, #1\n"
        "\tmovs r0, #0\n"
        "\tbx lr\n"
        "\t.size icount_probe, .-icount_probe\n"
        "\t.text\n");

static mgw_tracker tracker;
static mgw_real xbuf[ICOUNT_MAX_SAMPLES];
static mgw_estimate est[ICOUNT_MAX_EST];

/* What icount_feed saw, outside the counted calls. */
static struct {
    uint32_t estimates;
    uint32_t unexpected;
    uint32_t n_design, n_swap;
    uint32_t design[ICOUNT_MAX_EVENTS], swap[ICOUNT_MAX_EVENTS];
} seen;

/* Separator between groups of calls: a real call (the asm keeps GCC from dropping it). */
__attribute__((noinline)) void icount_mark(void)
{
    __asm__ volatile("" ::: "memory");
}

/**
 * The only caller of the measured function: calls @p fn on xbuf[0..n) in steps of @p step
 * samples and records estimates and retune events; with one sample per call and @p d > 0,
 * also checks that exactly every d-th call returned an estimate. Not inlined nor cloned: its
 * address range (nm -S) is what closes each counted call.
 */
__attribute__((noinline, noclone)) uint32_t icount_feed(icount_fn fn, uint32_t n, uint32_t step,
                                                        uint32_t d)
{
    uint32_t i, call = 0u;

    seen.estimates = seen.unexpected = seen.n_design = seen.n_swap = 0u;
    for (i = 0u; i < n; i += step, ++call) {
        const uint32_t m = (n - i < step) ? n - i : step;
        const int pending = tracker.pending;
        const size_t k = fn(&tracker, &xbuf[i], m, est, ICOUNT_MAX_EST, NULL);

        seen.estimates += (uint32_t)k;
        if (step == 1u && d != 0u && k != (size_t)((i + 1u) % d == 0u)) {
            ++seen.unexpected;
        }
        if (!pending && tracker.pending && seen.n_design < ICOUNT_MAX_EVENTS) {
            seen.design[seen.n_design++] = call;
        } else if (pending && !tracker.pending && seen.n_swap < ICOUNT_MAX_EVENTS) {
            seen.swap[seen.n_swap++] = call;
        }
    }
    return call;
}

static void emit_error(const char *name, const char *what, int rc)
{
    rpt_line l;
    rpt_begin(&l, "ERROR");
    rpt_str(&l, name);
    rpt_str(&l, what);
    if (rc < 0) {
        rpt_u32(&l, (uint32_t)-rc);
    }
    semihost_write0(rpt_end(&l));
}

static void emit_events(const char *tag, const char *name, const uint32_t *calls, uint32_t n)
{
    rpt_line l;
    uint32_t j;
    for (j = 0u; j < n; ++j) {
        rpt_begin(&l, tag);
        rpt_str(&l, name);
        rpt_u32(&l, calls[j]);
        semihost_write0(rpt_end(&l));
    }
}

static int init_case(const fw_case *c)
{
    mgw_mode_config cfg;
    int rc;
    mgw_mode_config_default(&cfg, fw_vec_fs, c->f0);
    cfg.cycles = c->cycles;
    cfg.memory_s = c->memory_s;
    cfg.tolerance = c->tolerance;
    cfg.min_retune_s = c->min_retune_s;
    cfg.samples_per_period = c->samples_per_period;
    cfg.estimator = c->estimator;
    cfg.adapt = c->adapt;
    rc = mgw_tracker_init(&tracker, &cfg);
    if (rc != MGW_OK) {
        emit_error(c->name, "init", rc);
    }
    return rc;
}

/* One case: per-sample calls, then (from a fresh tracker) the whole block in one call. */
static int run_case(const fw_case *c)
{
    rpt_line l;
    uint32_t calls;

    if (init_case(c) != MGW_OK) {
        icount_mark();
        icount_mark();
        return 1;
    }
    rpt_begin(&l, "CASE");
    rpt_str(&l, c->name);
    rpt_u32(&l, tracker.mode.decim);
    rpt_u32(&l, tracker.filt[tracker.active].len);
    semihost_write0(rpt_end(&l));

    calls = icount_feed(mgw_tracker_process, fw_vec_len, 1u, tracker.mode.decim);
    icount_mark();
    rpt_begin(&l, "SAMPLES");
    rpt_str(&l, c->name);
    rpt_u32(&l, calls);
    rpt_u32(&l, seen.estimates);
    rpt_u32(&l, tracker.mode.retunes);
    rpt_u32(&l, seen.unexpected);
    semihost_write0(rpt_end(&l));
    emit_events("DESIGN", c->name, seen.design, seen.n_design);
    emit_events("SWAP", c->name, seen.swap, seen.n_swap);

    if (init_case(c) != MGW_OK) {
        icount_mark();
        return 1;
    }
    if (mgw_tracker_max_estimates(&tracker, fw_vec_len) > ICOUNT_MAX_EST) {
        icount_mark();
        emit_error(c->name, "block-too-long", 0);
        return 1;
    }
    (void)icount_feed(mgw_tracker_process, fw_vec_len, fw_vec_len, 0u);
    icount_mark();
    rpt_begin(&l, "BLOCK");
    rpt_str(&l, c->name);
    rpt_u32(&l, fw_vec_len);
    rpt_u32(&l, seen.estimates);
    rpt_u32(&l, tracker.mode.retunes);
    semihost_write0(rpt_end(&l));
    return seen.unexpected != 0u;
}

int main(void)
{
    rpt_line l;
    uint32_t i, failed = 0u;

    rpt_begin(&l, "ICOUNT");
    rpt_u32(&l, 1u);
    rpt_u32(&l, (uint32_t)(8u * sizeof(mgw_real)));
    semihost_write0(rpt_end(&l));
    if (fw_vec_len > ICOUNT_MAX_SAMPLES) {
        emit_error("-", "too-many-samples", 0);
        return 1;
    }
    for (i = 0u; i < fw_vec_len; ++i) {
        xbuf[i] = (mgw_real)fw_vec_x[i];
    }
    rpt_begin(&l, "INPUT");
    rpt_u32(&l, fw_vec_len);
    semihost_write0(rpt_end(&l));

    (void)icount_feed(icount_probe, ICOUNT_PROBE_CALLS, 1u, 0u);
    icount_mark();
    rpt_begin(&l, "PROBE");
    rpt_u32(&l, ICOUNT_PROBE_CALLS);
    rpt_u32(&l, ICOUNT_PROBE_INSNS);
    semihost_write0(rpt_end(&l));

    for (i = 0u; i < fw_case_count; ++i) {
        failed += (uint32_t)run_case(&fw_cases[i]);
    }
    rpt_begin(&l, "DONE");
    rpt_u32(&l, failed);
    semihost_write0(rpt_end(&l));
    return (int)failed;
}
