/**
 * @file mgw_mode.c
 * @brief Per-mode software part: estimator, modal parameters, adaptation and filter transition.
 */
#include "mgw_mode.h"

#include "mgw_wavelet.h"

#include <string.h>

void mgw_mode_config_default(mgw_mode_config *cfg, mgw_real fs, mgw_real f0)
{
    cfg->fs = fs;
    cfg->f0 = f0;
    cfg->cycles = MGW_C(3.0);
    cfg->memory_s = MGW_C(20.0);
    cfg->tolerance = MGW_C(0.02);
    cfg->min_retune_s = MGW_RETUNE_INTERVAL_MEMORIES * cfg->memory_s;
    cfg->samples_per_period = MGW_C(8.0);
    cfg->estimator = MGW_EST_RIV;
    cfg->adapt = 1;
    cfg->rescan = 1;
}

uint32_t mgw_mode_ma_order(const mgw_mode *m, mgw_real fw)
{
    uint32_t len = 2u * mgw_wavelet_half_length(m->cfg.fs, fw, m->cfg.cycles) + 1u;
    uint32_t d = m->decim;
    /* A(q) y_f = h * (plant MA(2) + A v): order len + 1 at fs; decimating by d multiplies by a
       polynomial of order 2 (d - 1): len + 2 d - 1 input samples, rounded up to decimated ones. */
    return (len + 2u * d - 1u + d - 1u) / d;
}

static int fits(const mgw_mode *m, mgw_real fw)
{
    uint32_t half = mgw_wavelet_half_length(m->cfg.fs, fw, m->cfg.cycles);
    return half > 0u && 2u * half + 1u <= MGW_MAX_TAPS &&
           mgw_ar2_history_needed(MGW_EST_RIV, mgw_mode_ma_order(m, fw)) <= MGW_MAX_HIST;
}

/* cos of the pole angle of a mode at f sampled every td: 1 at or below 0, -1 at or above the
   decimated Nyquist frequency (so that a band edge beyond either never excludes a guide). */
static mgw_real cos_at(mgw_real f, mgw_real td)
{
    if (!(f > MGW_C(0.0))) {
        return MGW_C(1.0);
    }
    if (!(f * td < MGW_C(0.5))) {
        return MGW_C(-1.0);
    }
    return MGW_COS(MGW_C(2.0) * MGW_PI * f * td);
}

/* The guide's values at the centre and at the edges of the tolerance and of the band. */
static void centre(mgw_mode *m)
{
    mgw_real fw = m->fw, td = m->td, tol = m->cfg.tolerance, band = MGW_C(0.5) / m->cfg.cycles;
    mgw_real a = MGW_C(2.0) * MGW_PI * fw * td;
    m->c_tol[0] = cos_at(fw * (MGW_C(1.0) + tol), td);
    m->c_tol[1] = cos_at(fw * (MGW_C(1.0) - tol), td);
    m->c_band[0] = cos_at(fw * (MGW_C(1.0) + band), td);
    m->c_band[1] = cos_at(fw * (MGW_C(1.0) - band), td);
    m->c_centre = MGW_COS(a);
    m->hz_per_cos = MGW_C(1.0) / (MGW_SIN(a) * MGW_C(2.0) * MGW_PI * td);
}

/* How far an estimate with forgetting factor lambda lags behind a linearly drifting mode, per
   Hz between the guides with lambda and short_lambda: the ratio of the mean ages of their
   weights, A / (A - As), A = lambda / (1 - lambda) (0 when a memory is too long to tell). */
static mgw_real lag_gain(mgw_real lambda, mgw_real short_lambda)
{
    mgw_real a, as;
    if (!(lambda < MGW_C(1.0)) || !(short_lambda < lambda)) {
        return MGW_C(0.0);
    }
    a = lambda / (MGW_C(1.0) - lambda);
    as = short_lambda / (MGW_C(1.0) - short_lambda);
    return a / (a - as);
}

/* Frequency of the pole angle whose cos is c. */
static mgw_real freq_of_cos(mgw_real c, mgw_real td)
{
    return MGW_ATAN2(MGW_SQRT(MGW_C(1.0) - c * c), c) / (MGW_C(2.0) * MGW_PI * td);
}

static void initial_theta(mgw_real f, mgw_real td, mgw_real theta[2])
{
    const mgw_real zeta = MGW_C(0.01);
    mgw_real w = MGW_C(2.0) * MGW_PI * f;
    mgw_real rad = MGW_EXP(-zeta * w * td);
    theta[0] = MGW_C(2.0) * rad * MGW_COS(w * MGW_SQRT(MGW_C(1.0) - zeta * zeta) * td);
    theta[1] = -rad * rad;
}

int mgw_mode_init(mgw_mode *m, const mgw_mode_config *cfg)
{
    mgw_real d, fd, lambda, theta0[2], lo;
    int rc;

    if (m == NULL || cfg == NULL) {
        return MGW_ERR_NULL;
    }
    if (!(cfg->fs > MGW_C(0.0)) || !isfinite(cfg->fs)) {
        return MGW_ERR_FS;
    }
    if (!(cfg->f0 > MGW_C(0.0)) || !(cfg->f0 < MGW_C(0.5) * cfg->fs)) {
        return MGW_ERR_FREQ;
    }
    if (!(cfg->cycles > MGW_C(0.0)) || !isfinite(cfg->cycles)) {
        return MGW_ERR_CYCLES;
    }
    if (!(cfg->tolerance > MGW_C(0.0)) || !(cfg->tolerance < MGW_C(1.0))) {
        return MGW_ERR_TOLERANCE;
    }
    if (!(cfg->min_retune_s >= MGW_C(0.0)) || !isfinite(cfg->min_retune_s)) {
        return MGW_ERR_INTERVAL;
    }
    if (!(cfg->samples_per_period >= MGW_SPP_MIN) || !(cfg->samples_per_period <= MGW_SPP_MAX)) {
        return MGW_ERR_SPP;
    }
    if (cfg->estimator != MGW_EST_RIV && cfg->estimator != MGW_EST_LS) {
        return MGW_ERR_ESTIMATOR;
    }
    memset(m, 0, sizeof *m);
    m->cfg = *cfg;
    d = MGW_FLOOR(cfg->fs / (cfg->samples_per_period * cfg->f0) + MGW_C(0.5));
    if (!(d < MGW_C(4294967296.0))) {
        return MGW_ERR_TAPS; /* D beyond 32 bits (inf included): no filter of it could fit */
    }
    m->decim = (d < MGW_C(1.0)) ? 1u : (uint32_t)d;
    m->td = (mgw_real)m->decim / cfg->fs;
    if (!(cfg->memory_s >= m->td) || !isfinite(cfg->memory_s)) {
        return MGW_ERR_MEMORY;
    }
    if (!fits(m, cfg->f0)) {
        return MGW_ERR_TAPS;
    }
    fd = cfg->fs / (mgw_real)m->decim;
    m->fw = cfg->f0;
    m->fw_max = fd / MGW_SPP_MIN;
    if (!(m->fw_max < MGW_C(0.49) * cfg->fs)) {
        m->fw_max = MGW_C(0.49) * cfg->fs;
    }
    if (m->fw_max < cfg->f0) {
        m->fw_max = cfg->f0;
    }
    /* Lowest centre frequency: enough decimated samples per period and a filter that fits. */
    lo = fd / MGW_SPP_MAX;
    if (lo > cfg->f0) {
        lo = cfg->f0;
    }
    while (!fits(m, lo) && lo < cfg->f0) {
        lo *= MGW_C(1.01);
    }
    m->fw_min = (lo < cfg->f0) ? lo : cfg->f0;
    lambda = MGW_EXP(-m->td / cfg->memory_s);
    m->lambda_steady = lambda;
    m->lambda_drift = MGW_EXP(-m->td / (MGW_DRIFT_MEMORY_FRACTION * cfg->memory_s));
    {
        mgw_real steps = MGW_CEIL(cfg->memory_s / m->td);
        m->memory_steps = (steps < MGW_C(4294967295.0)) ? (uint32_t)steps : 0xFFFFFFFFu;
    }
    m->drift_steps = 0u;
    initial_theta(cfg->f0, m->td, theta0);
    rc = mgw_ar2_init(&m->est, cfg->estimator, lambda, mgw_mode_ma_order(m, cfg->f0), theta0);
    if (rc != MGW_OK) {
        return rc;
    }
    {
        mgw_real steps = MGW_CEIL(cfg->min_retune_s / m->td);
        m->min_retune_steps = (steps < MGW_C(4294967295.0)) ? (uint32_t)steps : 0xFFFFFFFFu;
    }
    m->since_retune = 0u;
    {
        mgw_real steps = MGW_CEIL(MGW_REACQUIRE_PERSIST * cfg->memory_s / m->td);
        m->reacquire_steps = (steps < MGW_C(4294967295.0)) ? (uint32_t)steps : 0xFFFFFFFFu;
    }
    m->lambda_damping = MGW_EXP(-m->td / (MGW_DAMPING_MEMORIES * cfg->memory_s));
    m->lag_gain_steady = lag_gain(m->lambda_steady, m->est.short_lambda);
    m->lag_gain_drift = lag_gain(m->lambda_drift, m->est.short_lambda);
    m->lag = MGW_C(0.0);
    centre(m);
    return MGW_OK;
}

void mgw_mode_cancel_retune(mgw_mode *m)
{
    m->pending = 0;
    m->pcount = 0u;
    m->reacquiring = 0;
}

static void fill(const mgw_mode *m, const mgw_modal *mod, uint32_t status, mgw_estimate *out)
{
    out->freq_hz = mod->freq_hz;
    out->damping = mod->damping;
    out->freq_sigma_hz = mod->freq_sigma_hz;
    out->damping_sigma = mod->damping_sigma;
    out->wavelet_freq_hz = m->fw;
    out->status = status;
}

/* The estimate when no fresh one exists: the last valid one, or the filter centre. */
static void fill_held(const mgw_mode *m, uint32_t status, mgw_estimate *out)
{
    mgw_modal none;
    if (m->have_last) {
        fill(m, &m->last, status | MGW_ST_HELD, out);
        return;
    }
    none.freq_hz = m->fw;
    none.damping = MGW_C(0.0);
    none.freq_sigma_hz = m->fw;
    none.damping_sigma = MGW_C(1.0);
    fill(m, &none, status | MGW_ST_HELD, out);
}

/* The noise floor's square: the frequency's efficient variance over the estimator's span
   W1^2 / W2 decimated samples, zeta f / (2 pi Td) W2 / W1^2, from the mean damping (with its
   prior while the mean is young). Only a guide outside its bounds asks for it. */
static mgw_real noise_floor2(const mgw_mode *m, const mgw_estimate *est)
{
    const mgw_ar2 *e = &m->est;
    mgw_real full = MGW_C(1.0) / (MGW_C(1.0) - m->lambda_damping);
    mgw_real zeta = (m->zeta_sum + MGW_DAMPING_PRIOR * (full - m->zeta_w)) / full;
    zeta = MGW_FABS(zeta);
    if (zeta < MGW_DAMPING_MIN) {
        zeta = MGW_DAMPING_MIN;
    }
    return zeta * est->freq_hz * e->w2 / (MGW_C(2.0) * MGW_PI * e->w1 * e->w1 * m->td);
}

/* The decision of mgw_config.h's "Adaptation": a re-acquisition when the short guide has
   stayed outside the band, else a retune when the guide is outside the tolerance, each by
   enough noise floors. */
static int maybe_start_retune(mgw_mode *m, const mgw_estimate *est, uint32_t *status)
{
    const mgw_ar2 *e = &m->est;
    mgw_real drift, target = MGW_C(0.0);
    int found = 0, reacquire = 0;

    if (!m->cfg.adapt || m->pending || (*status & MGW_ST_INVALID_MASK) != 0u) {
        return MGW_ACT_NONE;
    }
    if (e->guide_short_ok && !(m->c_band[0] <= e->guide_short && e->guide_short <= m->c_band[1])) {
        drift = (e->guide_short - m->c_centre) * m->hz_per_cos;
        if (drift * drift >
            MGW_REACQUIRE_K * MGW_REACQUIRE_K * MGW_GUIDE_SHORT_FACTOR * noise_floor2(m, est)) {
            if (m->outside < 0xFFFFFFFFu) {
                ++m->outside;
            }
            if (m->outside >= m->reacquire_steps) {
                target = freq_of_cos(e->guide_short, m->td);
                found = reacquire = 1;
            }
        } else {
            m->outside = 0u;
        }
    } else {
        m->outside = 0u;
    }
    if (!found && m->since_retune >= m->min_retune_steps && e->guide_ok) {
        if (!(m->c_tol[0] <= e->guide && e->guide <= m->c_tol[1])) {
            mgw_real k = (m->follow_ups > 0u) ? MGW_FOLLOW_UP_K : MGW_RETUNE_FLOOR_K;
            mgw_real moved = est->freq_hz - m->fw;
            drift = (e->guide - m->c_centre) * m->hz_per_cos;
            /* the estimate must have moved half the tolerance the same way (drift is in cos,
               which falls as the frequency rises), and the filter moves by the smaller of the
               two steps: a neighbouring mode leaking into the filter pulls the guide, not RIV */
            if (drift * drift > k * k * noise_floor2(m, est) &&
                MGW_FABS(moved) > MGW_C(0.5) * m->cfg.tolerance * m->fw &&
                (moved > MGW_C(0.0)) == (drift < MGW_C(0.0))) {
                target = freq_of_cos(e->guide, m->td);
                if (MGW_FABS(moved) < MGW_FABS(target - m->fw)) {
                    target = est->freq_hz;
                }
                found = 1;
            }
        } else {
            m->follow_ups = 0u;
        }
    }
    if (!found) {
        return MGW_ACT_NONE;
    }
    if (target < m->fw_min) {
        target = m->fw_min;
        *status |= MGW_ST_CLAMPED;
    } else if (target > m->fw_max) {
        target = m->fw_max;
        *status |= MGW_ST_CLAMPED;
    }
    if (!(MGW_FABS(target - m->fw) > MGW_C(0.5) * m->cfg.tolerance * m->fw)) {
        return MGW_ACT_NONE;
    }
    m->pending = 1;
    m->reacquiring = reacquire;
    m->fw_pending = target;
    m->q_pending = mgw_mode_ma_order(m, target);
    m->pcount = 0u;
    return MGW_ACT_START;
}

void mgw_mode_reject_reacquisition(mgw_mode *m)
{
    mgw_mode_cancel_retune(m);
    m->outside = 0u;
}

/* The swap once the pending filter's outputs are in phist: they become the estimator's
   history, and the statistics carry on (a re-acquisition keeps only a little of them). */
static void finish_retune(mgw_mode *m)
{
    mgw_ar2_set_history(&m->est, m->phist, m->pcount, m->q_pending);
    m->fw = m->fw_pending;
    centre(m);
    if (m->reacquiring) {
        mgw_ar2_discount(&m->est, MGW_REACQUIRE_KEEP * m->cfg.memory_s / m->td);
        m->follow_ups = MGW_FOLLOW_UPS;
    } else if (m->follow_ups > 0u) {
        --m->follow_ups;
    }
    mgw_mode_cancel_retune(m);
    m->since_retune = 0u;
    m->drift_steps = m->memory_steps;
    ++m->retunes;
}

int mgw_mode_retune_now(mgw_mode *m, const mgw_real *hist, uint32_t n)
{
    uint32_t i;
    if (!m->pending || m->pcount != 0u || n != mgw_ar2_history_needed(m->cfg.estimator, m->q_pending)) {
        return MGW_ERR_FREQ;
    }
    for (i = 0u; i < n; ++i) {
        m->phist[i] = hist[i];
    }
    m->pcount = n;
    finish_retune(m);
    m->carry |= MGW_ST_RETUNED;
    return MGW_OK;
}

int mgw_mode_retarget(mgw_mode *m, mgw_real fw)
{
    if (!m->pending || m->pcount != 0u || !(fw >= m->fw_min) || !(fw <= m->fw_max)) {
        return MGW_ERR_FREQ;
    }
    m->fw_pending = fw;
    m->q_pending = mgw_mode_ma_order(m, fw);
    return MGW_OK;
}

int mgw_mode_update(mgw_mode *m, mgw_real y, mgw_real y_pending, int has_pending,
                    mgw_estimate *out)
{
    uint32_t status = m->carry, st;
    int action = MGW_ACT_NONE;
    mgw_modal mod;
    mgw_real gain;

    m->carry = 0u;
    if (m->since_retune < 0xFFFFFFFFu) {
        ++m->since_retune;
    }
    if (!isfinite(y) || MGW_FABS(y) > MGW_HUGE) {
        fill_held(m, status | MGW_ST_BAD_INPUT, out);
        return MGW_ACT_NONE;
    }
    /* A shorter memory for one memory after each retune: the mode is drifting. */
    m->est.lambda = (m->drift_steps > 0u) ? m->lambda_drift : m->lambda_steady;
    gain = (m->drift_steps > 0u) ? m->lag_gain_drift : m->lag_gain_steady;
    if (m->drift_steps > 0u) {
        --m->drift_steps;
    }
    st = mgw_ar2_update(&m->est, y);
    status |= st;
    /* The lag: the short guide's lead over the long one (Hz, linearised at the centre, where
       the frequency falls as the cos rises), scaled by the ratio of ages, smoothed over the
       short guide's memory. */
    if (m->est.guide_ok && m->est.guide_short_ok) {
        mgw_real ls = m->est.short_lambda;
        mgw_real b = gain * (m->est.guide - m->est.guide_short) * m->hz_per_cos;
        m->lag = ls * m->lag + (MGW_C(1.0) - ls) * b;
    }
    if (m->pending && has_pending) {
        if (!isfinite(y_pending) || MGW_FABS(y_pending) > MGW_HUGE) {
            mgw_mode_cancel_retune(m);
            status |= MGW_ST_BAD_INPUT;
        } else {
            m->phist[m->pcount++] = y_pending;
            status |= MGW_ST_RETUNING;
            if (m->pcount >= mgw_ar2_history_needed(m->cfg.estimator, m->q_pending)) {
                finish_retune(m);
                status |= MGW_ST_RETUNED;
                action = MGW_ACT_SWAP;
            }
        }
    }
    if (m->est.lambda < MGW_C(1.0) &&
        m->est.w1 * (MGW_C(1.0) - m->est.lambda) < MGW_WARMUP_FRACTION) {
        status |= MGW_ST_WARMUP;
    }
    if ((st & (MGW_ST_WARMUP | MGW_ST_NO_EXCITATION)) != 0u) {
        fill_held(m, status, out);
        return action;
    }
    st = mgw_modal_estimate(m->est.theta, m->est.cov, m->td, &mod);
    status |= st;
    if (st & MGW_ST_REAL_POLES) {
        fill_held(m, status, out);
        return action;
    }
    /* the frequency's bound: the variance's, widened where the lag exceeds it (mgw_config.h) */
    if (MGW_FABS(m->lag) > mod.freq_sigma_hz) {
        mod.freq_sigma_hz =
            MGW_LAG_ONSET * MGW_FABS(m->lag) - (MGW_LAG_ONSET - MGW_C(1.0)) * mod.freq_sigma_hz;
    }
    fill(m, &mod, status, out);
    if ((status & MGW_ST_WARMUP) == 0u) {
        m->last = mod;
        m->have_last = 1;
        if ((status & MGW_ST_INVALID_MASK) == 0u) {
            m->zeta_sum = m->lambda_damping * m->zeta_sum + mod.damping;
            m->zeta_w = m->lambda_damping * m->zeta_w + MGW_C(1.0);
        }
    }
    if (action == MGW_ACT_NONE) {
        action = maybe_start_retune(m, out, &out->status);
    }
    return action;
}
