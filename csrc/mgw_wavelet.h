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

/** Partial sums of the FIR: tap j goes into sum j mod MGW_FIR_LANES (the numpy reference sums
    in the same order, so both give the same bits). */
#define MGW_FIR_LANES 8u

/** Taps of one wavelet filter. */
typedef struct {
    /** real part of psi(k/s), unit gain at fw; zero from len up to the next multiple of
        MGW_FIR_LANES, so that the FIR runs in whole groups of lanes */
    mgw_real taps[MGW_MAX_TAPS + MGW_FIR_LANES];
    uint32_t len;                /**< 2 * half + 1 */
    uint32_t half;               /**< K: filter delay in samples */
    mgw_real fw;                 /**< centre frequency, Hz */
} mgw_wavelet;

/** History of input samples shared by the filters of one mode (stored twice: windows are
    contiguous; the last MGW_FIR_LANES entries stay zero, read only against zero taps). */
typedef struct {
    mgw_real buf[2u * MGW_MAX_TAPS + MGW_FIR_LANES];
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
 * @brief Append a block of input samples; a non-finite sample goes in as zero.
 * @param r input history
 * @param x the samples
 * @param n number of samples
 * @return how many of them were not finite
 */
static inline uint32_t mgw_ring_append(mgw_ring *r, const mgw_real *x, uint32_t n)
{
    uint32_t bad = 0u, pos = r->pos, i;

    for (i = 0u; i < n; ++i) {
        mgw_real v = x[i];
        if (!isfinite(v)) {
            v = MGW_C(0.0);
            ++bad;
        }
        r->buf[pos] = v;
        r->buf[pos + MGW_MAX_TAPS] = v;
        pos = (pos + 1u == MGW_MAX_TAPS) ? 0u : pos + 1u;
    }
    r->pos = pos;
    return bad;
}

/**
 * @brief Filter output for an earlier sample: the taps against the ``w->len`` inputs that end
 *        ``back`` samples before the newest one.
 * @param w taps
 * @param r input history
 * @param back how many samples before the newest; back + w->len <= MGW_MAX_TAPS
 */
mgw_real mgw_wavelet_apply_back(const mgw_wavelet *w, const mgw_ring *r, uint32_t back);

/**
 * @brief Filter output for the newest sample: the taps against the newest ``w->len`` inputs.
 * @param w taps
 * @param r input history
 */
static inline mgw_real mgw_wavelet_apply(const mgw_wavelet *w, const mgw_ring *r)
{
    return mgw_wavelet_apply_back(w, r, 0u);
}

#endif /* MGW_WAVELET_H */
