/**
 * @file mgw_mode.h
 * @brief One tracked mode, software part: estimator, modal parameters, bounds, adaptation.
 *
 * This is what the paper's Nios II processor runs: it consumes the wavelet filter's decimated
 * output (computed by the FPGA, by mgw_tracker on the host, or received over CAN) and decides
 * when the filter must be retuned. A retune never restarts the estimator: the poles of the AR(2)
 * model are the structure's, not the filter's. The new filter runs in parallel with the old one
 * until it has produced the history the estimator needs; then its history replaces the old one
 * and the statistics carry on (the paper's parallel-filter fix of the bound spikes).
 *
 * Calling sequence per decimated instant: mgw_mode_update(). When it returns MGW_ACT_START,
 * start a filter at mode.fw_pending and pass its outputs as @c y_pending (with
 * @c has_pending set) from the instant it produces them on; when it returns MGW_ACT_SWAP, the
 * pending filter is the active one. Behind a bus the new filter starts later than the request
 * (when the accelerator applies it): until then, call with @c has_pending = 0.
 */
#ifndef MGW_MODE_H
#define MGW_MODE_H

#include "mgw_ar2.h"
#include "mgw_modal.h"

/** Configuration of one tracked mode. */
typedef struct {
    mgw_real fs;                 /**< input sampling rate, Hz */
    mgw_real f0;                 /**< initial wavelet centre frequency, Hz, in (0, fs/2) */
    mgw_real cycles;             /**< wavelet bandwidth: cycles of the Morlet envelope */
    mgw_real memory_s;           /**< estimator memory: time constant of the forgetting, s */
    mgw_real tolerance;          /**< retune when |f - fw| > tolerance * fw, in (0, 1) */
    mgw_real min_retune_s;       /**< minimum time between two retunes, s (a re-acquisition
                                      does not wait for it) */
    mgw_real samples_per_period; /**< decimated samples per period at f0 */
    int estimator;               /**< MGW_EST_RIV (default) or MGW_EST_LS */
    int adapt;                   /**< nonzero: retune the filter as the mode drifts */
    int rescan;                  /**< nonzero: a re-acquisition scans the raw input where the caller
                                      holds it (mgw_tracker; mgw_rescan.h) */
} mgw_mode_config;

/** One estimate of one mode. */
typedef struct {
    uint64_t index;           /**< index of the newest input sample used (0-based) */
    mgw_real freq_hz;         /**< natural frequency */
    mgw_real damping;         /**< damping ratio (0.02 = 2 %) */
    mgw_real freq_sigma_hz;   /**< one standard deviation */
    mgw_real damping_sigma;   /**< one standard deviation */
    mgw_real wavelet_freq_hz; /**< centre frequency of the active filter */
    uint32_t status;          /**< MGW_ST_* bits */
} mgw_estimate;

/** @name Actions returned by mgw_mode_update */
/**@{*/
#define MGW_ACT_NONE 0  /**< nothing to do */
#define MGW_ACT_START 1 /**< start a filter at fw_pending; feed its output as y_pending */
#define MGW_ACT_SWAP 2  /**< the pending filter is now the active one */
/**@}*/

/** State of one tracked mode (caller-owned; no heap). */
typedef struct {
    mgw_mode_config cfg;
    uint32_t decim;           /**< decimation factor D, fixed at init */
    mgw_real td;              /**< decimated sampling period D / fs */
    mgw_real fw;              /**< active centre frequency */
    mgw_real fw_min, fw_max;  /**< retune range */
    mgw_ar2 est;              /**< AR(2) estimator */
    int pending;              /**< a new filter runs in parallel */
    mgw_real fw_pending;      /**< its centre frequency */
    uint32_t q_pending;       /**< its residual MA order */
    mgw_real phist[MGW_MAX_HIST]; /**< its outputs so far */
    uint32_t pcount;          /**< number of them */
    uint32_t since_retune;    /**< decimated steps since the last swap (saturating) */
    uint32_t min_retune_steps;
    uint32_t carry;           /**< status bits for the next estimate */
    mgw_modal last;           /**< last valid modal parameters */
    int have_last;
    uint32_t retunes;         /**< number of completed retunes */
    mgw_real lambda_steady;   /**< forgetting factor of the configured memory */
    mgw_real lambda_drift;    /**< the shorter memory's, used while the mode drifts */
    uint32_t memory_steps;    /**< decimated steps in one memory */
    uint32_t drift_steps;     /**< steps left with the shorter memory */
    /* adaptation (see mgw_config.h): the guide's values at the centre, at the tolerance's and
       the band's edges (cos of the pole angle), and Hz per unit of cos at the centre */
    mgw_real c_centre, c_tol[2], c_band[2], hz_per_cos;
    int reacquiring;          /**< the pending retune is a re-acquisition */
    uint32_t follow_ups;      /**< retunes left at MGW_FOLLOW_UP_K floors after a re-acquisition */
    uint32_t outside;         /**< consecutive estimates with the short guide outside the band */
    uint32_t reacquire_steps; /**< how many make a re-acquisition */
    mgw_real lambda_damping;  /**< forgetting of the damping's running mean */
    mgw_real zeta_sum, zeta_w; /**< its weighted sum and weight */
    /* the lag term of the frequency's bound (see mgw_config.h, "Bounds while drifting") */
    mgw_real lag_gain_steady; /**< lag per Hz between the two guides, configured memory */
    mgw_real lag_gain_drift;  /**< the same with the shorter memory */
    mgw_real lag;             /**< the estimate's lag behind the mode, Hz, smoothed */
} mgw_mode;

/**
 * @brief Fill a configuration with the defaults for a mode near @p f0 (min_retune_s is
 *        MGW_RETUNE_INTERVAL_MEMORIES of the default memory: set it again if memory_s changes).
 * @param cfg configuration (out)
 * @param fs sampling rate, Hz
 * @param f0 initial centre frequency, Hz
 */
void mgw_mode_config_default(mgw_mode_config *cfg, mgw_real fs, mgw_real f0);

/**
 * @brief Check a configuration and initialise a mode.
 * @param m state (caller-owned)
 * @param cfg configuration
 * @return MGW_OK or a negative MGW_ERR_* code naming the bad setting
 */
int mgw_mode_init(mgw_mode *m, const mgw_mode_config *cfg);

/**
 * @brief Residual MA order (instrument lag - 1) of the model on a filter centred at @p fw.
 * @param m mode (for fs, cycles and the decimation)
 * @param fw centre frequency, Hz
 */
uint32_t mgw_mode_ma_order(const mgw_mode *m, mgw_real fw);

/**
 * @brief Feed one decimated filter output.
 * @param m mode
 * @param y output of the active filter
 * @param y_pending output of the pending filter at the same instant
 * @param has_pending nonzero when @p y_pending is given (only during a retune)
 * @param out estimate (out; index is left to the caller)
 * @return MGW_ACT_NONE, MGW_ACT_START or MGW_ACT_SWAP
 */
int mgw_mode_update(mgw_mode *m, mgw_real y, mgw_real y_pending, int has_pending,
                    mgw_estimate *out);

/**
 * @brief Change the centre frequency of a requested retune before its filter has started
 *        (e.g. to the value the bus can carry).
 * @param m mode
 * @param fw new centre frequency, Hz
 * @return MGW_OK, or MGW_ERR_FREQ if no retune is waiting to start or fw is outside the range
 */
int mgw_mode_retarget(mgw_mode *m, mgw_real fw);

/** @brief Abandon a retune in progress (e.g. the pending filter could not be started). */
void mgw_mode_cancel_retune(mgw_mode *m);

/**
 * @brief Abandon a requested re-acquisition that a scan of the raw input found unneeded (the
 *        mode is still at the filter's centre); the short guide must then stay outside the
 *        band for another MGW_REACQUIRE_PERSIST memories before the next one.
 * @param m mode
 */
void mgw_mode_reject_reacquisition(mgw_mode *m);

/**
 * @brief Complete a requested retune at once with the pending filter's outputs at the last
 *        instants, computed by the caller from its raw input history (oldest first), instead
 *        of collecting them over the next instants: the same swap as mgw_mode_update's when
 *        the outputs are in. The next estimate carries MGW_ST_RETUNED.
 * @param m mode, with a retune requested and not yet started (pcount 0)
 * @param hist the pending filter's outputs at the last @p n decimated instants, oldest first
 * @param n mgw_ar2_history_needed() of the pending MA order
 * @return MGW_OK, or MGW_ERR_FREQ when no retune waits or @p n is not what it needs
 */
int mgw_mode_retune_now(mgw_mode *m, const mgw_real *hist, uint32_t n);

/** @brief Mark the next estimate with status bits (e.g. MGW_ST_BAD_INPUT). */
static inline void mgw_mode_flag(mgw_mode *m, uint32_t bits)
{
    m->carry |= bits;
}

#endif /* MGW_MODE_H */
