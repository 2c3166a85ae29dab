/**
 * @file frames_m4_main.c
 * @brief Cortex-M4F test image of csrc/mgw_frames.c: prints one digest line per message kind
 * by semihosting ("digest <kind> <hex>"), for tests/test_c_frames.py to compare with the host
 * library built from the same sources. Linked with firmware/startup.c and firmware/semihost.c.
 */
#include <stdint.h>

#include "frames_vectors.h"
#include "semihost.h"

#ifndef FRAMES_N
#define FRAMES_N 2000u
#endif
#ifndef FRAMES_SEED
#define FRAMES_SEED 12345u
#endif

int main(void);

int main(void)
{
    static const char hex[] = "0123456789abcdef";
    char line[] = "digest 00 00000000\n";
    int kind;
    for (kind = 1; kind <= FRAMES_VECTOR_KINDS; kind++) {
        uint32_t d = frames_vector_digest(kind, FRAMES_N, FRAMES_SEED);
        int k;
        line[7] = (char)('0' + kind / 10);
        line[8] = (char)('0' + kind % 10);
        for (k = 0; k < 8; k++) {
            line[10 + k] = hex[(d >> (28 - 4 * k)) & 0xFu];
        }
        semihost_write0(line);
    }
    return 0;
}
