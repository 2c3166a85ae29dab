/**
 * @file host_check.c
 * @brief Host build of the firmware test: the same driver and vectors, output on stdout.
 *
 * Built twice (double, and float with -DMGW_USE_FLOAT), normally with
 * -fsanitize=address,undefined -fno-sanitize-recover=all, so that any out-of-bounds access,
 * overflow or undefined conversion in the kernel aborts the run. Without sanitizers the same
 * program is what callgrind measures (instructions per input sample).
 *
 * Usage: host_check [case]   (default: every case of vectors.h)
 * Exit status: 0 when every case ran and all output was written, 1 otherwise.
 */
#include "run_vectors.h"

#include <stdio.h>

static void emit(const char *line)
{
    fputs(line, stdout);
}

int main(int argc, char **argv)
{
    uint32_t failed = fw_run_vectors(emit, argc > 1 ? argv[1] : NULL);
    return (failed == 0u && fflush(stdout) == 0) ? 0 : 1;
}
