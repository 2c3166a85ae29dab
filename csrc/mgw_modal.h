/**
 * @file mgw_modal.h
 * @brief Natural frequency and damping from AR(2) poles, and their covariance.
 *
 * The poles p of z^2 - th1 z - th2 map to s = ln(p) / Td: sigma = ln(-th2) / (2 Td),
 * omega_d = atan2(sqrt(-(th1^2 + 4 th2)), th1) / Td, omega_n = |s|, f = omega_n / 2 pi,
 * zeta = -sigma / omega_n (the closed form of the paper's equation 2). The covariance of
 * (f, zeta) is J P J^T. The paper takes J by central differences; the kernel uses the exact
 * derivatives they approximate, in closed form (one atan2 and one log per estimate instead of
 * five and three, and no step-size error: the float build's step had cost a few 1e-4).
 */
#ifndef MGW_MODAL_H
#define MGW_MODAL_H

#include "mgw_config.h"

/** Modal parameters of one AR(2) fit. */
typedef struct {
    mgw_real freq_hz;       /**< natural frequency */
    mgw_real damping;       /**< damping ratio */
    mgw_real freq_sigma_hz; /**< one standard deviation */
    mgw_real damping_sigma; /**< one standard deviation */
} mgw_modal;

/**
 * @brief Frequency and damping of the AR(2) poles.
 * @param theta (th1, th2)
 * @param td sampling period of the AR(2) model, s
 * @param freq_hz natural frequency (out)
 * @param damping damping ratio (out)
 * @return 0, MGW_ST_REAL_POLES (nothing written), or MGW_ST_UNSTABLE (written; damping < 0)
 */
uint32_t mgw_modal_from_theta(const mgw_real theta[2], mgw_real td, mgw_real *freq_hz,
                              mgw_real *damping);

/**
 * @brief Frequency, damping and their one-sigma uncertainties.
 * @param theta (th1, th2)
 * @param cov parameter covariance (11, 12, 22)
 * @param td sampling period of the AR(2) model, s
 * @param out result (written only when the return value has no MGW_ST_REAL_POLES)
 * @return status bits as mgw_modal_from_theta
 */
uint32_t mgw_modal_estimate(const mgw_real theta[2], const mgw_real cov[3], mgw_real td,
                            mgw_modal *out);

#endif /* MGW_MODAL_H */
