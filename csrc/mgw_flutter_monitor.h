/**
 * @file mgw_flutter_monitor.h
 * @brief The flutter monitor of a flight test, live: test points from the airspeed and a mode
 *        pair's estimates, and after each one the predicted flutter speed of two methods.
 *
 * A test point is a dwell at constant airspeed lasting at least cfg.dwell_s: a run of airspeed
 * samples each within max(steady_fraction * v0, steady_abs) of the run's first one (v0). It is
 * taken when the dwell ends (the first airspeed sample outside that band, or the end of the
 * stream): its airspeed is the mean of the run's samples, its modes each pair mode's last valid
 * estimate with a time in the dwell's second half [start + (end - start) / 2, end]. A dwell
 * where a mode has none is skipped (counted).
 *
 * After each test point, one update per method, using the test points so far only:
 *  - zw (Zimmerman-Weissenburger): the pair's margin F (mgw_flutter_margin) against dynamic
 *    pressure q = density v^2 / 2, extrapolated to F = 0 (mgw_flutter_extrapolate, from three
 *    points with a defined margin); the speed is sqrt(2 q / density);
 *  - damping: each mode's damping against airspeed, extrapolated to 0 (from three points); the
 *    lower predicted speed of the two modes, and its mode's damping in the margin fields (when
 *    neither predicts: the less damped mode's).
 * Levels (margin and speeds of the update): warning when the margin is not defined (the pair is
 * unstable), its 3-sigma lower bound margin - 3 sigma is <= 0, or the predicted speed's lower
 * bound is within MGW_MONITOR_WARNING_FRACTION of the test point's airspeed; advisory within
 * MGW_MONITOR_ADVISORY_FRACTION; else none.
 *
 * Sensors. With cfg.sensors = S > 1 each mode is estimated from S sensors (e.g. a leading-
 * and a trailing-edge accelerometer, each tracked on its own): the estimates come per (mode,
 * sensor), mgw_flutter_monitor_estimate_sensor, and a test point's mode is, of its sensors'
 * candidates (each as above), the one with the smallest damping variance (the margin's and
 * the damping fit's largest term): the better-placed sensor for each mode, with its own
 * covariance (no assumption on how the sensors' errors correlate). A test point waits for
 * every sensor of both modes; a mode with no candidate from any sensor skips it.
 *
 * Order of the inputs. Each mode's estimates come in time order, the airspeed samples in time
 * order, and the two streams may be interleaved in any way within bounds: a dwell's end is
 * only known at the next airspeed sample; a mode whose estimates have gone beyond the end by
 * then takes its last valid estimate up to the end from its MGW_MONITOR_HISTORY most recent
 * ones; for the others the test point waits (pending) until they have an estimate later than
 * the end. So the airspeed may lead the estimates by up to one dwell (a filter's delay, on a
 * bus) and lag them by up to MGW_MONITOR_HISTORY valid estimates, and the test point is the
 * same as in a time-ordered merge. An airspeed lagging further makes a test point take the
 * oldest estimate it has, after its dwell's end (counted: late).
 *
 * Capacity: the last MGW_MONITOR_MAX_POINTS test points; an older one is dropped from the fits
 * when a new one comes (counted).
 *
 * Lifecycle (caller-owned state; no heap, no stdio, no clock: times are the stream's, s):
 *
 *     mgw_flutter_monitor mon; mgw_flutter_monitor_config cfg;
 *     mgw_flutter_monitor_config_default(&cfg);
 *     mgw_flutter_monitor_init(&mon, &cfg);
 *     per estimate row of pair mode j (0 or 1):  mgw_flutter_monitor_estimate(&mon, j, t, est)
 *                                                (est NULL: a row without a valid estimate)
 *     per airspeed sample:                       mgw_flutter_monitor_airspeed(&mon, t, v)
 *     end of stream (t_end: the last row's time): mgw_flutter_monitor_finish(&mon, t_end)
 *     after each call: mon.n_out updates in mon.out (0, or one per method, or, from finish,
 *     up to two test points' worth).
 */
#ifndef MGW_FLUTTER_MONITOR_H
#define MGW_FLUTTER_MONITOR_H

#include <stdint.h>

#include "mgw_flutter.h"

/** @name Methods (mgw_flutter_monitor_config.methods bits; mgw_flutter_update.method values) */
/**@{*/
#define MGW_MONITOR_ZW 0u
#define MGW_MONITOR_DAMPING 1u
#define MGW_MONITOR_METHODS_ALL 3u /**< bit (1 << method) per method */
/**@}*/

/** @name Levels (mgw_flutter_update.level) */
/**@{*/
#define MGW_LEVEL_NONE 0u
#define MGW_LEVEL_ADVISORY 1u
#define MGW_LEVEL_WARNING 2u
/**@}*/

#define MGW_MONITOR_WARNING_FRACTION MGW_C(0.05)
#define MGW_MONITOR_ADVISORY_FRACTION MGW_C(0.10)
/** Test points the fits use at most (the newest ones). */
#define MGW_MONITOR_MAX_POINTS 32u
/** Valid estimates kept per mode: how far a mode's estimates may run ahead of the airspeed. */
#define MGW_MONITOR_HISTORY 8u
/** Sensors per mode a monitor takes at most (cfg.sensors). */
#define MGW_MONITOR_MAX_SENSORS 4u
/** Input streams: (mode, sensor) pairs, slot = mode + 2 sensor. */
#define MGW_MONITOR_SLOTS (2u * MGW_MONITOR_MAX_SENSORS)
/** Updates one call can make: two test points (finish), one per method each. */
#define MGW_MONITOR_MAX_OUT 4u

/** @name Return codes */
/**@{*/
#define MGW_MONITOR_OK 0
#define MGW_MONITOR_ERR_NULL -1
#define MGW_MONITOR_ERR_CONFIG -2
#define MGW_MONITOR_ERR_INPUT -3 /**< a time not finite or going back, an airspeed not finite
                                      or negative, a mode not 0 or 1, a sensor not below
                                      cfg.sensors: the input is ignored */
/**@}*/

/** Settings. */
typedef struct {
    mgw_real dwell_s;         /**< shortest dwell that makes a test point, s (> 0) */
    mgw_real density;         /**< air density, kg/m^3 (> 0) */
    mgw_real steady_fraction; /**< airspeed band of a dwell, a fraction of its first sample (>= 0) */
    mgw_real steady_abs;      /**< ... or this many m/s, whichever is larger (>= 0) */
    uint8_t methods;          /**< bits (1 << MGW_MONITOR_ZW), (1 << MGW_MONITOR_DAMPING); not 0 */
    uint8_t sensors;          /**< sensors each mode is estimated from, 1 .. MGW_MONITOR_MAX_SENSORS */
} mgw_flutter_monitor_config;

/** One update: a method's margin and prediction after a test point. NaN: no value. */
typedef struct {
    mgw_real time_s;       /**< the test point's time: its dwell's end */
    mgw_real airspeed;     /**< its airspeed, m/s */
    mgw_real margin;       /**< zw: F, (rad/s)^4; damping: the damping ratio; NaN if none */
    mgw_real margin_sigma; /**< its one-sigma uncertainty; NaN if none */
    mgw_real speed;        /**< predicted flutter speed, m/s; NaN if no prediction */
    mgw_real speed_lo;     /**< lower end of its 95 % interval; NaN if no prediction */
    mgw_real speed_hi;     /**< upper end; +inf when the band never reaches 0; NaN if none */
    uint32_t points;       /**< test points the update used */
    uint8_t method;        /**< MGW_MONITOR_ZW or MGW_MONITOR_DAMPING */
    uint8_t level;         /**< MGW_LEVEL_* */
} mgw_flutter_update;

/** A test point. */
typedef struct {
    mgw_real time_s, airspeed;
    mgw_flutter_mode modes[2];
} mgw_flutter_test_point;

/** Counters. */
typedef struct {
    uint32_t dwells;          /**< dwells long enough for a test point */
    uint32_t skipped;         /**< of which without a valid estimate of a mode in the second half */
    uint32_t points;          /**< test points taken */
    uint32_t dropped;         /**< older test points dropped from the fits (capacity) */
    uint32_t late;            /**< test points that took an estimate later than their dwell's end */
    uint32_t rejected;        /**< inputs refused (MGW_MONITOR_ERR_INPUT) */
} mgw_flutter_monitor_stats;

/** State (caller-owned; read-only for the caller). */
typedef struct {
    mgw_flutter_monitor_config cfg;
    mgw_flutter_test_point points[MGW_MONITOR_MAX_POINTS]; /**< a ring of the newest n_points */
    uint32_t n_points, first;
    /* the dwell in progress */
    mgw_real d_start, d_end, d_v0, d_vsum;
    uint32_t d_n;
    uint8_t in_dwell;
    /* a dwell that has ended, waiting for each mode's estimates up to its end */
    mgw_real p_start, p_end, p_v;
    uint8_t pending, p_done[MGW_MONITOR_SLOTS];
    mgw_flutter_mode p_cand[MGW_MONITOR_SLOTS];
    uint8_t p_has[MGW_MONITOR_SLOTS], p_late_s[MGW_MONITOR_SLOTS]; /* late: after the dwell's end */
    /* each (mode, sensor)'s last MGW_MONITOR_HISTORY valid estimates (a ring), its newest
       row's time */
    mgw_flutter_mode hist[MGW_MONITOR_SLOTS][MGW_MONITOR_HISTORY];
    mgw_real hist_t[MGW_MONITOR_SLOTS][MGW_MONITOR_HISTORY], row_t[MGW_MONITOR_SLOTS];
    uint32_t hist_next[MGW_MONITOR_SLOTS], n_hist[MGW_MONITOR_SLOTS];
    uint8_t has_row[MGW_MONITOR_SLOTS];
    mgw_real air_t;
    uint8_t has_air;
    mgw_flutter_update out[MGW_MONITOR_MAX_OUT];
    uint32_t n_out;
    mgw_flutter_monitor_stats stats;
} mgw_flutter_monitor;

/** @brief Default settings: 20 s dwells, sea-level density 1.225 kg/m^3, a band of 0.2 % or
 *         0.2 m/s, both methods, one sensor. */
void mgw_flutter_monitor_config_default(mgw_flutter_monitor_config *cfg);

/** @brief Start a monitor (no test point yet).
 *  @return MGW_MONITOR_OK, MGW_MONITOR_ERR_CONFIG, MGW_MONITOR_ERR_NULL */
int mgw_flutter_monitor_init(mgw_flutter_monitor *mon, const mgw_flutter_monitor_config *cfg);

/**
 * @brief One estimate row of pair mode @p which.
 * @param which 0 or 1: the first or second mode of the pair
 * @param time_s the row's time
 * @param est its estimate (f, zeta and their covariance), NULL for a row without a valid one
 * @return MGW_MONITOR_OK (then mon->n_out updates), MGW_MONITOR_ERR_INPUT, _ERR_NULL
 */
int mgw_flutter_monitor_estimate(mgw_flutter_monitor *mon, uint32_t which, mgw_real time_s,
                                 const mgw_flutter_mode *est);

/** @brief One estimate row of pair mode @p which from sensor @p sensor (below cfg.sensors);
 *         mgw_flutter_monitor_estimate is sensor 0. @return as mgw_flutter_monitor_estimate */
int mgw_flutter_monitor_estimate_sensor(mgw_flutter_monitor *mon, uint32_t which, uint32_t sensor,
                                        mgw_real time_s, const mgw_flutter_mode *est);

/** @brief One airspeed sample (m/s). @return as mgw_flutter_monitor_estimate */
int mgw_flutter_monitor_airspeed(mgw_flutter_monitor *mon, mgw_real time_s, mgw_real airspeed);

/** @brief End of the stream: the waiting test point, then the dwell in progress.
 *  @param t_end the stream's last time (a test point's time is at most this)
 *  @return MGW_MONITOR_OK (then mon->n_out updates), MGW_MONITOR_ERR_NULL */
int mgw_flutter_monitor_finish(mgw_flutter_monitor *mon, mgw_real t_end);

#endif /* MGW_FLUTTER_MONITOR_H */
