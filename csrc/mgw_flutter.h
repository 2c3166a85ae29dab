/**
 * @file mgw_flutter.h
 * @brief Flutter margin of a mode pair (Zimmerman & Weissenburger 1964) and its uncertainty.
 *
 * Each mode of the pair is written s = -beta +- i omega (beta = zeta omega_n the decay rate,
 * omega = omega_n sqrt(1 - zeta^2) the damped frequency, omega_n = 2 pi f). The pair's
 * characteristic polynomial is the product of the two modes' factors,
 *
 *     s^4 + A3 s^3 + A2 s^2 + A1 s + A0 = prod_i (s^2 + 2 beta_i s + beta_i^2 + omega_i^2),
 *
 * and the margin is its Routh test function
 *
 *     F = A1 A2 / A3 - (A1 / A3)^2 - A0,
 *
 * positive while the pair is stable, zero at flutter. Multiplied out it factorises as
 *
 *     F = beta1 beta2 [(beta1 + beta2)^2 + (omega1 - omega2)^2] [(beta1 + beta2)^2 + (omega1 + omega2)^2]
 *         / (beta1 + beta2)^2,
 *
 * which is what is computed: no cancellation of large terms near flutter, so it holds its
 * precision in float. F is in (rad/s)^4. It is defined while A3 = 2 (beta1 + beta2) > 0; the
 * Routh test then says: stable if and only if F > 0.
 *
 * The variance of F is the delta method over both modes' (f, zeta) covariances, with the
 * gradient in closed form (no difference steps); the two modes' estimates come from
 * different filters and are taken as independent (no cross-mode covariance).
 *
 * C99, no heap, no stdio, no state.
 */
#ifndef MGW_FLUTTER_H
#define MGW_FLUTTER_H

#include "mgw_config.h"

/** One mode of the pair: its estimate and the covariance of (f, zeta). */
typedef struct {
    mgw_real freq_hz; /**< natural frequency f, > 0 */
    mgw_real damping; /**< damping ratio zeta, |zeta| < 1 (negative: a growing mode) */
    mgw_real var_f;   /**< variance of f, Hz^2 (>= 0) */
    mgw_real cov_fz;  /**< covariance of f and zeta, Hz (0 if not known) */
    mgw_real var_z;   /**< variance of zeta (>= 0) */
} mgw_flutter_mode;

/** @name Return codes */
/**@{*/
#define MGW_FLUTTER_OK 0
#define MGW_FLUTTER_UNDEFINED 1   /**< beta1 + beta2 <= 0: the pair is unstable, F is not defined */
#define MGW_FLUTTER_ERR_NULL -1
#define MGW_FLUTTER_ERR_INPUT -2  /**< f not finite and > 0, |zeta| >= 1, a negative or
                                       non-finite variance */
/**@}*/

/**
 * @brief The flutter margin F of modes @p a and @p b, and its one-sigma uncertainty.
 * @param a, b the two modes (either order: F is symmetric)
 * @param margin F, (rad/s)^4 (out; NaN unless MGW_FLUTTER_OK)
 * @param sigma its standard deviation (out, may be NULL; NaN unless MGW_FLUTTER_OK)
 * @return MGW_FLUTTER_OK, MGW_FLUTTER_UNDEFINED, MGW_FLUTTER_ERR_INPUT, MGW_FLUTTER_ERR_NULL
 */
int mgw_flutter_margin(const mgw_flutter_mode *a, const mgw_flutter_mode *b, mgw_real *margin,
                       mgw_real *sigma);

/** One test point of an extrapolation: x (dynamic pressure or airspeed), the measured y
 *  (margin or damping) and its standard deviation. */
typedef struct {
    mgw_real x;
    mgw_real y;
    mgw_real sigma; /**< > 0 */
} mgw_flutter_point;

/** A prediction: where the fitted y(x) reaches 0 beyond the last test point, with the
 *  interval where the fit's 95 % band first reaches 0 (lo: its lower edge; hi: its upper). */
typedef struct {
    mgw_real root;   /**< x where the fitted y first reaches 0 beyond the last point */
    mgw_real lo, hi; /**< 95 % interval of root; hi = +inf when the upper band never reaches 0 */
    mgw_real c[3];   /**< y(x) = c0 + c1 u + c2 u^2 with u = (x - x_last) / x_span */
    mgw_real x_last, x_span;
    mgw_real chi2;   /**< weighted residual sum of squares; the covariance is scaled by
                          chi2 / (n - 3) when that exceeds 1 */
} mgw_flutter_prediction;

/** Test points an extrapolation accepts at most. */
#define MGW_FLUTTER_MAX_POINTS 256u
/** The two-sided 95 % normal quantile of the interval. */
#define MGW_FLUTTER_Z95 MGW_C(1.959963984540054)

/**
 * @brief Extrapolate y(x) to 0: a weighted (1 / sigma^2) least-squares quadratic through the
 *        test points, its first zero beyond the largest x, and the 95 % interval of that zero
 *        from the fit's band, y(x) -+ z95 s(x) (s from the parameter covariance). The
 *        Zimmerman-Weissenburger method fits the margin against dynamic pressure; the classical
 *        one fits a mode's damping against airspeed.
 * @param pts test points (any order; distinct x, at least 3 of them)
 * @param n number of points, 3 .. MGW_FLUTTER_MAX_POINTS
 * @param out the prediction (out; lo, root, hi NaN unless MGW_FLUTTER_OK)
 * @return MGW_FLUTTER_OK; MGW_FLUTTER_UNDEFINED when the fit does not reach 0 beyond the last
 *         point (no prediction), or the points are degenerate (fewer than 3 distinct x);
 *         MGW_FLUTTER_ERR_INPUT for n out of range or a non-finite value or sigma <= 0;
 *         MGW_FLUTTER_ERR_NULL
 */
int mgw_flutter_extrapolate(const mgw_flutter_point *pts, uint32_t n, mgw_flutter_prediction *out);

#endif /* MGW_FLUTTER_H */
