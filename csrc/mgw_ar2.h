/**
 * @file mgw_ar2.h
 * @brief Recursive AR(2) estimation with exponential forgetting: instrumental variables or least squares.
 *
 * Model at the decimated rate: y[m] = th1 y[m-1] + th2 y[m-2] + e[m]. On a wavelet-filtered
 * output-only response e[m] is not white but a moving average of order q (the filter length
 * in decimated samples plus the decimation of the plant's own MA part), so least squares is
 * biased. Instrumental variables with z[m] = (y[m-q-1], y[m-q-2]) are uncorrelated with e[m]
 * and give consistent estimates.
 *
 * The recursion is kept in information form: R = sum w z phi^T and r = sum w z y are updated
 * per sample with forgetting factor lambda and th = R^{-1} r is solved in closed form (2 x 2).
 * This is the exponentially weighted least-squares / IV solution that the RLS recursion
 * propagates, without the covariance wind-up of the inverse form: an ill-conditioned R is
 * detected and the previous estimate held.
 *
 * Parameter covariance: RIV uses the sandwich R^{-1} Omega R^{-T}, where Omega is the long-run
 * covariance of the scores s = z e truncated at lag q (exact for an MA(q) residual);
 * LS uses the classical sigma^2 R^{-1}. Both are scaled by W2 / W1 (sums of the weights and of
 * their squares), which is exact for exponential forgetting during and after warm-up.
 *
 * Beside the estimate, two least-squares fits of the same samples guide the adaptation (see
 * mgw_config.h): one with the estimator's forgetting, one MGW_GUIDE_SHORT_FACTOR times faster.
 * Each gives the cosine of its pole angle (the frequency, damping aside) when it has a complex
 * pole pair.
 */
#ifndef MGW_AR2_H
#define MGW_AR2_H

#include "mgw_config.h"

/** State of one AR(2) estimator (caller-owned). */
typedef struct {
    int method;                       /**< MGW_EST_RIV or MGW_EST_LS */
    mgw_real lambda;                  /**< forgetting factor in (0, 1] */
    uint32_t q;                       /**< residual MA order: instrument lag q+1, HAC truncation q */
    mgw_real hist[MGW_MAX_HIST];      /**< previous filtered samples, ring, newest at hpos-1 */
    uint32_t hpos;                    /**< next write position in hist */
    uint32_t hcount;                  /**< number of valid entries in hist */
    mgw_real sring[MGW_MAX_HIST][2];  /**< previous scores z e, ring */
    uint32_t spos, scount;            /**< next write position and valid entries of sring */
    mgw_real R[4];                    /**< sum w z phi^T, row major */
    mgw_real r[2];                    /**< sum w z y */
    mgw_real yy;                      /**< sum w y^2 */
    mgw_real ee;                      /**< sum w e^2 */
    mgw_real g0[3];                   /**< sum w s s^T (11, 12, 22) */
    mgw_real g1[4];                   /**< sum w s u^T, u = sum of the q previous scores */
    mgw_real w1, w2;                  /**< sum of the weights and of their squares */
    mgw_real fast;                    /**< short-term power of y (memory / MGW_FAST_MEMORY_FACTOR) */
    mgw_real fast_lambda;             /**< its forgetting factor */
    mgw_real G[3];                    /**< guide: sum w phi phi^T (11, 12, 22) */
    mgw_real gr[2];                   /**< guide: sum w phi y */
    mgw_real Gs[3];                   /**< short guide: the same with short_lambda */
    mgw_real grs[2];
    mgw_real short_lambda;            /**< the short guide's forgetting factor */
    mgw_real guide;                   /**< cos of the guide's pole angle (when guide_ok) */
    mgw_real guide_short;             /**< cos of the short guide's pole angle (when guide_short_ok) */
    int guide_ok, guide_short_ok;
    mgw_real theta[2];                /**< (th1, th2) */
    mgw_real cov[3];                  /**< parameter covariance (11, 12, 22) */
    uint32_t updates;                 /**< regression updates since init or flush */
} mgw_ar2;

/**
 * @brief Initialise an estimator.
 * @param e state to initialise
 * @param method MGW_EST_RIV or MGW_EST_LS
 * @param lambda forgetting factor in (0, 1]
 * @param q residual MA order (instrument lag q + 1); q + 3 <= MGW_MAX_HIST
 * @param theta0 initial parameters (used until the first solvable update), may be NULL
 * @return MGW_OK, MGW_ERR_ESTIMATOR, MGW_ERR_MEMORY (lambda) or MGW_ERR_TAPS (q too large)
 */
int mgw_ar2_init(mgw_ar2 *e, int method, mgw_real lambda, uint32_t q, const mgw_real theta0[2]);

/**
 * @brief Samples of history one update needs (2 for LS, q + 3 for RIV).
 * @param method estimator
 * @param q residual MA order
 */
uint32_t mgw_ar2_history_needed(int method, uint32_t q);

/**
 * @brief Feed one filtered, decimated sample.
 * @param e estimator
 * @param y the sample (finite)
 * @return status bits: 0, MGW_ST_WARMUP (not enough history yet), MGW_ST_NO_EXCITATION
 *         (singular regression: theta held; or the short-term power fell below MGW_SILENCE_RATIO
 *         of the weighted power: the estimate would be stale), MGW_ST_COV_FALLBACK
 */
uint32_t mgw_ar2_update(mgw_ar2 *e, mgw_real y);

/**
 * @brief Replace the sample history (after a filter swap) and the MA order.
 * @param e estimator
 * @param hist samples, oldest first
 * @param n number of samples, <= MGW_MAX_HIST
 * @param q new residual MA order
 */
void mgw_ar2_set_history(mgw_ar2 *e, const mgw_real *hist, uint32_t n, uint32_t q);

/**
 * @brief Scale the statistics down to a total weight of @p keep samples (theta is unchanged;
 *        the short guide and the short-term power are left as they are).
 * @param e estimator
 * @param keep weight to keep, in samples (nothing happens if the statistics weigh less)
 */
void mgw_ar2_discount(mgw_ar2 *e, mgw_real keep);

/** @brief Sample @p k steps back in the history (k = 1 is the newest). */
static inline mgw_real mgw_ar2_past(const mgw_ar2 *e, uint32_t k)
{
    uint32_t i = (e->hpos + MGW_MAX_HIST - k) % MGW_MAX_HIST;
    return e->hist[i];
}

#endif /* MGW_AR2_H */
