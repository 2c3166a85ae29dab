/**
 * @file report.c
 * @brief printf-free line builder: words, decimal and hexadecimal numbers, real bit patterns.
 */
#include "report.h"

#include <string.h>

static void put(rpt_line *l, char c)
{
    if (l->len + 2u < RPT_LINE_MAX) { /* keep room for '\n' and NUL */
        l->buf[l->len++] = c;
    }
}

void rpt_begin(rpt_line *l, const char *tag)
{
    l->len = 0u;
    while (*tag != '\0') {
        put(l, *tag++);
    }
}

void rpt_str(rpt_line *l, const char *s)
{
    put(l, ' ');
    while (*s != '\0') {
        put(l, *s++);
    }
}

void rpt_u32(rpt_line *l, uint32_t v)
{
    char digits[10];
    unsigned n = 0u;
    do {
        digits[n++] = (char)('0' + (int)(v % 10u));
        v /= 10u;
    } while (v != 0u);
    put(l, ' ');
    while (n > 0u) {
        put(l, digits[--n]);
    }
}

void rpt_hex(rpt_line *l, uint64_t v, unsigned digits)
{
    static const char hex[] = "0123456789abcdef";
    unsigned i;
    if (digits < 1u || digits > 16u) {
        digits = 16u;
    }
    put(l, ' ');
    for (i = digits; i > 0u; --i) {
        put(l, hex[(v >> (4u * (i - 1u))) & 0xFu]);
    }
}

void rpt_bytes(rpt_line *l, const uint8_t *data, unsigned n)
{
    static const char hex[] = "0123456789abcdef";
    unsigned i;
    put(l, ' ');
    for (i = 0u; i < n; ++i) {
        put(l, hex[data[i] >> 4]);
        put(l, hex[data[i] & 0xFu]);
    }
}

/* An unsigned integer as wide as the real type, to carry its IEEE 754 bit pattern. */
#ifdef MGW_USE_FLOAT
typedef uint32_t rpt_bits;
#else
typedef uint64_t rpt_bits;
#endif
typedef char rpt_bits_size_check[(sizeof(rpt_bits) == sizeof(mgw_real)) ? 1 : -1];

void rpt_real(rpt_line *l, mgw_real v)
{
    rpt_bits bits;
    memcpy(&bits, &v, sizeof bits); /* the object representation, without type punning */
    rpt_hex(l, bits, (unsigned)(2u * sizeof bits));
}

const char *rpt_end(rpt_line *l)
{
    l->buf[l->len++] = '\n';
    l->buf[l->len] = '\0';
    return l->buf;
}
