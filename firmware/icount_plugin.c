/**
 * @file icount_plugin.c
 * @brief QEMU TCG plugin: guest instructions executed per call of one function, exactly.
 *
 * Every translated instruction gets an execution callback (run before the instruction), so
 * the count is QEMU's own per-instruction count of what the guest executes, not an estimate.
 * A *region* is one call, delimited by addresses (guest virtual, Thumb bit clear):
 *
 *   entry=ADDR      first instruction of the measured function (repeatable). Executing it
 *                   outside a region opens one; it is counted.
 *   harness=LO:HI   the code the function is called from (repeatable; HI exclusive). The
 *                   first of its instructions executed inside a region, i.e. the return site,
 *                   closes the region and is not counted. So everything the function executes
 *                   (its callees, libm, memcpy) is in, and nothing of the caller's is.
 *   mark=ADDR       first instruction of a separator the harness calls between groups of
 *                   calls (outside a region).
 *   out=FILE        output: one line per region with its count, "mark" per separator,
 *                   "end <instructions executed in all>" at exit.
 *
 * Every instruction QEMU starts counts, including a Thumb IT-block instruction whose condition
 * fails (on an M4 that one is issued too). A region that would stay open at a separator
 * (the function never returned to the harness) is written as "open <count>".
 *
 * QEMU plugin API version 1 (as in QEMU 7.2). The few declarations needed are written out
 * below, matching QEMU's include/qemu/qemu-plugin.h, because Debian ships the plugin-enabled
 * qemu-system-arm but not that header. Build: cc -shared -fPIC, no library needed; run with
 * qemu-system-arm -plugin FILE.so,entry=...,harness=...,mark=...,out=...
 */
#include <inttypes.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* --- QEMU plugin API, version 1 (the part used here) ---------------------------------------- */

typedef uint64_t qemu_plugin_id_t;

typedef struct qemu_info_t {
    const char *target_name;
    struct {
        int min;
        int cur;
    } version;
    bool system_emulation;
    union {
        struct {
            int smp_vcpus;
            int max_vcpus;
        } system;
    } u;
} qemu_info_t;

struct qemu_plugin_tb;
struct qemu_plugin_insn;

enum qemu_plugin_cb_flags {
    QEMU_PLUGIN_CB_NO_REGS,
    QEMU_PLUGIN_CB_R_REGS,
    QEMU_PLUGIN_CB_RW_REGS
};

typedef void (*qemu_plugin_udata_cb_t)(qemu_plugin_id_t id, void *userdata);
typedef void (*qemu_plugin_vcpu_udata_cb_t)(unsigned int vcpu_index, void *userdata);
typedef void (*qemu_plugin_vcpu_tb_trans_cb_t)(qemu_plugin_id_t id, struct qemu_plugin_tb *tb);

void qemu_plugin_register_vcpu_tb_trans_cb(qemu_plugin_id_t id, qemu_plugin_vcpu_tb_trans_cb_t cb);
void qemu_plugin_register_vcpu_insn_exec_cb(struct qemu_plugin_insn *insn,
                                            qemu_plugin_vcpu_udata_cb_t cb,
                                            enum qemu_plugin_cb_flags flags, void *userdata);
size_t qemu_plugin_tb_n_insns(const struct qemu_plugin_tb *tb);
struct qemu_plugin_insn *qemu_plugin_tb_get_insn(const struct qemu_plugin_tb *tb, size_t idx);
uint64_t qemu_plugin_insn_vaddr(const struct qemu_plugin_insn *insn);
void qemu_plugin_register_atexit_cb(qemu_plugin_id_t id, qemu_plugin_udata_cb_t cb, void *userdata);

#define QEMU_PLUGIN_EXPORT __attribute__((visibility("default")))

QEMU_PLUGIN_EXPORT extern int qemu_plugin_version;
QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info, int argc,
                                           char **argv);

/* --- the counter ---------------------------------------------------------------------------- */

QEMU_PLUGIN_EXPORT int qemu_plugin_version = 1;

#define MAX_ADDRS 8u

/* What an instruction is to the counter: passed as the callback's user data. */
enum { K_BODY = 1, K_ENTRY, K_HARNESS, K_MARK };

static uint64_t entries[MAX_ADDRS], marks[MAX_ADDRS];
static uint64_t harness_lo[MAX_ADDRS], harness_hi[MAX_ADDRS];
static unsigned n_entries, n_marks, n_harness;

static FILE *out;
static bool active;       /* inside a region */
static uint64_t count;    /* instructions of the open region */
static uint64_t executed; /* all instructions */

/* The user data carries a small integer, not a pointer to anything. */
static void *kind_ptr(int kind)
{
    return (void *)(uintptr_t)kind;
}

static void on_insn(unsigned int vcpu_index, void *userdata)
{
    const int kind = (int)(uintptr_t)userdata;
    (void)vcpu_index; /* the board has one core */
    ++executed;
    switch (kind) {
    case K_ENTRY:
        if (!active) {
            active = true;
            count = 0u;
        }
        ++count;
        break;
    case K_HARNESS:
        if (active) {
            fprintf(out, "%" PRIu64 "\n", count);
            active = false;
        }
        break;
    case K_MARK:
        if (active) {
            fprintf(out, "open %" PRIu64 "\n", count);
            active = false;
        }
        fputs("mark\n", out);
        break;
    default:
        if (active) {
            ++count;
        }
        break;
    }
}

static bool listed(const uint64_t *list, unsigned n, uint64_t a)
{
    unsigned i;
    for (i = 0u; i < n; ++i) {
        if (list[i] == a) {
            return true;
        }
    }
    return false;
}

static int classify(uint64_t a)
{
    unsigned i;
    if (listed(entries, n_entries, a)) {
        return K_ENTRY;
    }
    if (listed(marks, n_marks, a)) {
        return K_MARK;
    }
    for (i = 0u; i < n_harness; ++i) {
        if (a >= harness_lo[i] && a < harness_hi[i]) {
            return K_HARNESS;
        }
    }
    return K_BODY;
}

static void on_translate(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    const size_t n = qemu_plugin_tb_n_insns(tb);
    size_t i;
    (void)id;
    for (i = 0u; i < n; ++i) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        qemu_plugin_register_vcpu_insn_exec_cb(insn, on_insn, QEMU_PLUGIN_CB_NO_REGS,
                                               kind_ptr(classify(qemu_plugin_insn_vaddr(insn))));
    }
}

static void on_exit_cb(qemu_plugin_id_t id, void *userdata)
{
    (void)id;
    (void)userdata;
    if (active) {
        fprintf(out, "open %" PRIu64 "\n", count);
    }
    fprintf(out, "end %" PRIu64 "\n", executed);
    fclose(out);
    out = NULL;
}

/* "0x..." or decimal; false on anything else. */
static bool parse_addr(const char *s, uint64_t *v)
{
    char *end;
    if (*s == '\0') {
        return false;
    }
    *v = (uint64_t)strtoull(s, &end, 0) & ~(uint64_t)1u; /* a Thumb symbol's bit 0 */
    return *end == '\0';
}

static bool add_addr(uint64_t *list, unsigned *n, const char *s)
{
    return *n < MAX_ADDRS && parse_addr(s, &list[(*n)++]);
}

static bool add_range(const char *s)
{
    char lo[32];
    const char *colon = strchr(s, ':');
    size_t len = (colon != NULL) ? (size_t)(colon - s) : 0u;
    if (colon == NULL || len == 0u || len >= sizeof lo || n_harness >= MAX_ADDRS) {
        return false;
    }
    memcpy(lo, s, len);
    lo[len] = '\0';
    if (!parse_addr(lo, &harness_lo[n_harness]) || !parse_addr(colon + 1, &harness_hi[n_harness]) ||
        harness_lo[n_harness] >= harness_hi[n_harness]) {
        return false;
    }
    ++n_harness;
    return true;
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info, int argc,
                                           char **argv)
{
    const char *path = NULL;
    int i;
    (void)info;
    for (i = 0; i < argc; ++i) {
        const char *a = argv[i];
        bool ok;
        if (strncmp(a, "entry=", 6u) == 0) {
            ok = add_addr(entries, &n_entries, a + 6);
        } else if (strncmp(a, "mark=", 5u) == 0) {
            ok = add_addr(marks, &n_marks, a + 5);
        } else if (strncmp(a, "harness=", 8u) == 0) {
            ok = add_range(a + 8);
        } else if (strncmp(a, "out=", 4u) == 0) {
            path = a + 4;
            ok = *path != '\0';
        } else {
            ok = false;
        }
        if (!ok) {
            fprintf(stderr, "icount plugin: bad or too many arguments: %s\n", a);
            return -1;
        }
    }
    if (n_entries == 0u || n_harness == 0u || path == NULL) {
        fprintf(stderr, "icount plugin: needs entry=, harness= and out=\n");
        return -1;
    }
    out = fopen(path, "w");
    if (out == NULL) {
        fprintf(stderr, "icount plugin: cannot write %s\n", path);
        return -1;
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_translate);
    qemu_plugin_register_atexit_cb(id, on_exit_cb, NULL);
    return 0;
}
