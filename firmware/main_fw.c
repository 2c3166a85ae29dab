/**
 * @file main_fw.c
 * @brief Firmware test image: track the embedded vectors, print by semihosting, exit status.
 *
 * The exit status (returned to startup.c, which passes it to the host) is the number of failed
 * cases; the host compares the printed estimates with its own builds of the kernel.
 */
#include "run_vectors.h"
#include "semihost.h"

#include <stddef.h>

static void emit(const char *line)
{
    semihost_write0(line);
}

int main(void)
{
    return (int)fw_run_vectors(emit, NULL);
}
