/**
 * @file mgw_wavelet.c
 * @brief Morlet taps and the decimating FIR dot product.
 */
#include "mgw_wavelet.h"

#include <string.h>

mgw_real mgw_wavelet_bandwidth(mgw_real cycles)
{
    mgw_real c = cycles / (MGW_C(2.0) * MGW_PI);
    return MGW_C(2.0) * c * c;
}

uint32_t mgw_wavelet_half_length(mgw_real fs, mgw_real fw, mgw_real cycles)
{
    mgw_real sigma, k;
    if (!(fs > MGW_C(0.0)) || !(fw > MGW_C(0.0)) || !(cycles > MGW_C(0.0)) || !isfinite(fs) ||
        !isfinite(fw) || !isfinite(cycles)) {
        return 0u;
    }
    sigma = cycles * fs / (MGW_C(2.0) * MGW_PI * fw); /* envelope std in samples */
    k = MGW_CEIL(MGW_WAVELET_SUPPORT * sigma);
    if (!(k < MGW_C(4294967295.0) / MGW_C(4.0))) {
        return 0xFFFFFFFFu / 4u;
    }
    return (k < MGW_C(1.0)) ? 1u : (uint32_t)k;
}

int mgw_wavelet_design(mgw_wavelet *w, mgw_real fs, mgw_real fw, mgw_real cycles)
{
    uint32_t half, i;
    mgw_real b, gain = MGW_C(0.0);

    if (w == NULL) {
        return MGW_ERR_NULL;
    }
    if (!(cycles > MGW_C(0.0)) || !isfinite(cycles)) {
        return MGW_ERR_CYCLES;
    }
    if (!(fs > MGW_C(0.0)) || !isfinite(fs)) {
        return MGW_ERR_FS;
    }
    if (!(fw > MGW_C(0.0)) || !(fw < MGW_C(0.5) * fs)) {
        return MGW_ERR_FREQ;
    }
    half = mgw_wavelet_half_length(fs, fw, cycles);
    if (half == 0u || 2u * half + 1u > MGW_MAX_TAPS) {
        return MGW_ERR_TAPS;
    }
    b = mgw_wavelet_bandwidth(cycles);
    /* psi(u) = exp(-u^2 / B) exp(2 pi i u) / sqrt(pi B), u = k / s = k fw / fs (C = 1). */
    for (i = 0u; i < 2u * half + 1u; ++i) {
        mgw_real u = ((mgw_real)i - (mgw_real)half) * fw / fs;
        mgw_real env = MGW_EXP(-u * u / b);
        mgw_real carrier = MGW_COS(MGW_C(2.0) * MGW_PI * u);
        w->taps[i] = env * carrier;
        gain += env * carrier * carrier; /* response at fw of the symmetric taps */
    }
    for (i = 0u; i < 2u * half + 1u; ++i) {
        w->taps[i] /= gain;
    }
    for (; i % MGW_FIR_LANES != 0u; ++i) {
        w->taps[i] = MGW_C(0.0);
    }
    w->len = 2u * half + 1u;
    w->half = half;
    w->fw = fw;
    return MGW_OK;
}

void mgw_ring_reset(mgw_ring *r)
{
    memset(r->buf, 0, sizeof r->buf);
    r->pos = 0u;
}

/* A host build may ask for AVX-512 and AVX2 clones of the FIR besides the baseline one, chosen
   at load time (GCC on x86-64 Linux only). The same C, the same bits: each partial sum is still
   one multiply and one add per tap, in the same order (no contraction under -std=c99); AVX-512
   holds the eight partial sums in one register, AVX2 in two. */
#if defined(MGW_FIR_CLONES) && defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && \
    defined(__linux__)
#define MGW_FIR_TARGETS __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define MGW_FIR_TARGETS
#endif

MGW_FIR_TARGETS mgw_real mgw_wavelet_apply_back(const mgw_wavelet *w, const mgw_ring *r,
                                                uint32_t back)
{
    /* The len samples that end back samples before the newest end just before pos - back in
       the upper copy: one contiguous window (back + len <= MGW_MAX_TAPS). The group of lanes
       that holds the last tap runs past the window's newest sample, into newer or older
       samples or the ring's zero tail: finite values against zero taps, which add +-0 and
       leave every partial sum as it was (a partial sum is never -0). */
    const mgw_real *x = r->buf + r->pos + MGW_MAX_TAPS - w->len - back;
    const mgw_real *h = w->taps, *const h_end = w->taps + w->len;
    mgw_real acc[MGW_FIR_LANES] = {MGW_C(0.0), MGW_C(0.0), MGW_C(0.0), MGW_C(0.0),
                                   MGW_C(0.0), MGW_C(0.0), MGW_C(0.0), MGW_C(0.0)};
    size_t t;

    for (; h < h_end; h += MGW_FIR_LANES, x += MGW_FIR_LANES) {
        for (t = 0u; t < MGW_FIR_LANES; ++t) {
            acc[t] += h[t] * x[t];
        }
    }
    return ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
}
