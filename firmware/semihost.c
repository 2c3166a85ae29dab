/**
 * @file semihost.c
 * @brief ARM semihosting for Cortex-M (Thumb): BKPT 0xAB, operation in r0, argument in r1.
 *
 * Reference: Arm "Semihosting for AArch32 and AArch64", version 2.0.
 */
#include "semihost.h"

#include <stdint.h>

#define SYS_WRITE0 0x04u
#define SYS_EXIT 0x18u
#define SYS_EXIT_EXTENDED 0x20u
#define ADP_STOPPED_APPLICATION_EXIT 0x20026u /* normal end; the subcode is the exit status */
#define ADP_STOPPED_RUN_TIME_ERROR 0x20023u

static uint32_t semihost_call(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    /* "memory": the debugger reads the argument block and the string behind r1. */
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void semihost_write0(const char *s)
{
    (void)semihost_call(SYS_WRITE0, s);
}

void semihost_exit(int status)
{
    /* 32-bit SYS_EXIT takes the reason code itself and cannot carry a status; the extended
       call takes a block {reason, subcode} and QEMU exits with the subcode. */
    const uint32_t block[2] = {ADP_STOPPED_APPLICATION_EXIT, (uint32_t)status};
    (void)semihost_call(SYS_EXIT_EXTENDED, block);
    (void)semihost_call(SYS_EXIT, (const void *)(uintptr_t)(status == 0 ? ADP_STOPPED_APPLICATION_EXIT
                                                                         : ADP_STOPPED_RUN_TIME_ERROR));
    for (;;) {
        /* not reached under a debugger; park the core otherwise */
    }
}
