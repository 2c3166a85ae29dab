/*
 * Reading a fuzzer's input bytes in order (fuzz_kernel.c, fuzz_pair.c): each take_* consumes
 * what it returns; past the end it returns 0 and consumes nothing.
 */
#ifndef FUZZ_INPUT_H
#define FUZZ_INPUT_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

static inline double take_double(const uint8_t **p, size_t *n)
{
    double v = 0.0;
    if (*n >= 8) {
        memcpy(&v, *p, 8);
        *p += 8;
        *n -= 8;
    }
    return v;
}

static inline uint8_t take_u8(const uint8_t **p, size_t *n)
{
    uint8_t v = 0;
    if (*n >= 1) {
        v = **p;
        *p += 1;
        *n -= 1;
    }
    return v;
}

static inline uint16_t take_u16(const uint8_t **p, size_t *n)
{
    uint16_t lo = take_u8(p, n);
    return (uint16_t)(lo | ((uint16_t)take_u8(p, n) << 8));
}

#endif /* FUZZ_INPUT_H */
