/**
 * @file mgw_separation.h
 * @brief Wavelet cycles for modes found together: enough that each mode's filter keeps the
 *        other lines out (gateway/separation.py states the rule; this is its implementation).
 *
 * A filter of n Morlet cycles centred on f passes a line at f + df with the power gain
 * exp(-(n df / f)^2) (its response is a Gaussian of standard deviation f / n, mgw_wavelet.c).
 * A mode at f of power P gets
 *
 *     n >= f / |f_j - f| sqrt(ln(P_j / (leak P)))   for every other line j with P_j > leak P,
 *
 * with MGW_SEPARATION_LEAK for modes (and lines that leak as modes do) and
 * MGW_SEPARATION_LINE_LEAK for harmonic lines (a sinusoid is what an AR(2) pole fits best), at
 * least the configuration's own cycles and at most MGW_SEPARATION_ROOM of the most that
 * mgw_mode_init accepts at f (so that the filter still fits when retuned down that far).
 *
 * C99, no heap, no stdio, no state (the caller lends an mgw_mode for the fit checks).
 */
#ifndef MGW_SEPARATION_H
#define MGW_SEPARATION_H

#include "mgw_mode.h"

#define MGW_SEPARATION_LEAK MGW_C(0.01)
#define MGW_SEPARATION_LINE_LEAK MGW_C(0.001)
#define MGW_SEPARATION_ROOM MGW_C(0.8)
/** Bisection steps of mgw_separation_largest. */
#define MGW_SEPARATION_STEPS 30u

/** A spectral line: frequency (Hz) and power (any unit, the same for all lines). */
typedef struct {
    mgw_real freq_hz;
    mgw_real power;
} mgw_line;

/**
 * @brief Cycles a mode at @p f_hz of @p power needs to keep each of @p others below @p leak of
 *        its power (0 when none needs it; a line at f_hz itself is passed over).
 */
mgw_real mgw_separation_needed(mgw_real f_hz, mgw_real power, const mgw_line *others, uint32_t n,
                               mgw_real leak);

/**
 * @brief The most cycles, at most @p upto, with which mgw_mode_init accepts @p cfg (bisection
 *        from cfg->cycles: cfg->cycles itself when it does not fit).
 * @param scratch an mgw_mode the checks initialise (its contents are lost)
 */
mgw_real mgw_separation_largest(const mgw_mode_config *cfg, mgw_real upto, mgw_mode *scratch);

/**
 * @brief The cycles for a mode configured as @p cfg (cfg->f0 the mode's frequency) of @p power,
 *        with @p lines (modes, and lines that leak as modes) and @p harmonics (lines) around.
 * @param scratch an mgw_mode the checks initialise (its contents are lost)
 * @return the cycles (cfg->cycles when no line needs more); NaN for a NULL argument
 */
mgw_real mgw_separation_cycles(const mgw_mode_config *cfg, mgw_real power, const mgw_line *lines,
                               uint32_t n_lines, const mgw_line *harmonics, uint32_t n_harmonics,
                               mgw_mode *scratch);

#endif /* MGW_SEPARATION_H */
