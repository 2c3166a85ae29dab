/**
 * @file host_acquire.c
 * @brief Host build of the acquisition test (run_acquire.c): the same driver and vectors, output
 *        on stdout; built as double, the reference of the M4 image (compare_scan.py --acquire).
 *
 * Exit status: 0 when every exchange configured its modes and all output was written.
 */
#include "run_acquire.h"

#include <stdio.h>

static void emit(const char *line)
{
    fputs(line, stdout);
}

int main(void)
{
    uint32_t failed = fw_run_acquire(emit);
    return (failed == 0u && fflush(stdout) == 0) ? 0 : 1;
}
