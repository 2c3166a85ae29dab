/**
 * @file main_acquire_fw.c
 * @brief Acquisition test image: the gateway node's scan exchanges (run_acquire.c), printed by
 *        semihosting; exit status = exchanges that did not configure their modes.
 */
#include "run_acquire.h"
#include "semihost.h"

static void emit(const char *line)
{
    semihost_write0(line);
}

int main(void)
{
    return (int)fw_run_acquire(emit);
}
