/**
 * @file host_channel.c
 * @brief Host build of the channel test: the same driver and vectors, output on stdout.
 *
 * Built as float with refmath.c (the M4 image's byte-identical partner) and as double (bit
 * for bit the Python node's build, compare_channel.py).
 *
 * Usage: host_channel [sequence]   (default: every sequence of channel_vectors.h)
 * Exit status: 0 when every sequence ran and all output was written, 1 otherwise.
 */
#include "run_channel.h"

#include <stdio.h>

static void emit(const char *line)
{
    fputs(line, stdout);
}

int main(int argc, char **argv)
{
    uint32_t failed = fw_run_channel(emit, argc > 1 ? argv[1] : NULL);
    return (failed == 0u && fflush(stdout) == 0) ? 0 : 1;
}
