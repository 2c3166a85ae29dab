/**
 * @file main_monitor_fw.c
 * @brief Flutter monitor test image: the embedded events through mgw_flutter_monitor, every
 *        update printed by semihosting (compare_monitor.py checks them against the double
 *        build through the Python binding).
 *
 * Lines (reals as the bit pattern of mgw_real, report.h):
 *
 *     MONITOR <bits of mgw_real> <events>
 *     UPDATE <event index> <method> <level> <points> <time_s> <airspeed> <margin> <margin_sigma>
 *            <speed> <speed_lo> <speed_hi>
 *     DONE <test points> <skipped> <late> <rejected>
 *
 * The exit status is 0, or 1 when the monitor refused its settings or an event.
 */
#include "mgw_flutter_monitor.h"
#include "monitor_vectors.h"
#include "report.h"
#include "semihost.h"

static mgw_flutter_monitor mon;

static void print_updates(uint32_t event)
{
    uint32_t k;
    for (k = 0u; k < mon.n_out; ++k) {
        const mgw_flutter_update *u = &mon.out[k];
        rpt_line l;
        rpt_begin(&l, "UPDATE");
        rpt_u32(&l, event);
        rpt_u32(&l, u->method);
        rpt_u32(&l, u->level);
        rpt_u32(&l, u->points);
        rpt_real(&l, u->time_s);
        rpt_real(&l, u->airspeed);
        rpt_real(&l, u->margin);
        rpt_real(&l, u->margin_sigma);
        rpt_real(&l, u->speed);
        rpt_real(&l, u->speed_lo);
        rpt_real(&l, u->speed_hi);
        semihost_write0(rpt_end(&l));
    }
}

int main(void)
{
    mgw_flutter_monitor_config cfg;
    rpt_line l;
    uint32_t i;
    int failed = 0;
    mgw_flutter_monitor_config_default(&cfg);
    cfg.dwell_s = fw_mon_dwell_s;
    rpt_begin(&l, "MONITOR");
    rpt_u32(&l, (uint32_t)(8u * sizeof(mgw_real)));
    rpt_u32(&l, fw_mon_n_events);
    semihost_write0(rpt_end(&l));
    if (mgw_flutter_monitor_init(&mon, &cfg) != MGW_MONITOR_OK) {
        return 1;
    }
    for (i = 0u; i < fw_mon_n_events; ++i) {
        const fw_mon_event *e = &fw_mon_events[i];
        int rc;
        if (e->kind == FW_MON_AIRSPEED) {
            rc = mgw_flutter_monitor_airspeed(&mon, e->t, e->v);
        } else if (e->kind == FW_MON_FINISH) {
            rc = mgw_flutter_monitor_finish(&mon, e->t);
        } else {
            mgw_flutter_mode m;
            m.freq_hz = e->f;
            m.damping = e->z;
            m.var_f = e->var_f;
            m.var_z = e->var_z;
            m.cov_fz = MGW_C(0.0);
            rc = mgw_flutter_monitor_estimate(&mon, e->which, e->t, e->kind == FW_MON_ESTIMATE ? &m : (void *)0);
        }
        failed |= rc != MGW_MONITOR_OK;
        print_updates(i);
    }
    rpt_begin(&l, "DONE");
    rpt_u32(&l, mon.stats.points);
    rpt_u32(&l, mon.stats.skipped);
    rpt_u32(&l, mon.stats.late);
    rpt_u32(&l, mon.stats.rejected);
    semihost_write0(rpt_end(&l));
    return failed;
}
