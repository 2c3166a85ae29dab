/**
 * @file report.h
 * @brief Text lines of the test output, built without printf (no stdio in the image).
 *
 * Every real is written as the hexadecimal bit pattern of the kernel's real type (8 digits in
 * the float build, 16 in the double build), so the host reads back the exact values and no
 * decimal formatting code is needed on the target. compare.py parses these lines; the format
 * of each line is documented in run_vectors.c.
 */
#ifndef FW_REPORT_H
#define FW_REPORT_H

#include "mgw_config.h"

/** Longest line, terminator included. */
#define RPT_LINE_MAX 192u

/** A line under construction (silently truncated at RPT_LINE_MAX - 2 characters). */
typedef struct {
    char buf[RPT_LINE_MAX];
    size_t len;
} rpt_line;

/** Start a line with a tag word. */
void rpt_begin(rpt_line *l, const char *tag);
/** Append a space and a word. */
void rpt_str(rpt_line *l, const char *s);
/** Append a space and an unsigned decimal number. */
void rpt_u32(rpt_line *l, uint32_t v);
/** Append a space and @p digits hexadecimal digits of @p v (1..16). */
void rpt_hex(rpt_line *l, uint64_t v, unsigned digits);
/** Append " " and @p n bytes as hex, two digits each, in order. */
void rpt_bytes(rpt_line *l, const uint8_t *data, unsigned n);
/** Append a space and the bit pattern of a real, in hex. */
void rpt_real(rpt_line *l, mgw_real v);
/** Terminate the line with '\n' and NUL; returns the text. */
const char *rpt_end(rpt_line *l);

#endif /* FW_REPORT_H */
