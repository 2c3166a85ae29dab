/*
 * libFuzzer harness for the gateway node's acquisition (csrc/mgw_gateway.c with cfg.acquire,
 * csrc/mgw_scanner.c, csrc/mgw_scan.c, csrc/mgw_separation.c): a scan exchange, the modes found,
 * their channels and the start-up handshake after it, on arbitrary sequences of frames and
 * ticks.
 *
 * Input: byte 0 the band's low end, lo = 0.5 + (b0 & 63) / 2 Hz, and (bits 6-7) the record,
 * 10, 60, 120 or 600 s; byte 1 its width, (1 + b1 % 160) / 48 octaves; byte 2 the most modes
 * (bits 0-2: 1..8), the separation rule (bit 3), the flutter monitor on modes 0 and 1 (bit 4),
 * the template's cycles (bits 5-6: 3, 7, 20, or 66 at 2.5 samples per period, more than a
 * TuneRequest carries) and estimator (bit 7: LS); fs = 1 kHz; byte 1 of 160 or more: the pair
 * estimator too, its frequencies the scan's two strongest modes (pair_from_scan), and the
 * flutter monitor (bit 4) on the pair (flutter_on_pair). The node starts at tick 0. Then
 * records of 8 bytes:
 *   r[0]   kind (low 3 bits): a ScanBin (bin r[1] | (r[2] & 1) << 8, power 2^(r[3] - 140)
 *          (1 + r[4] / 256), envelope r[5] / 250), a ScanBin with a bit flipped (r[6]), every
 *          missing bin at once (a spectrum of up to three resonances at bins r[1], r[2], r[3],
 *          r[4] & 1: the first a line), a frame of any ID and the record's bytes, a tick (r[1]
 *          x 100 ms), a TuneAck of mode r[1] & 15 (RequestId 0, AckStatus r[2] % 3), a
 *          FilteredSample of mode r[1] & 15 (bit 3: a RawSample of value r[2], the index
 *          1 + (r[3] & 3) on), the end of stream; bit 3: a repeated alive counter for the
 *          ScanBin (else the next)
 *   r[7]   the time step in ms before the record
 *
 * Checks (CHECK traps) after every call: no crash or UB (ASan, UBSan); the return codes the
 * headers allow (receive: OK, NOT_ROUTED, after the scan's last bin NO_MODES, FEW_MODES, MODE,
 * REQUEST, in the handshake REJECTED; tick: OK, NO_SCAN, SILENT, NO_STREAM); while the scan
 * runs no channel is in use (gw.cfg.n_modes 0) and the node sends only ScanRequests, each with
 * a valid CRC carrying the scanner's band; the scanner never holds more bins than the request
 * has, is complete only with every bin, finds at most its capacity of peaks, and its lines are
 * the mode peaks in order then the harmonic ones; once acquired, 1 .. most modes in increasing
 * frequency, each on the TuneRequest's grid (f0 to 1e-4 Hz, cycles to 1e-3), at least the
 * template's cycles and at most TuneRequest's 65.535 (unless the template's are more), from a
 * chosen mode peak, and one start-up TuneRequest (RequestId 0) per mode in the same call; with
 * the pair, its frequencies those of the two strongest modes kept (lower first; the receive
 * codes also PAIR, and FEW_MODES with fewer than two), its channels modes n and n + 1 and the
 * monitor's pair theirs; raw samples before that counted as early, none estimated.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "mgw_gateway.h"

#define CHECK(c) do { if (!(c)) __builtin_trap(); } while (0)
#define RECORD 8u
#define MAX_MODES 8u
#define BRIDGE 8u
#define ROWS MGW_GATEWAY_ROWS_PER_CALL(BRIDGE, MAX_MODES)
#define FRAMES MGW_GATEWAY_FRAMES_PER_CALL(BRIDGE, MAX_MODES)
#define PEAKS MGW_SCANNER_PEAKS(MGW_SCAN_MAX_BINS)

enum { K_BIN, K_BAD_BIN, K_ALL_BINS, K_RANDOM, K_TICK, K_ACK, K_FILTERED, K_FINISH };

static mgw_gateway gw;
static mgw_channel channels[MAX_MODES + 2u];
static mgw_channel_row rows[ROWS];
static mgw_channel_frame frames[FRAMES];
static mgw_scanner sc;
static mgw_real power[MGW_SCAN_MAX_BINS], envelope[MGW_SCAN_MAX_BINS];
static mgw_scan_peak peaks[PEAKS];
static mgw_line lines[PEAKS];

static int on_grid(double x, double step)
{
    return fabs(x / step - rint(x / step)) < 1e-3;
}

static void check_scanner(void)
{
    uint32_t k, n = 0u, got = 0u;
    CHECK(sc.stats.bins <= sc.n_bins);
    for (k = 0u; k < MGW_SCAN_MAX_BINS / 32u; ++k) {
        got += (uint32_t)__builtin_popcount(sc.have[k]);
    }
    CHECK(got == sc.stats.bins);
    CHECK(!sc.complete || sc.stats.bins == sc.n_bins);
    if (!sc.complete) {
        return;
    }
    CHECK(sc.n_peaks <= sc.cap && sc.n_mode_lines <= sc.n_peaks);
    for (k = 0u; k < sc.n_peaks; ++k) {
        CHECK(sc.peaks[k].bin > 0u && sc.peaks[k].bin + 1u < sc.n_bins);
        CHECK(k == 0u || sc.peaks[k].bin > sc.peaks[k - 1u].bin);
        if (!sc.peaks[k].line) {
            CHECK(sc.lines[n].freq_hz == sc.peaks[k].freq_hz && sc.lines[n].power == sc.peaks[k].power);
            ++n;
        }
    }
    CHECK(n == sc.n_mode_lines);
}

/** The frames of the last call: only ScanRequests while the scan runs; TuneRequests after it. */
static uint32_t check_frames(int scanning)
{
    uint32_t k, tunes = 0u;
    uint8_t counter;
    for (k = 0u; k < gw.out.n_frames; ++k) {
        const mgw_channel_frame *f = &gw.out.frames[k];
        CHECK(f->len == 8u && mgw_e2e_p11_crc_ok(f->data, 8u, MGW_DATA_ID(f->can_id)));
        if (f->can_id == MGW_ID_SCAN_REQUEST) {
            mgw_scan_request rq;
            CHECK(mgw_unpack_scan_request(f->data, 8u, &rq, &counter) == MGW_FRAME_OK);
            CHECK(rq.lo_hz == sc.cfg.band.lo_hz && rq.hi_hz == sc.cfg.band.hi_hz &&
                  rq.seconds == sc.cfg.band.seconds && rq.scan_id == sc.cfg.scan_id);
        } else {
            mgw_tune_request tr;
            CHECK(!scanning);
            if (f->can_id == MGW_ID_TUNE_REQUEST) {
                CHECK(mgw_unpack_tune_request(f->data, 8u, &tr, &counter) == MGW_FRAME_OK);
                CHECK(tr.mode == f->mode && f->mode < gw.cfg.n_modes);
                tunes += tr.request_id == MGW_CHANNEL_STARTUP_REQUEST_ID;
            }
        }
    }
    return tunes;
}

static void check_acquired(uint32_t most, mgw_real template_cycles, uint32_t tunes, int rc)
{
    uint32_t m;
    CHECK(gw.cfg.n_modes >= 1u && gw.cfg.n_modes <= most);
    /* the handshake began in the same call (a template whose cycles no TuneRequest carries
       fails it at its mode) */
    CHECK(rc == MGW_GATEWAY_ERR_REQUEST ? (template_cycles > (mgw_real)MGW_CYCLES_MAX && !gw.starting)
                                        : tunes == gw.cfg.n_modes);
    for (m = 0u; m < gw.cfg.n_modes; ++m) {
        const mgw_mode_config *c = &channels[m].cfg.mode_cfg;
        const mgw_scan_peak *p = &sc.peaks[gw.mode_peak[m]];
        CHECK(gw.mode_peak[m] < sc.n_peaks && p->chosen && !p->line);
        CHECK(m == 0u || gw.mode_peak[m] > gw.mode_peak[m - 1u]);
        CHECK(on_grid((double)c->f0, 1e-4) && on_grid((double)c->cycles, 1e-3));
        CHECK(fabs((double)c->f0 - (double)p->freq_hz) <= 0.51e-4);
        CHECK((double)c->cycles >= (double)template_cycles - 0.51e-3);
        /* at most what a TuneRequest carries, unless the template's own are more (then its
           start-up request fails: ERR_REQUEST above) */
        CHECK((double)template_cycles > MGW_CYCLES_MAX || (double)c->cycles <= MGW_CYCLES_MAX);
        CHECK(channels[m].cfg.mode == m);
    }
    if (gw.cfg.pair) { /* the two strongest of the modes kept, lower first, after the modes */
        uint32_t k, above_lo = 0u, above_hi = 0u, has_lo = 0u, has_hi = 0u;
        const mgw_pair_config *pc = &gw.cfg.pair_cfg;
        mgw_real p_lo = 0, p_hi = 0;
        for (k = 0u; k < sc.n_peaks; ++k) {
            if (sc.peaks[k].chosen && sc.peaks[k].freq_hz == pc->f_lo) {
                has_lo = 1u;
                p_lo = sc.peaks[k].power;
                CHECK(gw.pair_peak[0] == k);
            }
            if (sc.peaks[k].chosen && sc.peaks[k].freq_hz == pc->f_hi) {
                has_hi = 1u;
                p_hi = sc.peaks[k].power;
                CHECK(gw.pair_peak[1] == k);
            }
        }
        CHECK(has_lo && has_hi && pc->f_lo < pc->f_hi);
        for (k = 0u; k < sc.n_peaks; ++k) {
            if (sc.peaks[k].chosen && sc.peaks[k].freq_hz != pc->f_lo && sc.peaks[k].freq_hz != pc->f_hi) {
                above_lo += sc.peaks[k].power > p_lo;
                above_hi += sc.peaks[k].power > p_hi;
            }
        }
        CHECK(above_lo == 0u && above_hi == 0u); /* no other mode is stronger than either */
        CHECK(channels[gw.cfg.n_modes].cfg.mode == gw.cfg.n_modes &&
              channels[gw.cfg.n_modes + 1u].cfg.mode == gw.cfg.n_modes + 1u);
        CHECK(!gw.cfg.flutter || (gw.cfg.flutter_pair[0] == gw.cfg.n_modes &&
                                  gw.cfg.flutter_pair[1] == gw.cfg.n_modes + 1u));
    }
}

/** Every missing bin: a floor and up to three resonances (the first a harmonic line). */
static void all_bins(const uint8_t *r, uint8_t *counter, uint32_t now, int *rc)
{
    uint32_t k;
    for (k = 0u; k < sc.n_bins && *rc >= 0 && gw.acquiring; ++k) {
        mgw_scan_bin b;
        uint8_t data[8];
        double p = 1e-6 * (1.0 + 0.01 * (double)((k * 2654435761u) >> 28));
        uint32_t j;
        double env = 1.0;
        if ((sc.have[k / 32u] >> (k % 32u)) & 1u) {
            continue;
        }
        for (j = 0u; j < 3u; ++j) {
            double d = (double)k - (double)r[1u + j] * (double)sc.n_bins / 256.0;
            p += 1e-6 * (double)(10u << j) / (1.0 + d * d);
            if (j == 0u && (r[4] & 1u) && fabs(d) < 2.0) {
                env = 0.05;
            }
        }
        b.power = (float)p;
        b.envelope = (mgw_real)env;
        b.bin = (uint16_t)k;
        b.last = (uint8_t)(k + 1u == sc.n_bins);
        CHECK(mgw_pack_scan_bin(&b, *counter, data) == MGW_FRAME_OK);
        *counter = (uint8_t)((*counter + 1u) % MGW_P11_COUNTER_MODULUS);
        *rc = mgw_gateway_receive(&gw, MGW_ID_SCAN_BIN, data, 8u, now);
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static const mgw_real cycles_of[4] = {MGW_C(3.0), MGW_C(7.0), MGW_C(20.0), MGW_C(66.0)};
    static const mgw_real seconds_of[4] = {MGW_C(10.0), MGW_C(60.0), MGW_C(120.0), MGW_C(600.0)};
    mgw_scanner_config scfg;
    mgw_gateway_config gcfg;
    mgw_channel_config tcfg, ccfgs[3];
    mgw_mode_config mcfg;
    uint32_t most, now = 0u, n_bins, k;
    uint8_t bin_counter = 0u, raw_counter = 0u, ack_counter[MGW_NUM_MODES], fs_counter[MGW_NUM_MODES];
    uint32_t raw_index = 0u;
    mgw_real lo, hi, template_cycles;
    int rc, acquired = 0;
    size_t pos;
    if (size < 3u) {
        return 0;
    }
    lo = MGW_C(0.5) + (mgw_real)(data[0] & 63u) / MGW_C(2.0);
    hi = lo * (mgw_real)pow(2.0, (double)(1u + data[1] % 160u) / 48.0);
    most = 1u + (data[2] & 7u);
    template_cycles = cycles_of[(data[2] >> 5) & 3u];
    mgw_scanner_config_default(&scfg, lo, hi, seconds_of[data[0] >> 6]);
    scfg.scan_id = (uint8_t)(data[1] & 15u);
    n_bins = mgw_scan_bin_count((mgw_real)(rint((double)lo * 100.0) / 100.0), (mgw_real)(rint((double)hi * 100.0) / 100.0));
    if (n_bins == 0u || n_bins > MGW_SCAN_MAX_BINS ||
        mgw_scanner_init(&sc, &scfg, power, envelope, n_bins, peaks, lines, PEAKS) != MGW_SCANNER_OK) {
        return 0; /* a band the wire rounds to no scan, or another count: refused, as documented */
    }
    mgw_mode_config_default(&mcfg, MGW_C(1000.0), MGW_C(250.0));
    mcfg.cycles = template_cycles;
    if (template_cycles > (mgw_real)MGW_CYCLES_MAX) {
        mcfg.samples_per_period = MGW_C(2.5); /* so that the estimator's history holds them */
    }
    mcfg.estimator = (data[2] & 0x80u) ? MGW_EST_LS : MGW_EST_RIV;
    mgw_channel_config_default(&tcfg, &mcfg, 0u);
    tcfg.max_bridge = BRIDGE;
    mgw_gateway_config_default(&gcfg, most);
    gcfg.acquire = 1u;
    gcfg.separate = (uint8_t)((data[2] >> 3) & 1u);
    gcfg.pair = (uint8_t)(data[1] >= 160u);
    gcfg.flutter = (uint8_t)((data[2] >> 4) & 1u && (most >= 2u || gcfg.pair));
    ccfgs[0] = ccfgs[1] = ccfgs[2] = tcfg;
    if (gcfg.pair) {
        gcfg.pair_from_scan = 1u;
        gcfg.flutter_on_pair = gcfg.flutter;
        mgw_pair_config_default(&gcfg.pair_cfg, MGW_C(1000.0), MGW_C(100.0), MGW_C(200.0)); /* stand-ins */
        ccfgs[1].mode = 1u;
        ccfgs[2].mode = 2u;
    }
    memset(&gw, 0, sizeof gw);
    memset(channels, 0, sizeof channels);
    if (mgw_gateway_init(&gw, &gcfg, channels, ccfgs, rows, ROWS, frames, FRAMES) != MGW_CHANNEL_OK) {
        return 0; /* a template mgw_mode_init refuses */
    }
    CHECK(gw.cfg.n_modes == 0u && gw.max_modes == most);
    CHECK(mgw_gateway_init_scan(&gw, &sc) == MGW_CHANNEL_OK);
    CHECK(mgw_gateway_start(&gw, now) == MGW_CHANNEL_OK && gw.acquiring);
    CHECK(gw.out.n_frames == 1u && check_frames(1) == 0u);
    memset(ack_counter, 0, sizeof ack_counter);
    memset(fs_counter, 0, sizeof fs_counter);
    for (pos = 3u; pos + RECORD <= size; pos += RECORD) {
        const uint8_t *r = &data[pos];
        uint8_t bytes[8];
        int scanning = gw.acquiring;
        now += 1000u * r[7];
        rc = MGW_CHANNEL_OK;
        switch (r[0] & 7u) {
        case K_BIN:
        case K_BAD_BIN: {
            mgw_scan_bin b;
            b.bin = (uint16_t)((r[1] | ((r[2] & 1u) << 8)) % MGW_SCAN_MAX_BINS);
            b.power = (float)ldexp(1.0 + r[4] / 256.0, (int)r[3] - 140);
            b.envelope = (mgw_real)(r[5] / 250.0);
            b.last = 0u;
            if (mgw_pack_scan_bin(&b, bin_counter, bytes) != MGW_FRAME_OK) {
                break; /* an envelope beyond the signal: the sender refuses it */
            }
            if (!(r[0] & 8u)) {
                bin_counter = (uint8_t)((bin_counter + 1u) % MGW_P11_COUNTER_MODULUS);
            }
            if ((r[0] & 7u) == K_BAD_BIN) {
                bytes[r[6] % 8u] ^= (uint8_t)(1u << (r[6] >> 5));
            }
            rc = mgw_gateway_receive(&gw, MGW_ID_SCAN_BIN, bytes, 8u, now);
            break;
        }
        case K_ALL_BINS:
            all_bins(r, &bin_counter, now, &rc);
            break;
        case K_RANDOM:
            memcpy(bytes, r, 8u);
            rc = mgw_gateway_receive(&gw, (uint32_t)r[1] | ((uint32_t)(r[2] & 7u) << 8), bytes, r[3] % 9u, now);
            break;
        case K_TICK:
            now += 100000u * r[1];
            rc = mgw_gateway_tick(&gw, now);
            CHECK(rc == MGW_CHANNEL_OK || rc == MGW_GATEWAY_ERR_NO_SCAN || rc == MGW_GATEWAY_ERR_SILENT ||
                  rc == MGW_GATEWAY_ERR_NO_STREAM);
            CHECK(rc != MGW_GATEWAY_ERR_NO_SCAN || (scanning && !gw.acquiring && !sc.complete));
            break;
        case K_ACK: {
            mgw_tune_ack a;
            uint32_t m = r[1] & 15u;
            a.mode = (uint8_t)m;
            a.request_id = MGW_CHANNEL_STARTUP_REQUEST_ID;
            a.effective_index = 1000u;
            a.ack_status = (uint8_t)(r[2] % 3u);
            CHECK(mgw_pack_tune_ack(&a, ack_counter[m], bytes) == MGW_FRAME_OK);
            ack_counter[m] = (uint8_t)((ack_counter[m] + 1u) % MGW_P11_COUNTER_MODULUS);
            rc = mgw_gateway_receive(&gw, MGW_ID_TUNE_ACK, bytes, 8u, now);
            break;
        }
        case K_FILTERED: {
            mgw_filtered_sample f;
            uint32_t m = r[1] & 15u;
            if (r[0] & 8u) { /* a raw sample instead: the DAQ's, which the pair overhears */
                mgw_raw_sample rs;
                rs.sample_index = raw_index;
                rs.value = (float)(r[2] - 128) / 16.0f;
                raw_index += 1u + (r[3] & 3u); /* with gaps now and then */
                CHECK(mgw_pack_raw_sample(&rs, raw_counter, bytes) == MGW_FRAME_OK);
                raw_counter = (uint8_t)((raw_counter + 1u) % MGW_P11_COUNTER_MODULUS);
                rc = mgw_gateway_receive(&gw, MGW_ID_RAW_SAMPLE, bytes, 8u, now);
                break;
            }
            f.value = (float)(r[2] - 128) / 16.0f;
            f.sample_index = (uint16_t)(now / 1000u);
            f.mode = (uint8_t)m;
            f.tune_id = 0u;
            f.pending = 0u;
            CHECK(mgw_pack_filtered_sample(&f, fs_counter[m], bytes) == MGW_FRAME_OK);
            fs_counter[m] = (uint8_t)((fs_counter[m] + 1u) % MGW_P11_COUNTER_MODULUS);
            rc = mgw_gateway_receive(&gw, MGW_ID_FILTERED_SAMPLE(m), bytes, 8u, now);
            break;
        }
        default:
            rc = mgw_gateway_finish(&gw);
            CHECK(rc == MGW_CHANNEL_OK);
            break;
        }
        CHECK(rc == MGW_CHANNEL_OK || rc == MGW_CHANNEL_IGNORED || rc == MGW_GATEWAY_NOT_ROUTED ||
              rc == MGW_GATEWAY_ERR_NO_MODES || rc == MGW_GATEWAY_ERR_FEW_MODES || rc == MGW_GATEWAY_ERR_MODE ||
              rc == MGW_GATEWAY_ERR_REQUEST || rc == MGW_GATEWAY_ERR_REJECTED || rc == MGW_GATEWAY_ERR_NO_SCAN ||
              rc == MGW_GATEWAY_ERR_SILENT || rc == MGW_GATEWAY_ERR_NO_STREAM ||
              (rc == MGW_GATEWAY_ERR_PAIR && gw.cfg.pair));
        if (rc == MGW_GATEWAY_ERR_NO_MODES || rc == MGW_GATEWAY_ERR_FEW_MODES || rc == MGW_GATEWAY_ERR_MODE ||
            rc == MGW_GATEWAY_ERR_PAIR) {
            CHECK(scanning && sc.complete && !gw.acquiring && !gw.stats.acquired && gw.cfg.n_modes == 0u);
        }
        if (gw.cfg.pair && !gw.stats.acquired) {
            CHECK(gw.stats.raw_samples == 0u); /* early raw samples are counted, not estimated */
        }
        CHECK(gw.cfg.pair || gw.stats.raw_early == 0u);
        check_scanner();
        if (gw.acquiring || !gw.stats.acquired) {
            CHECK(gw.cfg.n_modes == 0u);
            (void)check_frames(1);
        } else {
            uint32_t tunes = check_frames(0);
            if (!acquired) {
                CHECK(scanning && sc.complete);
                check_acquired(most, template_cycles, tunes, rc);
                acquired = 1;
            }
        }
        for (k = 0u; k < gw.out.n_rows; ++k) {
            CHECK(gw.out.rows[k].mode < gw.cfg.n_modes + (gw.cfg.pair ? 2u : 0u));
        }
    }
    return 0;
}
