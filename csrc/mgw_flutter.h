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

#endif /* MGW_FLUTTER_H */
