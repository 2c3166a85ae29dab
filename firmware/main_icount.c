/**
 * @file main_icount.c
 * @brief Instruction-count image: mgw_tracker_process over the test vectors and
 *        mgw_pair_process over a synthesised mode pair, call by call.
 *
 * Run under QEMU with icount_plugin.c, which counts the instructions of every call of
 * mgw_tracker_process and of mgw_pair_process from the function's first instruction to its
 * return (callees included) and nothing of this harness: icount_feed() is the only caller of
 * the first, icount_feed_pair() of the second, and their address ranges end each call's count.
 * icount_mark() separates the groups of calls. icount_report.py pairs the plugin's counts with
 * the lines printed here:
 *
 *     ICOUNT 2 <bits of mgw_real>
 *     INPUT <samples>
 *     PROBE <calls> <instructions per call by construction>
 *     CASE <name> <function> <decimation> <taps of the initial filter, - for the pair>
 *     SIGNAL <name> <samples> <fs> <f1> <zeta1> <f2> <zeta2>   the pair's synthesised input
 *     SAMPLES <name> <calls> <estimates> <retunes> <calls whose estimate count was unexpected>
 *     DESIGN <name> <call index>     a call that designed a new filter (retune started)
 *     SWAP <name> <call index>       a call that made the new filter the active one
 *     BLOCK <name> <samples> <estimates> <retunes>
 *     FIT <name> <f1> <zeta1> <f2> <zeta2> <status1> <status2>   the pair's last block estimate
 *     ERROR <name> <what> [<negated MGW_ERR_* code>]
 *     DONE <failed cases>
 *
 * (reals as the bit pattern of mgw_real, report.h). Groups of calls, each closed by
 * icount_mark(): the probe (icount_probe, a fixed instruction sequence that checks the
 * counting), then per case one call per input sample (as an ADC interrupt would call it) and
 * one call with the whole block: the tracker's cases of the test vectors, then the pair.
 */
#include "mgw_pair.h"
#include "mgw_tracker.h"
#include "report.h"
#include "semihost.h"
#include "run_vectors.h"
#include "vectors.h"

#include <stddef.h>

/** Samples the static buffers hold (the vectors have 30 000). */
#define ICOUNT_MAX_SAMPLES 40000u
/** Estimates one call may return (the whole block at D >= 10). */
#define ICOUNT_MAX_EST 4096u
/** Estimates of the pair's block call (30 000 samples at D = 4: 7 500). */
#define ICOUNT_MAX_PAIR_EST 8192u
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
uint32_t icount_feed_pair(uint32_t n, uint32_t step, uint32_t d);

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

/** The pair's input: fs, samples, and the two modes (a flap mode beside the pitch mode). */
#define PAIR_FS MGW_C(200.0)
#define PAIR_SAMPLES 30000u

/* The pair case: its own input (synthesised, see make_pair_signal) and estimates. */
static mgw_pair pair;
static mgw_real ybuf[PAIR_SAMPLES];
static mgw_pair_estimate pair_est[ICOUNT_MAX_PAIR_EST];

static const mgw_real pair_freq[2] = {MGW_C(5.0), MGW_C(9.2)};
static const mgw_real pair_zeta[2] = {MGW_C(0.15), MGW_C(0.01)};
/** White sensor noise, relative to one mode's standard deviation. */
#define PAIR_NOISE MGW_C(0.05)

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

/**
 * The only caller of mgw_pair_process, as icount_feed is of mgw_tracker_process: ybuf[0..n)
 * in steps of @p step samples; with one sample per call and @p d > 0, checks that exactly
 * every d-th call returned an estimate. Its address range closes each counted call.
 */
__attribute__((noinline, noclone)) uint32_t icount_feed_pair(uint32_t n, uint32_t step,
                                                             uint32_t d)
{
    uint32_t i, call = 0u;

    seen.estimates = seen.unexpected = seen.n_design = seen.n_swap = 0u;
    for (i = 0u; i < n; i += step, ++call) {
        const uint32_t m = (n - i < step) ? n - i : step;
        const size_t k =
            mgw_pair_process(&pair, &ybuf[i], m, pair_est, ICOUNT_MAX_PAIR_EST, NULL);

        seen.estimates += (uint32_t)k;
        if (step == 1u && d != 0u && k != (size_t)((i + 1u) % d == 0u)) {
            ++seen.unexpected;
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
    fw_case_config(c, &cfg);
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
    rpt_str(&l, "mgw_tracker_process");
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

/* Uniform on [-0.5, 0.5) from the top 24 bits of a 32-bit LCG (Numerical Recipes' constants),
   scaled to unit variance: white, deterministic, no libc. */
static mgw_real lcg_white(uint32_t *s)
{
    mgw_real u;
    *s = 1664525u * *s + 1013904223u;
    u = (mgw_real)(*s >> 8) * MGW_C(5.9604644775390625e-8) - MGW_C(0.5); /* 2^-24 */
    return u * MGW_C(3.4641016151377544);                                 /* sqrt(12) */
}

/*
 * ybuf: two decoupled modes, each an AR(2) resonance at fs driven by its own white noise and
 * scaled to unit variance (the AR(2)'s stationary variance), summed, plus white sensor noise:
 * an ARMA(4, 4) at any subsampling, the model of mgw_pair.h.
 */
static void make_pair_signal(void)
{
    mgw_real th1[2], th2[2], gain[2];
    mgw_real x1[2] = {MGW_C(0.0), MGW_C(0.0)}, x2[2] = {MGW_C(0.0), MGW_C(0.0)};
    uint32_t seed = 12345u, i, k;

    for (k = 0u; k < 2u; ++k) {
        const mgw_real w = MGW_C(2.0) * MGW_PI * pair_freq[k];
        const mgw_real a = MGW_EXP(-pair_zeta[k] * w / PAIR_FS);
        const mgw_real wd = w * MGW_SQRT(MGW_C(1.0) - pair_zeta[k] * pair_zeta[k]);
        mgw_real var;
        th1[k] = MGW_C(2.0) * a * MGW_COS(wd / PAIR_FS);
        th2[k] = -a * a;
        /* stationary variance of the AR(2) per unit excitation variance */
        var = (MGW_C(1.0) - th2[k]) / ((MGW_C(1.0) + th2[k]) *
                                       ((MGW_C(1.0) - th2[k]) * (MGW_C(1.0) - th2[k]) -
                                        th1[k] * th1[k]));
        gain[k] = MGW_C(1.0) / MGW_SQRT(var);
    }
    for (i = 0u; i < PAIR_SAMPLES; ++i) {
        mgw_real y = MGW_C(0.0);
        for (k = 0u; k < 2u; ++k) {
            const mgw_real x = th1[k] * x1[k] + th2[k] * x2[k] + gain[k] * lcg_white(&seed);
            x2[k] = x1[k];
            x1[k] = x;
            y += x;
        }
        ybuf[i] = y + PAIR_NOISE * lcg_white(&seed);
    }
}

static int init_pair(void)
{
    mgw_pair_config cfg;
    int rc;
    mgw_pair_config_default(&cfg, PAIR_FS, pair_freq[0], pair_freq[1]);
    rc = mgw_pair_init(&pair, &cfg);
    if (rc != MGW_OK) {
        emit_error("pair", "init", rc);
    }
    return rc;
}

/* The pair: per-sample calls, then (from a fresh estimator) the whole block in one call. */
static int run_pair(void)
{
    rpt_line l;
    uint32_t calls, k;
    const mgw_pair_estimate *e;

    make_pair_signal();
    if (init_pair() != MGW_OK) {
        icount_mark();
        icount_mark();
        return 1;
    }
    rpt_begin(&l, "CASE");
    rpt_str(&l, "pair");
    rpt_str(&l, "mgw_pair_process");
    rpt_u32(&l, pair.decim);
    rpt_str(&l, "-");
    semihost_write0(rpt_end(&l));
    rpt_begin(&l, "SIGNAL");
    rpt_str(&l, "pair");
    rpt_u32(&l, PAIR_SAMPLES);
    rpt_real(&l, PAIR_FS);
    for (k = 0u; k < 2u; ++k) {
        rpt_real(&l, pair_freq[k]);
        rpt_real(&l, pair_zeta[k]);
    }
    semihost_write0(rpt_end(&l));

    calls = icount_feed_pair(PAIR_SAMPLES, 1u, pair.decim);
    icount_mark();
    rpt_begin(&l, "SAMPLES");
    rpt_str(&l, "pair");
    rpt_u32(&l, calls);
    rpt_u32(&l, seen.estimates);
    rpt_u32(&l, 0u);
    rpt_u32(&l, seen.unexpected);
    semihost_write0(rpt_end(&l));

    if (init_pair() != MGW_OK) {
        icount_mark();
        return 1;
    }
    if (mgw_pair_max_estimates(&pair, PAIR_SAMPLES) > ICOUNT_MAX_PAIR_EST) {
        icount_mark();
        emit_error("pair", "block-too-long", 0);
        return 1;
    }
    (void)icount_feed_pair(PAIR_SAMPLES, PAIR_SAMPLES, 0u);
    icount_mark();
    rpt_begin(&l, "BLOCK");
    rpt_str(&l, "pair");
    rpt_u32(&l, PAIR_SAMPLES);
    rpt_u32(&l, seen.estimates);
    rpt_u32(&l, 0u);
    semihost_write0(rpt_end(&l));
    if (seen.estimates == 0u) {
        emit_error("pair", "no-estimate", 0);
        return 1;
    }
    e = &pair_est[seen.estimates - 1u];
    rpt_begin(&l, "FIT");
    rpt_str(&l, "pair");
    for (k = 0u; k < 2u; ++k) {
        rpt_real(&l, e->freq_hz[k]);
        rpt_real(&l, e->damping[k]);
    }
    rpt_u32(&l, e->status[0]);
    rpt_u32(&l, e->status[1]);
    semihost_write0(rpt_end(&l));
    return seen.unexpected != 0u;
}

int main(void)
{
    rpt_line l;
    uint32_t i, failed = 0u;

    rpt_begin(&l, "ICOUNT");
    rpt_u32(&l, 2u);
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
    failed += (uint32_t)run_pair();
    rpt_begin(&l, "DONE");
    rpt_u32(&l, failed);
    semihost_write0(rpt_end(&l));
    return (int)failed;
}
