/**
 * @file mgw_flutter_monitor.c
 * @brief The live flutter monitor: test points, both methods' predictions, levels (see
 *        mgw_flutter_monitor.h).
 */
#include "mgw_flutter_monitor.h"

#include <math.h>
#include <stddef.h>

/** The smallest damping sigma a damping fit weighs a point with (a zero sigma has no weight). */
#define MIN_DAMPING_SIGMA MGW_C(1e-12)

void mgw_flutter_monitor_config_default(mgw_flutter_monitor_config *cfg)
{
    if (cfg == NULL) {
        return;
    }
    cfg->dwell_s = MGW_C(20.0);
    cfg->density = MGW_C(1.225);
    cfg->steady_fraction = MGW_C(0.002);
    cfg->steady_abs = MGW_C(0.2);
    cfg->methods = (uint8_t)((1u << MGW_MONITOR_ZW) | (1u << MGW_MONITOR_DAMPING));
    cfg->sensors = 1u;
}

/** The input streams in use: both modes of every sensor. */
static uint32_t n_slots(const mgw_flutter_monitor *mon)
{
    return 2u * mon->cfg.sensors;
}

static int all_done(const mgw_flutter_monitor *mon)
{
    uint32_t s;
    for (s = 0u; s < n_slots(mon); ++s) {
        if (!mon->p_done[s]) {
            return 0;
        }
    }
    return 1;
}

int mgw_flutter_monitor_init(mgw_flutter_monitor *mon, const mgw_flutter_monitor_config *cfg)
{
    size_t i;
    unsigned char *p;
    if (mon == NULL || cfg == NULL) {
        return MGW_MONITOR_ERR_NULL;
    }
    if (!(cfg->dwell_s > MGW_C(0.0)) || !isfinite(cfg->dwell_s) || !(cfg->density > MGW_C(0.0)) ||
        !isfinite(cfg->density) || !(cfg->steady_fraction >= MGW_C(0.0)) || !isfinite(cfg->steady_fraction) ||
        !(cfg->steady_abs >= MGW_C(0.0)) || !isfinite(cfg->steady_abs) || cfg->methods == 0u ||
        (cfg->methods & ~MGW_MONITOR_METHODS_ALL) != 0u || cfg->sensors < 1u ||
        cfg->sensors > MGW_MONITOR_MAX_SENSORS) {
        return MGW_MONITOR_ERR_CONFIG;
    }
    p = (unsigned char *)mon;
    for (i = 0u; i < sizeof *mon; ++i) {
        p[i] = 0u;
    }
    mon->cfg = *cfg;
    return MGW_MONITOR_OK;
}

static int mode_ok(const mgw_flutter_mode *m)
{
    return isfinite(m->freq_hz) && m->freq_hz > MGW_C(0.0) && isfinite(m->damping) &&
           MGW_FABS(m->damping) < MGW_C(1.0) && isfinite(m->var_f) && m->var_f >= MGW_C(0.0) &&
           isfinite(m->var_z) && m->var_z >= MGW_C(0.0) && isfinite(m->cov_fz);
}

static mgw_real speed_of(const mgw_flutter_monitor *mon, mgw_real q)
{
    return isfinite(q) ? MGW_SQRT(MGW_C(2.0) * q / mon->cfg.density) : (mgw_real)INFINITY;
}

static const mgw_flutter_test_point *point(const mgw_flutter_monitor *mon, uint32_t i)
{
    return &mon->points[(mon->first + i) % MGW_MONITOR_MAX_POINTS];
}

static uint8_t level_of(mgw_real airspeed, mgw_real value, mgw_real sigma, mgw_real lo)
{
    if (isnan(value) || (!isnan(sigma) && !(value - MGW_C(3.0) * sigma > MGW_C(0.0)))) {
        return MGW_LEVEL_WARNING;
    }
    if (!isnan(lo) && lo <= (MGW_C(1.0) + MGW_MONITOR_WARNING_FRACTION) * airspeed) {
        return MGW_LEVEL_WARNING;
    }
    if (!isnan(lo) && lo <= (MGW_C(1.0) + MGW_MONITOR_ADVISORY_FRACTION) * airspeed) {
        return MGW_LEVEL_ADVISORY;
    }
    return MGW_LEVEL_NONE;
}

static mgw_flutter_update *new_update(mgw_flutter_monitor *mon, const mgw_flutter_test_point *tp, uint8_t method)
{
    mgw_flutter_update *u = &mon->out[mon->n_out++];
    u->time_s = tp->time_s;
    u->airspeed = tp->airspeed;
    u->margin = u->margin_sigma = u->speed = u->speed_lo = u->speed_hi = (mgw_real)NAN;
    u->points = mon->n_points;
    u->method = method;
    return u;
}

/** zw: the margin of every test point against its dynamic pressure. */
static void update_zw(mgw_flutter_monitor *mon, const mgw_flutter_test_point *tp)
{
    mgw_flutter_point pts[MGW_MONITOR_MAX_POINTS];
    mgw_flutter_prediction pred;
    mgw_flutter_update *u = new_update(mon, tp, MGW_MONITOR_ZW);
    mgw_real value, sigma;
    uint32_t i, n = 0u;
    for (i = 0u; i < mon->n_points; ++i) {
        const mgw_flutter_test_point *p = point(mon, i);
        if (mgw_flutter_margin(&p->modes[0], &p->modes[1], &value, &sigma) == MGW_FLUTTER_OK &&
            sigma > MGW_C(0.0)) {
            pts[n].x = MGW_C(0.5) * mon->cfg.density * p->airspeed * p->airspeed;
            pts[n].y = value;
            pts[n].sigma = sigma;
            ++n;
        }
    }
    if (mgw_flutter_margin(&tp->modes[0], &tp->modes[1], &value, &sigma) == MGW_FLUTTER_OK) {
        u->margin = value;
        u->margin_sigma = sigma;
    }
    if (n >= 3u && mgw_flutter_extrapolate(pts, n, &pred) == MGW_FLUTTER_OK) {
        u->speed = speed_of(mon, pred.root);
        u->speed_lo = speed_of(mon, pred.lo);
        u->speed_hi = speed_of(mon, pred.hi);
    }
    u->level = level_of(tp->airspeed, u->margin, u->margin_sigma, u->speed_lo);
}

/** damping: each mode's damping against airspeed; the lower prediction. */
static void update_damping(mgw_flutter_monitor *mon, const mgw_flutter_test_point *tp)
{
    mgw_flutter_update *u = new_update(mon, tp, MGW_MONITOR_DAMPING);
    mgw_real root = (mgw_real)NAN, lo = (mgw_real)NAN, hi = (mgw_real)NAN;
    uint32_t chosen = tp->modes[1].damping < tp->modes[0].damping ? 1u : 0u;
    if (mon->n_points >= 3u) {
        mgw_flutter_point pts[MGW_MONITOR_MAX_POINTS];
        mgw_flutter_prediction pred;
        uint32_t i, j;
        int have = 0;
        for (j = 0u; j < 2u; ++j) {
            for (i = 0u; i < mon->n_points; ++i) {
                const mgw_flutter_test_point *p = point(mon, i);
                mgw_real s = MGW_SQRT(p->modes[j].var_z);
                pts[i].x = p->airspeed;
                pts[i].y = p->modes[j].damping;
                pts[i].sigma = s > MIN_DAMPING_SIGMA ? s : MIN_DAMPING_SIGMA;
            }
            if (mgw_flutter_extrapolate(pts, mon->n_points, &pred) == MGW_FLUTTER_OK &&
                (!have || pred.root < root)) {
                root = pred.root;
                lo = pred.lo;
                hi = pred.hi;
                chosen = j;
                have = 1;
            }
        }
    }
    u->margin = tp->modes[chosen].damping;
    u->margin_sigma = MGW_SQRT(tp->modes[chosen].var_z);
    u->speed = root;
    u->speed_lo = lo;
    u->speed_hi = hi;
    u->level = level_of(tp->airspeed, u->margin, u->margin_sigma, u->speed_lo);
}

/** Slot j's (a mode from a sensor) candidate for the waiting dwell: its last valid estimate
 *  up to the dwell's end (from its recent estimates; the oldest of them, late, if all are
 *  beyond the end). */
static void settle(mgw_flutter_monitor *mon, uint32_t j)
{
    mgw_real half = mon->p_start + MGW_C(0.5) * (mon->p_end - mon->p_start);
    uint32_t k, n = mon->n_hist[j];
    mon->p_done[j] = 1u;
    mon->p_has[j] = 0u;
    mon->p_late_s[j] = 0u;
    for (k = 0u; k < n; ++k) { /* newest first */
        uint32_t at = (mon->hist_next[j] + MGW_MONITOR_HISTORY - 1u - k) % MGW_MONITOR_HISTORY;
        if (mon->hist_t[j][at] <= mon->p_end || (k + 1u == n && n == MGW_MONITOR_HISTORY)) {
            mon->p_has[j] = (uint8_t)(mon->hist_t[j][at] >= half);
            mon->p_cand[j] = mon->hist[j][at];
            mon->p_late_s[j] = (uint8_t)(mon->p_has[j] && mon->hist_t[j][at] > mon->p_end);
            return;
        }
    }
}

/** The waiting dwell's test point (or its skip), at most at time t_end. */
static void take_pending(mgw_flutter_monitor *mon, mgw_real t_end)
{
    mgw_flutter_test_point *tp;
    int best[2] = {-1, -1};
    uint32_t s;
    mon->pending = 0u;
    for (s = 0u; s < n_slots(mon); ++s) {
        uint32_t j = s % 2u;
        if (!mon->p_done[s]) { /* no later row came: every row of the stream is in */
            settle(mon, s);
        }
        if (mon->p_has[s] && (best[j] < 0 || mon->p_cand[s].var_z < mon->p_cand[best[j]].var_z)) {
            best[j] = (int)s; /* of equal variances the lower sensor */
        }
    }
    if (best[0] < 0 || best[1] < 0) {
        ++mon->stats.skipped;
        return;
    }
    if (mon->n_points == MGW_MONITOR_MAX_POINTS) {
        mon->first = (mon->first + 1u) % MGW_MONITOR_MAX_POINTS;
        --mon->n_points;
        ++mon->stats.dropped;
    }
    tp = &mon->points[(mon->first + mon->n_points) % MGW_MONITOR_MAX_POINTS];
    ++mon->n_points;
    ++mon->stats.points;
    mon->stats.late += (uint32_t)(mon->p_late_s[best[0]] | mon->p_late_s[best[1]]); /* of the chosen */
    tp->time_s = mon->p_end < t_end ? mon->p_end : t_end;
    tp->airspeed = mon->p_v;
    tp->modes[0] = mon->p_cand[best[0]];
    tp->modes[1] = mon->p_cand[best[1]];
    if (mon->cfg.methods & (1u << MGW_MONITOR_ZW)) {
        update_zw(mon, tp);
    }
    if (mon->cfg.methods & (1u << MGW_MONITOR_DAMPING)) {
        update_damping(mon, tp);
    }
}

/** The dwell in progress has ended: wait for its estimates, if it was long enough. */
static void end_dwell(mgw_flutter_monitor *mon, mgw_real t_end)
{
    uint32_t j;
    mon->in_dwell = 0u;
    if (!(mon->d_end - mon->d_start >= mon->cfg.dwell_s)) {
        return;
    }
    if (mon->pending) { /* the previous one waited a whole dwell: take it as it is */
        take_pending(mon, t_end);
    }
    ++mon->stats.dwells;
    mon->pending = 1u;
    mon->p_start = mon->d_start;
    mon->p_end = mon->d_end;
    mon->p_v = mon->d_vsum / (mgw_real)mon->d_n;
    for (j = 0u; j < n_slots(mon); ++j) {
        mon->p_done[j] = 0u;
        if (mon->has_row[j] && mon->row_t[j] > mon->p_end) { /* every row up to the end is in */
            settle(mon, j);
        }
    }
    if (all_done(mon)) {
        take_pending(mon, t_end);
    }
}

int mgw_flutter_monitor_estimate(mgw_flutter_monitor *mon, uint32_t which, mgw_real time_s,
                                 const mgw_flutter_mode *est)
{
    return mgw_flutter_monitor_estimate_sensor(mon, which, 0u, time_s, est);
}

int mgw_flutter_monitor_estimate_sensor(mgw_flutter_monitor *mon, uint32_t mode, uint32_t sensor,
                                        mgw_real time_s, const mgw_flutter_mode *est)
{
    int rc = MGW_MONITOR_OK;
    uint32_t which = mode + 2u * sensor;
    if (mon == NULL) {
        return MGW_MONITOR_ERR_NULL;
    }
    mon->n_out = 0u;
    if (mode > 1u || sensor >= mon->cfg.sensors || !isfinite(time_s) ||
        (mon->has_row[which] && !(time_s > mon->row_t[which]))) {
        ++mon->stats.rejected;
        return MGW_MONITOR_ERR_INPUT;
    }
    if (est != NULL && !mode_ok(est)) {
        ++mon->stats.rejected;
        est = NULL;
        rc = MGW_MONITOR_ERR_INPUT;
    }
    if (mon->pending && !mon->p_done[which] && time_s > mon->p_end) {
        settle(mon, which);
    }
    mon->has_row[which] = 1u;
    mon->row_t[which] = time_s;
    if (est != NULL) {
        uint32_t at = mon->hist_next[which];
        mon->hist[which][at] = *est;
        mon->hist_t[which][at] = time_s;
        mon->hist_next[which] = (at + 1u) % MGW_MONITOR_HISTORY;
        mon->n_hist[which] += mon->n_hist[which] < MGW_MONITOR_HISTORY ? 1u : 0u;
    }
    if (mon->pending && all_done(mon)) {
        take_pending(mon, time_s);
    }
    return rc;
}

int mgw_flutter_monitor_airspeed(mgw_flutter_monitor *mon, mgw_real time_s, mgw_real airspeed)
{
    if (mon == NULL) {
        return MGW_MONITOR_ERR_NULL;
    }
    mon->n_out = 0u;
    if (!isfinite(time_s) || !isfinite(airspeed) || airspeed < MGW_C(0.0) ||
        (mon->has_air && !(time_s > mon->air_t))) {
        ++mon->stats.rejected;
        return MGW_MONITOR_ERR_INPUT;
    }
    mon->has_air = 1u;
    mon->air_t = time_s;
    if (mon->in_dwell) {
        mgw_real band = mon->cfg.steady_fraction * mon->d_v0;
        band = band > mon->cfg.steady_abs ? band : mon->cfg.steady_abs;
        if (MGW_FABS(airspeed - mon->d_v0) <= band) {
            mon->d_end = time_s;
            mon->d_vsum += airspeed;
            ++mon->d_n;
            return MGW_MONITOR_OK;
        }
        end_dwell(mon, (mgw_real)INFINITY);
    }
    mon->in_dwell = 1u;
    mon->d_start = mon->d_end = time_s;
    mon->d_v0 = mon->d_vsum = airspeed;
    mon->d_n = 1u;
    return MGW_MONITOR_OK;
}

int mgw_flutter_monitor_finish(mgw_flutter_monitor *mon, mgw_real t_end)
{
    if (mon == NULL) {
        return MGW_MONITOR_ERR_NULL;
    }
    mon->n_out = 0u;
    if (mon->pending) {
        take_pending(mon, t_end);
    }
    if (mon->in_dwell) {
        end_dwell(mon, t_end);
        if (mon->pending) {
            take_pending(mon, t_end);
        }
    }
    return MGW_MONITOR_OK;
}
