/**
 * @file run_acquire.c
 * @brief The gateway node's acquisition (mgw_gateway with cfg.acquire, mgw_scanner) on each
 *        recorded scan exchange of scan_vectors.h, every mode it configures and every frame
 *        it sends reported.
 *
 * Per exchange: a node of at most FW_ACQ_MAX_MODES modes, template mgw_mode_config_default at
 * fs / 4 with a 10 s memory (other settings the defaults), the separation rule on; its
 * scanner over the exchange's band (mgw_scanner_config_default, ScanId 0). The node starts at
 * tick 0 (the ScanRequest), then takes the exchange's ScanBin frames (packed on the host by
 * the Python Encoder, out of order, some twice, one corrupt), one every millisecond. The
 * node runs the pair estimator too, its pair the two strongest modes kept (cfg.pair_from_scan;
 * pair_cfg's defaults, at fs / 10 and fs / 5 until the scan is in), as modes n and n + 1.
 *
 * Output lines (reals as the bit pattern of mgw_real, report.h):
 *
 *     ACQ <bits of mgw_real> <exchanges>
 *     F <exchange> <can_id, hex> <data bytes, hex>     every frame the node sent
 *     MODE <exchange> <mode> <f0> <cycles>            the modes configured from the scan
 *     PAIR <exchange> <f_lo> <f_hi> <peak lo> <peak hi> the pair taken from it
 *     XCASE <exchange> <last return code + 100> <modes> <requests> <bins> <repeats> <rejected>
 *     DONE <failed exchanges>
 */
#include "run_acquire.h"

#include "mgw_gateway.h"
#include "report.h"
#include "scan_vectors.h"

#ifndef FW_ACQ_MAX_MODES
#define FW_ACQ_MAX_MODES 8u
#endif
#define FW_ACQ_BRIDGE 8u
#define FW_ACQ_ROWS MGW_GATEWAY_ROWS_PER_CALL(FW_ACQ_BRIDGE, FW_ACQ_MAX_MODES)
#define FW_ACQ_FRAMES MGW_GATEWAY_FRAMES_PER_CALL(FW_ACQ_BRIDGE, FW_ACQ_MAX_MODES)
#define FW_ACQ_PEAKS MGW_SCANNER_PEAKS(MGW_SCAN_MAX_BINS)

/* The node and its scanner: static objects, as firmware would hold them. */
static mgw_gateway node;
static mgw_channel channels[FW_ACQ_MAX_MODES + 2u];
static mgw_channel_row rows[FW_ACQ_ROWS];
static mgw_channel_frame frames[FW_ACQ_FRAMES];
static mgw_scanner scanner;
static mgw_real power[MGW_SCAN_MAX_BINS], envelope[MGW_SCAN_MAX_BINS];
static mgw_scan_peak peaks[FW_ACQ_PEAKS];
static mgw_line lines[FW_ACQ_PEAKS];

static void emit_frames(fw_emit_fn emit, uint32_t x)
{
    uint32_t k;
    rpt_line l;
    for (k = 0u; k < node.out.n_frames; ++k) {
        const mgw_channel_frame *f = &node.out.frames[k];
        rpt_begin(&l, "F");
        rpt_u32(&l, x);
        rpt_hex(&l, f->can_id, 3u);
        rpt_bytes(&l, f->data, f->len < 8u ? f->len : 8u);
        emit(rpt_end(&l));
    }
}

/* One exchange; returns 0 when the node configured its modes from the scan. */
static int run_exchange(fw_emit_fn emit, uint32_t x)
{
    const fw_scan_exchange *e = &fw_scan_exchanges[x];
    const fw_scan_case *s = &fw_scan_cases[e->case_index];
    mgw_scanner_config scfg;
    mgw_gateway_config gcfg;
    mgw_channel_config template_cfg, cfgs[3];
    mgw_mode_config mode_cfg;
    uint32_t k, m;
    int rc;
    rpt_line l;

    mgw_mode_config_default(&mode_cfg, e->fs, e->fs / MGW_C(4.0));
    mode_cfg.memory_s = MGW_C(10.0);
    mgw_channel_config_default(&template_cfg, &mode_cfg, 0u);
    template_cfg.max_bridge = FW_ACQ_BRIDGE;
    mgw_gateway_config_default(&gcfg, FW_ACQ_MAX_MODES);
    gcfg.acquire = 1u;
    gcfg.separate = 1u;
    gcfg.pair = 1u;
    gcfg.pair_from_scan = 1u;
    mgw_pair_config_default(&gcfg.pair_cfg, e->fs, e->fs / MGW_C(10.0), e->fs / MGW_C(5.0));
    for (m = 0u; m < 3u; ++m) { /* the template, the pair's two channels */
        cfgs[m] = template_cfg;
        cfgs[m].mode = (uint8_t)m;
    }
    mgw_scanner_config_default(&scfg, s->lo_hz, s->hi_hz, s->seconds);
    rc = mgw_scanner_init(&scanner, &scfg, power, envelope, s->n, peaks, lines, FW_ACQ_PEAKS);
    if (rc == MGW_SCANNER_OK) {
        rc = mgw_gateway_init(&node, &gcfg, channels, cfgs, rows, FW_ACQ_ROWS, frames, FW_ACQ_FRAMES);
    }
    if (rc == MGW_CHANNEL_OK) {
        rc = mgw_gateway_init_scan(&node, &scanner);
    }
    if (rc == MGW_CHANNEL_OK) {
        rc = mgw_gateway_start(&node, 0u);
        emit_frames(emit, x);
    }
    for (k = 0u; rc >= 0 && k < e->n; ++k) { /* MGW_GATEWAY_NOT_ROUTED: a bin after the last */
        rc = mgw_gateway_receive(&node, MGW_ID_SCAN_BIN, &fw_scan_frames[8u * (e->first + k)], 8u,
                                 1000u * (k + 1u));
        emit_frames(emit, x);
    }
    for (m = 0u; m < node.cfg.n_modes; ++m) {
        rpt_begin(&l, "MODE");
        rpt_u32(&l, x);
        rpt_u32(&l, m);
        rpt_real(&l, channels[m].cfg.mode_cfg.f0);
        rpt_real(&l, channels[m].cfg.mode_cfg.cycles);
        emit(rpt_end(&l));
    }
    if (node.stats.acquired) {
        rpt_begin(&l, "PAIR");
        rpt_u32(&l, x);
        rpt_real(&l, node.cfg.pair_cfg.f_lo);
        rpt_real(&l, node.cfg.pair_cfg.f_hi);
        rpt_u32(&l, node.pair_peak[0]);
        rpt_u32(&l, node.pair_peak[1]);
        emit(rpt_end(&l));
    }
    rpt_begin(&l, "XCASE");
    rpt_u32(&l, x);
    rpt_u32(&l, (uint32_t)(rc + 100));
    rpt_u32(&l, node.cfg.n_modes);
    rpt_u32(&l, scanner.stats.requests);
    rpt_u32(&l, scanner.stats.bins);
    rpt_u32(&l, scanner.stats.repeats);
    rpt_u32(&l, scanner.stats.rejected);
    emit(rpt_end(&l));
    return (rc >= 0 && node.stats.acquired) ? 0 : 1;
}

uint32_t fw_run_acquire(fw_emit_fn emit)
{
    uint32_t x, failed = 0u;
    rpt_line l;
    rpt_begin(&l, "ACQ");
    rpt_u32(&l, (uint32_t)(8u * sizeof(mgw_real)));
    rpt_u32(&l, fw_scan_n_exchanges);
    emit(rpt_end(&l));
    for (x = 0u; x < fw_scan_n_exchanges; ++x) {
        failed += (uint32_t)run_exchange(emit, x);
    }
    rpt_begin(&l, "DONE");
    rpt_u32(&l, failed);
    emit(rpt_end(&l));
    return failed;
}
