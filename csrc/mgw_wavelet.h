/**
 * @file mgw_wavelet.h
 * @brief Complex Morlet (Gabor) wavelet filter: taps and a decimating FIR over an input ring.
 *
 * The wavelet is PyWavelets' ``cmorB-C`` with C = 1 and B = 2 (cycles / 2 pi)^2, so that the
 * Gaussian envelope has a standard deviation of ``cycles / (2 pi fw)`` seconds. At scale
 * s = fs / fw its samples are psi(k / s), k = -K..K, K = ceil(MGW_WAVELET_SUPPORT * sigma * fs).
 * The kernel keeps the real part (the AR(2) model is real; the imaginary part carries the same
 * poles), normalised to unit gain at fw. The taps are symmetric, so filtering and correlation
 * coincide; the filter output is delayed by K samples.
 */
#ifndef MGW_WAVELET_H
#define MGW_WAVELET_H

#include "mgw_config.h"

/** Taps of one wavelet filter. */
typedef struct {
    mgw_real taps[MGW_MAX_TAPS]; /**< real part of psi(k/s), unit gain at fw */
    uint32_t len;                /**< 2 * half + 1 */
    uint32_t half;               /**< K: filter delay in samples */
    mgw_real fw;                 /**< centre frequency, Hz */
} mgw_wavelet;

/** History of input samples shared by the filters of one mode (stored twice: windows are contiguous). */
typedef struct {
    mgw_real buf[2u * MGW_MAX_TAPS];
    uint32_t pos; /**< where the next sample goes, in [0, MGW_MAX_TAPS) */
} mgw_ring;

/**
 * @brief PyWavelets bandwidth parameter B of ``cmorB-1.0`` for a given number of cycles.
 * @param cycles number of carrier cycles per envelope standard deviation times 2 pi
 */
mgw_real mgw_wavelet_bandwidth(mgw_real cycles);

/**
 * @brief Half-length K of the taps for a centre frequency.
 * @param fs sampling rate, Hz
 * @param fw centre frequency, Hz
 * @param cycles wavelet cycles
 * @return K, or 0 if the arguments are not positive and finite
 */
uint32_t mgw_wavelet_half_length(mgw_real fs, mgw_real fw, mgw_real cycles);

/**
 * @brief Design the taps of the filter centred at @p fw.
 * @param w taps to fill (caller-owned)
 * @param fs sampling rate, Hz
 * @param fw centre frequency, Hz, inside (0, fs/2)
 * @param cycles wavelet cycles, > 0
 * @return MGW_OK, or MGW_ERR_FREQ / MGW_ERR_CYCLES / MGW_ERR_TAPS (too long for MGW_MAX_TAPS)
 */
int mgw_wavelet_design(mgw_wavelet *w, mgw_real fs, mgw_real fw, mgw_real cycles);

/** @brief Empty the input history (all zeros). */
void mgw_ring_reset(mgw_ring *r);

/**
 * @brief Append one input sample.
 * @param r input history
 * @param x the sample
 */
static inline void mgw_ring_push(mgw_ring *r, mgw_real x)
{
    r->buf[r->pos] = x;
    r->buf[r->pos + MGW_MAX_TAPS] = x;
    r->pos = (r->pos + 1u == MGW_MAX_TAPS) ? 0u : r->pos + 1u;
}

/**
 * @brief Filter output for the newest sample: the taps against the newest ``w->len`` inputs.
 * @param w taps
 * @param r input history
 */
mgw_real mgw_wavelet_apply(const mgw_wavelet *w, const mgw_ring *r);

#endif /* MGW_WAVELET_H */
