/**
 * @file mgw_pair.h
 * @brief Two close modes at once, one of them heavily damped: a recursive AR(4) fit by
 *        instrumental variables on the raw response, split into the two modes' AR(2) factors.
 *
 * Why: a wavelet filter narrow enough to keep a neighbour out is as long as a mode with
 * 10-20 % damping takes to decay, so the filtered AR(2) either mixes the filter's resonance
 * into the mode (least squares: damping far too low) or has instruments that arrive after the
 * mode has decayed (instrumental variables: sigmas of 100 percentage points). A flutter pair
 * (a flap mode at 15 % beside the pitch mode that goes unstable) is exactly that case. Here the
 * response is only subsampled, not filtered: a linear structure with two modes, driven by
 * broadband excitation and observed with white noise, is an ARMA(4, 4) at any sampling rate,
 * so the AR(4) part is identified consistently by instruments four decimated samples back
 * (beyond the MA order), which still carry the damped mode's correlation.
 *
 * Model at the decimated rate: y[m] = th1 y[m-1] + ... + th4 y[m-4] + e[m], e an MA(q);
 * instruments z[m] = (y[m-q-1], ..., y[m-q-K]), K >= 4 of them (default 12: an extended, over-
 * determined IV). Information form with exponential forgetting, as mgw_ar2: R = sum w z phi^T
 * (K x 4), r = sum w z y, th = (R^T R)^{-1} R^T r (Gauss-Jordan, partial pivoting); covariance
 * (W2/W1) A Omega A^T with A = (R^T R)^{-1} R^T, Omega the K scores' long-run covariance,
 * Omega_ab = sum_{|j| <= q} w_j gamma_j c_{j+b-a} / W1 (gamma the residual's and c the
 * response's weighted autocovariances: the scores z e of a Gaussian response whose instruments
 * lie beyond the residual's MA order), lag weights w_j = 1 - taper |j| / (q + 1) with taper
 * 0.25. Where the covariance is not positive definite (its small eigenvalues are differences
 * of nearly equal terms when sensor noise dominates), tapers 0.5, 0.75 and 1 (Bartlett's), and
 * then the scores' lag-0 sum alone (flagged MGW_ST_COV_FALLBACK: sigmas that are too large). (The scores' own truncated long-run sum, used before, was indefinite
 * at low signal-to-noise ratios, so the lag-0 sum gave sigmas 5-8 times too large there.) Why more instruments than parameters: with exactly four, the IV estimate has
 * no finite moments when the instruments are weak (a mode that decays within the lag), so its
 * spread does not shrink with the record: on the flutter wing 160 s gave no better flap mode
 * than 40 s. With twelve it does (about as 1/sqrt(T)), and at 40 s the pitch mode's frequency
 * spread is 3-4 times smaller.
 * The characteristic polynomial z^4 - th1 z^3 - th2 z^2 - th3 z - th4 is factored into two
 * quadratics z^2 + u z + v by Bairstow's iteration, warm-started from the previous factors; each
 * quadratic is one mode's AR(2) (th1 = -u, th2 = -v), whose frequency, damping and bounds come
 * from mgw_modal_estimate with the covariance of (u, v) obtained from that of th through the
 * inverse Jacobian of the factorisation. The modes are reported in increasing frequency.
 *
 * The input must hold the two modes and nothing else of consequence below the decimated
 * Nyquist frequency (fs / (2 D)): a third mode there would be folded into the fit.
 *
 * Lifecycle: mgw_pair_config_default(), edit, mgw_pair_init(), mgw_pair_process() on blocks of
 * any length. Caller-owned state, no heap.
 */
#ifndef MGW_PAIR_H
#define MGW_PAIR_H

#include "mgw_modal.h"

/** Longest residual MA order (instrument lag - 1). */
#define MGW_PAIR_MAX_LAG 16u
/** Most instruments (lagged samples) the fit uses. */
#define MGW_PAIR_MAX_INST 16u
/** History of decimated samples the estimator keeps (instruments reach q + K back). */
#define MGW_PAIR_HIST (MGW_PAIR_MAX_LAG + MGW_PAIR_MAX_INST + 1u)

/** Configuration of a pair. */
typedef struct {
    mgw_real fs;                 /**< input sampling rate, Hz */
    mgw_real f_lo;               /**< the lower mode's expected frequency, Hz (a start value) */
    mgw_real f_hi;               /**< the higher mode's, Hz; sets the decimation */
    mgw_real memory_s;           /**< forgetting time constant, s; +inf: none (a batch fit) */
    mgw_real samples_per_period; /**< decimated samples per period of f_hi (default 5) */
    uint32_t lag;                /**< residual MA order q (default 4: instruments from 5 back) */
    uint32_t instruments;        /**< instruments K, 4..MGW_PAIR_MAX_INST (default 12: 5..16 back) */
} mgw_pair_config;

/** One estimate of the pair (per decimated instant); index 0 is the lower-frequency mode. */
typedef struct {
    uint64_t index;            /**< input sample index of this instant */
    mgw_real freq_hz[2];       /**< natural frequencies */
    mgw_real damping[2];       /**< damping ratios */
    mgw_real freq_sigma_hz[2]; /**< one standard deviation */
    mgw_real damping_sigma[2]; /**< one standard deviation */
    uint32_t status[2];        /**< MGW_ST_* bits per mode */
} mgw_pair_estimate;

/** State of one pair estimator (caller-owned). */
typedef struct {
    mgw_pair_config cfg;
    uint32_t decim;                       /**< decimation factor D */
    uint32_t phase;                       /**< inputs since the last decimated instant */
    uint32_t carry;                       /**< status bits for the next estimate (bad input) */
    uint64_t index;                       /**< inputs consumed */
    mgw_real td;                          /**< D / fs */
    mgw_real lambda;                      /**< forgetting factor per decimated sample */
    mgw_real fast_lambda;                 /**< of the short-term power */
    mgw_real hist[MGW_PAIR_HIST];         /**< decimated samples, ring, newest at hpos - 1 */
    uint32_t hpos, hcount;
    mgw_real eres[MGW_PAIR_MAX_LAG];      /**< previous residuals, ring */
    uint32_t spos, scount;
    mgw_real R[MGW_PAIR_MAX_INST * 4u];   /**< sum w z phi^T, K x 4 row major */
    mgw_real r[MGW_PAIR_MAX_INST];        /**< sum w z y */
    mgw_real g0[MGW_PAIR_MAX_INST * MGW_PAIR_MAX_INST]; /**< sum w s s^T (scores s = z e), K x K */
    mgw_real ge[MGW_PAIR_MAX_LAG + 1u];   /**< sum w e[m] e[m-j], j = 0..q */
    mgw_real cy[MGW_PAIR_MAX_LAG + MGW_PAIR_MAX_INST]; /**< sum w y[m] y[m-l], l = 0..q+K-1 */
    mgw_real yy, w1, w2, fast;
    mgw_real theta[4];                    /**< AR(4) coefficients */
    mgw_real cov[16];                     /**< their covariance */
    mgw_real uv[4];                       /**< the factors (u1, v1, u2, v2) of the last fit */
    mgw_real uv0[4];                      /**< the factors of the start frequencies */
    mgw_modal last[2];                    /**< last valid modal parameters per mode */
    int have_last[2];
} mgw_pair;

/**
 * @brief Defaults: memory 20 s, 5 samples per period of f_hi, lag 4, 12 instruments.
 * @param cfg configuration to fill
 * @param fs sampling rate, Hz
 * @param f_lo lower mode, Hz
 * @param f_hi higher mode, Hz
 */
void mgw_pair_config_default(mgw_pair_config *cfg, mgw_real fs, mgw_real f_lo, mgw_real f_hi);

/**
 * @brief Initialise a pair estimator.
 * @param p state (caller-owned)
 * @param cfg configuration
 * @return MGW_OK; MGW_ERR_FS; MGW_ERR_FREQ (not 0 < f_lo < f_hi < fs/2, or f_lo at or above
 *         the decimated Nyquist frequency); MGW_ERR_SPP (samples_per_period outside
 *         [MGW_SPP_MIN, MGW_SPP_MAX]); MGW_ERR_MEMORY (memory shorter than a decimated sample,
 *         or NaN); MGW_ERR_TAPS (lag above MGW_PAIR_MAX_LAG, or instruments outside
 *         [4, MGW_PAIR_MAX_INST])
 */
int mgw_pair_init(mgw_pair *p, const mgw_pair_config *cfg);

/**
 * @brief Upper bound on the estimates that @p n more input samples produce.
 * @param p estimator
 * @param n number of input samples
 */
size_t mgw_pair_max_estimates(const mgw_pair *p, size_t n);

/**
 * @brief Process a block of raw input samples.
 *
 * A non-finite sample is replaced by zero and the next estimate is flagged MGW_ST_BAD_INPUT.
 * Processing stops before the sample whose estimate would not fit in @p out.
 *
 * @param p estimator
 * @param x input samples
 * @param n number of samples
 * @param out estimates (one per decimated instant)
 * @param cap capacity of @p out
 * @param consumed samples consumed (out), may be NULL
 * @return number of estimates written
 */
size_t mgw_pair_process(mgw_pair *p, const mgw_real *x, size_t n, mgw_pair_estimate *out,
                        size_t cap, size_t *consumed);

#endif /* MGW_PAIR_H */
