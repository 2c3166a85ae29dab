/**
 * @file main_channel_fw.c
 * @brief Firmware channel image: replay the embedded frame sequences into the gateway
 *        channels, print by semihosting, exit status = failed sequences.
 */
#include "run_channel.h"
#include "semihost.h"

#include <stddef.h>

static void emit(const char *line)
{
    semihost_write0(line);
}

int main(void)
{
    return (int)fw_run_channel(emit, NULL);
}
