/**
 * @file mgw_config.h
 * @brief Build-time configuration of the modal-gateway kernel: real type, limits, status bits.
 *
 * Define MGW_USE_FLOAT to build the kernel in single precision (firmware); the default is double.
 * MGW_MAX_TAPS and MGW_MAX_HIST bound the memory of one tracked mode (see csrc/README.md).
 */
#ifndef MGW_CONFIG_H
#define MGW_CONFIG_H

#include <stddef.h>
#include <stdint.h>
#include <math.h>

#ifdef MGW_USE_FLOAT
typedef float mgw_real;
#define MGW_SQRT sqrtf
#define MGW_LOG logf
#define MGW_EXP expf
#define MGW_COS cosf
#define MGW_SIN sinf
#define MGW_ATAN2 atan2f
#define MGW_FABS fabsf
#define MGW_CEIL ceilf
#define MGW_FLOOR floorf
#define MGW_POW powf
#define MGW_LOG2 log2f
/** |det R| below this fraction of ||R||_F^2 means "no usable excitation". */
#define MGW_SINGULAR_EPS ((mgw_real)1e-5)
/** Signal power below which the estimator state is flushed (keeps floats out of denormals). */
#define MGW_TINY ((mgw_real)1e-30)
/** Filtered samples larger than this are rejected (their fourth powers must stay finite). */
#define MGW_HUGE ((mgw_real)1e8)
#else
typedef double mgw_real;
#define MGW_SQRT sqrt
#define MGW_LOG log
#define MGW_EXP exp
#define MGW_COS cos
#define MGW_SIN sin
#define MGW_ATAN2 atan2
#define MGW_FABS fabs
#define MGW_CEIL ceil
#define MGW_FLOOR floor
#define MGW_POW pow
#define MGW_LOG2 log2
#define MGW_SINGULAR_EPS ((mgw_real)1e-10)
#define MGW_TINY ((mgw_real)1e-200)
#define MGW_HUGE ((mgw_real)1e60)
#endif

/** A literal in the kernel's real type. */
#define MGW_C(x) ((mgw_real)(x))
#define MGW_PI MGW_C(3.14159265358979323846)

/** Longest wavelet filter (taps) and input history per mode. */
#ifndef MGW_MAX_TAPS
#define MGW_MAX_TAPS 4096u
#endif

/** Longest history of decimated filter outputs (instrument lag + 3) per mode. */
#ifndef MGW_MAX_HIST
#define MGW_MAX_HIST 256u
#endif

/** Half-length of the wavelet taps in envelope standard deviations. */
#define MGW_WAVELET_SUPPORT MGW_C(3.0)

/** An estimate counts as warmed up once the forgetting window holds this fraction of its weight. */
#define MGW_WARMUP_FRACTION MGW_C(0.25)

/** Short-term signal power below this fraction of the estimator's weighted power means the
    excitation stopped (40 dB). */
#define MGW_SILENCE_RATIO MGW_C(1e-4)
/** The short-term power forgets this many times faster than the estimator. */
#define MGW_FAST_MEMORY_FACTOR MGW_C(8.0)

/** While the mode drifts (for one memory after each retune) the estimator's memory is this
    fraction of the configured one: it follows faster and settles back once the drift stops. */
#define MGW_DRIFT_MEMORY_FRACTION MGW_C(0.5)

/** @name Adaptation: when to retune (mgw_mode.c, maybe_start_retune)
 *
 * The decision is made on a least-squares AR(2) fit of the same filtered samples (the guide):
 * its frequency is light-tailed where RIV's has rare wild excursions at short memories, and
 * its damping bias does not matter here. A retune needs the guide outside the tolerance and
 * more than MGW_RETUNE_FLOOR_K noise floors from the centre, and the estimate moved from the
 * centre the same way by more than half the tolerance; the filter then moves by the smaller of
 * the two steps. A heavily damped neighbour leaking into the filter pulls the guide towards it,
 * not the estimate: on the guide alone a retune fed that pull and ran away towards the
 * neighbour. The floor is the frequency's
 * efficient standard deviation over the estimator's span, sqrt(zeta f / (2 pi T)), T =
 * W1^2 / W2 decimated periods (two memories once warmed up), zeta the mean damping. So a
 * stationary mode is not retuned by noise at any memory, and the rate follows the memory.
 * A mode that leaves the filter's band (a jump) is re-acquired at once: when a guide with a
 * MGW_GUIDE_SHORT_FACTOR times shorter memory stays outside the band (half the filter's
 * relative bandwidth, 1 / (2 cycles)) by more than MGW_REACQUIRE_K of its own floors for
 * MGW_REACQUIRE_PERSIST memories, the filter is retuned there without waiting for the minimum
 * interval, and at the swap the statistics keep only MGW_REACQUIRE_KEEP memories of weight,
 * so that the old filter's data stop holding the estimate back. The guides, fitted to a
 * filter centred elsewhere, are pulled towards its centre (the structure's response near the
 * old centre competes with the attenuated mode), so a retune to the guide lands part of the
 * way. Where the caller holds the raw input (mgw_tracker), a scan of it finds where the mode
 * went instead (MGW_RESCAN_*, below) and the new filter's history is computed from it, so that
 * the swap is at once; a scan that finds the mode at the centre cancels the re-acquisition.
 * Where it does not (mgw_mode fed by an accelerator), the filter goes to the guide. Either way up to
 * MGW_FOLLOW_UPS retunes after a re-acquisition need only MGW_FOLLOW_UP_K floors (the mode is
 * known to be moving), until the guide is found inside the tolerance. */
/**@{*/
#define MGW_GUIDE_SHORT_FACTOR MGW_C(4.0)
#define MGW_RETUNE_FLOOR_K MGW_C(7.0)
#define MGW_REACQUIRE_K MGW_C(7.0)
#define MGW_REACQUIRE_PERSIST MGW_C(0.125)
#define MGW_REACQUIRE_KEEP MGW_C(0.125)
#define MGW_FOLLOW_UPS 3u
#define MGW_FOLLOW_UP_K MGW_C(3.0)
/** The floor's damping: the mean of the valid estimates over this many memories, with the
    prior filling the part of the window that has no data yet, and at least the minimum. */
#define MGW_DAMPING_MEMORIES MGW_C(16.0)
#define MGW_DAMPING_PRIOR MGW_C(0.02)
#define MGW_DAMPING_MIN MGW_C(0.01)
/** Re-acquisition by a scan of the raw input (mgw_rescan.c; where the caller holds the raw
    samples, as mgw_tracker does): the filter is moved to the peak of the output power of
    filters centred every MGW_RESCAN_STEP (relative) from 1 / MGW_RESCAN_BACK below the
    guide's target to MGW_RESCAN_SPAN beyond it, away from the old centre, over the last
    MGW_RESCAN_MEMORIES memories, refined by a least-squares AR(2) fit of the outputs of a
    filter at that peak (kept within MGW_RESCAN_REFINE of it); the new filter's history is
    computed from the same raw samples, so the swap is at once. Where the filter at the old
    centre sees more power than the peak, the mode has not left: no re-acquisition. */
#define MGW_RESCAN_STEP MGW_C(0.02)
#define MGW_RESCAN_BACK MGW_C(0.97)
#define MGW_RESCAN_SPAN MGW_C(1.45)
#define MGW_RESCAN_MEMORIES MGW_C(0.5)
#define MGW_RESCAN_REFINE MGW_C(0.1)
/** Default minimum time between two retunes, in memories (mgw_mode_config_default). */
#define MGW_RETUNE_INTERVAL_MEMORIES MGW_C(0.5)
/**@}*/

/* Bounds while drifting (mgw_mode.c): an estimate with forgetting factor lambda lags a mode
 * that drifts at a constant rate by the rate times the mean age of its weights, A = lambda /
 * (1 - lambda) periods, which its covariance does not describe. The two guides' mean ages
 * differ (A and As, the short guide's), so their difference in frequency is the rate times
 * A - As, and the estimate's lag is that difference times A / (A - As) (4/3 at the configured
 * memory, 2 at the shorter one used while drifting). It is smoothed over the short guide's
 * memory. Where the lag exceeds the covariance's sigma, the frequency's sigma is
 * sigma + MGW_LAG_ONSET (|lag| - sigma): at a ramp's onset the difference of the guides, two
 * exponential averages, grows as the square of the time since the onset while the lag grows
 * linearly, so the lag read from them under-reads it for about a short guide's memory; the
 * allowance covers that onset (rig-ramp coverage 93.9 -> 95.5 %, held-out seeds 92.7 -> 95.1 %
 * and 96.2 -> 97.7 %). The smoothed difference of a stationary mode's guides is mostly under
 * the estimate's own sigma, so at rest the bound stays near the covariance's (on the rig at rest,
 * 4 seeds: median 1-7 % and mean 1-23 % above it at a 60 s memory, 5-15 % and 12-33 % at 6 s).
 * The damping's bound is left to its covariance. */
/** Slope of the frequency's sigma in the lag beyond the covariance's sigma (1: the larger of the two). */
#define MGW_LAG_ONSET MGW_C(2.0)

/** Decimated samples per period allowed after a retune (the decimation factor is fixed at init). */
#define MGW_SPP_MIN MGW_C(2.5)
#define MGW_SPP_MAX MGW_C(32.0)

/** @name Estimators */
/**@{*/
#define MGW_EST_RIV 0 /**< recursive instrumental variables: consistent on filtered output-only data */
#define MGW_EST_LS 1  /**< recursive least squares: the paper's estimator, biased damping */
/**@}*/

/** @name Status bits of an estimate */
/**@{*/
#define MGW_ST_WARMUP 0x0001u        /**< forgetting window not yet filled */
#define MGW_ST_NO_EXCITATION 0x0002u /**< regression singular or signal power nil: estimate held */
#define MGW_ST_REAL_POLES 0x0004u    /**< fitted AR(2) has real poles: no oscillatory mode, held */
#define MGW_ST_UNSTABLE 0x0008u      /**< fitted poles outside the unit circle: negative damping */
#define MGW_ST_RETUNING 0x0010u      /**< a new filter runs in parallel with the active one */
#define MGW_ST_RETUNED 0x0020u       /**< the new filter became active at this estimate */
#define MGW_ST_CLAMPED 0x0040u       /**< the requested centre frequency was clamped to the allowed range */
#define MGW_ST_BAD_INPUT 0x0080u     /**< a non-finite input was replaced by zero, or an out-of-range filter output skipped */
#define MGW_ST_HELD 0x0100u          /**< frequency and damping are the last valid ones, not new */
#define MGW_ST_COV_FALLBACK 0x0200u  /**< long-run score covariance not positive: lag-0 term used */
/** Any of these bits means the estimate is not a fresh, usable one. */
#define MGW_ST_INVALID_MASK                                                                        \
    (MGW_ST_WARMUP | MGW_ST_NO_EXCITATION | MGW_ST_REAL_POLES | MGW_ST_HELD | MGW_ST_BAD_INPUT)
/**@}*/

/** @name Error codes of the init functions */
/**@{*/
#define MGW_OK 0
#define MGW_ERR_NULL -1       /**< null pointer */
#define MGW_ERR_FS -2         /**< sampling rate not positive and finite */
#define MGW_ERR_FREQ -3       /**< centre frequency not inside (0, fs/2) */
#define MGW_ERR_CYCLES -4     /**< wavelet cycles not positive and finite */
#define MGW_ERR_MEMORY -5     /**< memory (seconds) not positive and finite, or shorter than a sample */
#define MGW_ERR_TOLERANCE -6  /**< adaptation tolerance not in (0, 1) */
#define MGW_ERR_TAPS -7       /**< wavelet longer than MGW_MAX_TAPS or history above MGW_MAX_HIST */
#define MGW_ERR_ESTIMATOR -8  /**< unknown estimator */
#define MGW_ERR_SPP -9        /**< samples per period not in [MGW_SPP_MIN, MGW_SPP_MAX] */
#define MGW_ERR_INTERVAL -10  /**< minimum retune interval negative or not finite */
/**@}*/

#endif /* MGW_CONFIG_H */
