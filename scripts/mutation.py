#!/usr/bin/env python3
"""Planted bugs, one at a time: does the test suite catch each of them?

    python scripts/mutation.py            every mutation (make mutation)
    python scripts/mutation.py NAME ...   some of them
    python scripts/mutation.py --list     their names and what they plant

Each mutation is a list of edits (file, exact text that must occur exactly once, its
replacement): the realistic slips of the kind a review planted (a CRC table entry, two bit
fields swapped, a covariance scale, a sigma off by sqrt(2), a Jacobian step, an instrument
delay, the channel's and the node's logic, the CLI's output policy). For each one the tracked
files of the repository are copied to a scratch directory, the edits applied, the C
extensions rebuilt there (``MGW_EXTRA_CFLAGS=-O1``: quicker, and without -ffast-math the same
bits) when a C file changed, and the named tests run against the scratch copy. The table gives
each mutation and the test that caught it, or SURVIVED; the script exits 1 if any survived, or
if an edit's text is no longer found (a mutation must follow the code: it names text, not line
numbers, and fails loudly when that text changes).

To add one: append a ``Mutation(name, what, edits, tests)`` to MUTATIONS; ``edits`` are
``(path, old, new)`` with ``old`` occurring exactly once in ``path``, ``tests`` the pytest
arguments (files, ``-k`` expressions) that should catch it. A mutation of an algorithm that
the numpy reference mirrors should edit both, so that only a test against an independent
oracle (the truth, cantools, crccheck) can catch it.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))


@dataclass(frozen=True)
class Mutation:
    name: str
    what: str
    edits: tuple  # ((path, old, new), ...)
    tests: tuple  # pytest arguments


M = Mutation
MUTATIONS = [
    # --- the six of the review that planted them -------------------------------------------
    M("crc16-table-entry", "one entry of the Profile 5 CRC-16 nibble table mistyped",
      (("csrc/mgw_e2e.c", "0x70E7u", "0x70E6u"),),
      ("tests/test_c_frames.py", "-k", "crc")),
    M("result-b-fields-swapped", "ModalResultB Damping and DampingSigma swapped in the C pack",
      (("csrc/mgw_frames.c", "    b.damping = msg->damping;\n    b.damping_sigma = msg->damping_sigma;",
        "    b.damping = msg->damping_sigma;\n    b.damping_sigma = msg->damping;"),),
      ("tests/test_c_frames.py",)),
    M("covariance-scale-doubled", "the covariance scale W2/W1 doubled, in C and in the reference",
      (("csrc/mgw_ar2.c", "mgw_real scale = e->w2 / e->w1;", "mgw_real scale = MGW_C(2.0) * e->w2 / e->w1;"),
       ("gateway/reference.py", "scale = self.w2 / self.w1", "scale = 2.0 * self.w2 / self.w1")),
      ("tests/test_tracker_behaviour.py", "-k", "calibrated")),
    M("sigma-times-sqrt2", "both sigmas multiplied by sqrt(2), in C and in the reference",
      (("csrc/mgw_modal.c", "out->freq_sigma_hz = MGW_SQRT(vf > MGW_C(0.0) ? vf : MGW_C(0.0));",
        "out->freq_sigma_hz = MGW_SQRT(MGW_C(2.0) * (vf > MGW_C(0.0) ? vf : MGW_C(0.0)));"),
       ("csrc/mgw_modal.c", "out->damping_sigma = MGW_SQRT(vz > MGW_C(0.0) ? vz : MGW_C(0.0));",
        "out->damping_sigma = MGW_SQRT(MGW_C(2.0) * (vz > MGW_C(0.0) ? vz : MGW_C(0.0)));"),
       ("gateway/reference.py", "math.sqrt(max(vf, 0.0)), math.sqrt(max(vz, 0.0))), status",
        "math.sqrt(2.0 * max(vf, 0.0)), math.sqrt(2.0 * max(vz, 0.0))), status")),
      ("tests/test_tracker_behaviour.py", "-k", "calibrated")),
    M("jacobian-dsigma-doubled", "d sigma / d th2 twice too large in C and in the reference (bounds still agree)",
      (("csrc/mgw_modal.c", "ds2 = MGW_C(1.0) / (MGW_C(2.0) * td * th2);", "ds2 = MGW_C(1.0) / (td * th2);"),
       ("gateway/reference.py", "ds2 = 1.0 / (2.0 * td * th2)", "ds2 = 1.0 / (td * th2)")),
      ("tests/test_modal_jacobian.py",)),
    M("pair-instruments-one-early", "the pair estimator's instruments one decimated sample early",
      (("csrc/mgw_pair.c", "z[i] = past(p, q + i + 1u);", "z[i] = past(p, q + i);"),),
      ("tests/test_pair.py", "-k", "batch")),
    M("pair-covariance-doubled", "the pair estimator's parameter covariance doubled",
      (("csrc/mgw_pair.c", "sandwich_k(a, toe, 0u, 0u, 1u, K, p->w2 / p->w1, p->cov); /* Toeplitz */",
        "sandwich_k(a, toe, 0u, 0u, 1u, K, MGW_C(2.0) * p->w2 / p->w1, p->cov); /* Toeplitz */"),),
      ("tests/test_pair.py", "-k", "calibrated")),
    M("instruments-one-early", "the RIV instruments one decimated sample early, in C and in the reference",
      (("csrc/mgw_ar2.c", "z[0] = mgw_ar2_past(e, e->q + 1u);\n        z[1] = mgw_ar2_past(e, e->q + 2u);",
        "z[0] = mgw_ar2_past(e, e->q);\n        z[1] = mgw_ar2_past(e, e->q + 1u);"),
       ("gateway/reference.py", "(self.past(self.q + 1), self.past(self.q + 2))",
        "(self.past(self.q), self.past(self.q + 1))")),
      ("tests/test_tracker_behaviour.py", "-x")),
    # --- the kernel --------------------------------------------------------------------------
    M("damping-sign", "the damping ratio's sign flipped in the C poles",
      (("csrc/mgw_modal.c", "*damping = -p->sigma / p->wn;", "*damping = p->sigma / p->wn;"),),
      ("tests/test_kernel_vs_reference.py", "-x")),
    M("bad-input-not-zeroed", "a non-finite sample replaced by 1 instead of 0",
      (("csrc/mgw_wavelet.h", "        if (!isfinite(v)) {\n            v = MGW_C(0.0);",
        "        if (!isfinite(v)) {\n            v = MGW_C(1.0);"),),
      ("tests/test_kernel_vs_reference.py", "tests/test_bad_samples.py", "-x")),
    M("fir-padding-not-zeroed", "the taps' zero padding (up to a whole group of lanes) left as it was",
      (("csrc/mgw_wavelet.c", "    for (; i % MGW_FIR_LANES != 0u; ++i) {\n        w->taps[i] = MGW_C(0.0);",
        "    for (; i % MGW_FIR_LANES != 0u; ++i) {\n        w->taps[i] = MGW_C(0.5);"),),
      ("tests/test_wavelet.py", "tests/test_kernel_vs_reference.py", "-x")),
    # --- E2E and frames ----------------------------------------------------------------------
    M("e2e-max-delta-off-by-one", "the receive checker's allowed counter jump one short",
      (("csrc/mgw_e2e.c", "} else if (delta <= chk->max_delta) {", "} else if (delta < chk->max_delta) {"),),
      ("tests/test_c_frames.py", "tests/test_node_protocol.py", "-x")),
    # --- the channel and the node ------------------------------------------------------------
    M("publish-every-phase", "publish_every publishes estimates 1, N+1, ... instead of 0, N, ...",
      (("csrc/mgw_channel.c", "ch->estimates % ch->cfg.publish_every == 0u", "ch->estimates % ch->cfg.publish_every == 1u"),),
      ("tests/test_channel.py", "-x", "-k", "not fault_matrix and not thinned")),
    M("bridge-model-sign", "the bridging model's second AR coefficient with the wrong sign",
      (("csrc/mgw_channel.c", "*a2 = -rad * rad;", "*a2 = rad * rad;"),),
      ("tests/test_channel.py", "-x", "-k", "not fault_matrix and not thinned")),
    M("stale-at-the-boundary", "a mode marked stale already at exactly stale_after",
      (("csrc/mgw_channel.c", "elapsed < 0x80000000u && elapsed > ch->cfg.stale_after",
        "elapsed < 0x80000000u && elapsed >= ch->cfg.stale_after"),),
      ("tests/test_channel.py", "-x", "-k", "not fault_matrix and not thinned")),
    M("unwrap-classic-as-32-bit", "the classic 16-bit SampleIndex unwrapped as if it were 32 bits",
      (("csrc/mgw_channel.c", "#define CLASSIC_INDEX_BITS 16u", "#define CLASSIC_INDEX_BITS 32u"),),
      ("tests/test_channel.py", "-x", "-k", "not fault_matrix and not thinned")),
    M("unwrap-backward-as-forward", "a repeated or late index unwrapped forwards (a jump of almost 2^16)",
      (("csrc/mgw_channel.c", "return (int64_t)((uint64_t)previous + delta - modulus);",
        "return (int64_t)((uint64_t)previous + delta);"),),
      ("tests/test_channel.py", "-x")),
    M("startup-no-backoff", "the start-up resend interval does not double",
      (("csrc/mgw_gateway.c", "gw->interval = 2u * gw->interval < gw->cfg.configure_retry_max ? 2u * gw->interval",
        "gw->interval = gw->interval < gw->cfg.configure_retry_max ? gw->interval"),),
      ("tests/test_gateway_node.py", "-x")),
    M("heartbeat-frames-sent", "Heartbeat_GATEWAY counts only the channels' frames",
      (("csrc/mgw_gateway.c", "uint32_t m, sent = gw->stats.heartbeats;", "uint32_t m, sent = 0u;"),),
      ("tests/test_gateway_node.py", "-x")),
    M("busy-ack-rejects", "a busy start-up TuneAck taken as a rejection",
      (("csrc/mgw_gateway.c", "    if (ack->ack_status == MGW_ACK_REJECTED_BUSY) {\n        return MGW_CHANNEL_OK;",
        "    if (ack->ack_status == 99u) {\n        return MGW_CHANNEL_OK;"),),
      ("tests/test_gateway_node.py", "-x")),
    # --- the flutter monitor -----------------------------------------------------------------
    M("margin-factor", "the flutter margin divided by (beta1 + beta2) instead of its square",
      (("csrc/mgw_flutter.c", "c = p1.beta * p2.beta / (s * s);", "c = p1.beta * p2.beta / s;"),),
      ("tests/test_flutter_margin.py", "-x")),
    M("interval-90-percent", "the extrapolation's interval at 90 % instead of 95 %",
      (("csrc/mgw_flutter.h", "#define MGW_FLUTTER_Z95 MGW_C(1.959963984540054)", "#define MGW_FLUTTER_Z95 MGW_C(1.644853626951472)"),),
      ("tests/test_flutter_margin.py", "-x")),
    M("warning-fraction", "the warning given within 50 % of the predicted speed",
      (("csrc/mgw_flutter_monitor.h", "#define MGW_MONITOR_WARNING_FRACTION MGW_C(0.05)",
        "#define MGW_MONITOR_WARNING_FRACTION MGW_C(0.5)"),),
      ("tests/test_flutter_cli.py", "tests/test_flutter_monitor.py", "-x")),
    M("monitor-newest-estimate", "a dwell's test point takes a mode's newest estimate instead of "
      "its last one up to the dwell's end when the estimates are ahead of the airspeed",
      (("csrc/mgw_flutter_monitor.c",
        "if (mon->hist_t[j][at] <= mon->p_end || (k + 1u == n && n == MGW_MONITOR_HISTORY)) {",
        "if (k == 0u) {"),),
      ("tests/test_flutter_monitor.py", "-x")),
    M("flight-condition-time", "the gateway stamps a FlightCondition one sample late",
      (("csrc/mgw_gateway.c", "(void)mgw_flutter_monitor_airspeed(&gw->flutter, (mgw_real)index / gw->fs, fc.airspeed);",
        "(void)mgw_flutter_monitor_airspeed(&gw->flutter, (mgw_real)(index + 1) / gw->fs, fc.airspeed);"),),
      ("tests/test_hil_flutter.py", "-x")),
    M("raw-gap-one-short", "the gateway bridges a gap of k raw samples with k - 1 NaN",
      (("csrc/mgw_gateway.c", "        for (; n < (uint32_t)gap; ++n) {", "        for (; n + 1u < (uint32_t)gap; ++n) {"),),
      ("tests/test_hil_flutter.py", "-x", "-k", "gaps")),
    # --- the DAQ path and the output policy ----------------------------------------------------
    M("counter-gap-one-too-many", "a DAQ counter gap of k inserts k NaN samples instead of k - 1",
      (("gateway/daq.py", "self._buf.extend([math.nan] * (delta - 1))", "self._buf.extend([math.nan] * delta)"),),
      ("tests/test_daq_replay.py", "-x")),
    M("output-hard-link", "an output that is a hard link of an input not recognised",
      (("gateway/output.py", "        return os.path.samefile(a, b)\n", "        return os.path.realpath(a) == os.path.realpath(b)\n"),),
      ("tests/test_bad_paths.py", "-x")),
    M("output-mode-bits", "a rewritten output loses its permission bits",
      (("gateway/output.py", "            os.fchmod(fd, target.mode)\n", "            pass\n"),),
      ("tests/test_bad_paths.py", "tests/test_sinks.py", "-x")),
    # --- the adaptation (issue 12) ------------------------------------------------------------
    M("retune-floor-lowered", "a retune needs 3 noise floors instead of 7, in C and in the reference",
      (("csrc/mgw_config.h", "#define MGW_RETUNE_FLOOR_K MGW_C(7.0)", "#define MGW_RETUNE_FLOOR_K MGW_C(3.0)"),
       ("gateway/reference.py", "RETUNE_FLOOR_K = 7.0", "RETUNE_FLOOR_K = 3.0")),
      ("tests/test_adaptation.py", "-k", "stationary")),
    M("discount-w2-linear", "a re-acquisition's discount scales the squared weights' sum by a, not a^2",
      (("csrc/mgw_ar2.c", "e->w2 = a * a * e->w2;", "e->w2 = a * e->w2;"),
       ("gateway/reference.py", "a * self.w1, a * a * self.w2", "a * self.w1, a * self.w2")),
      ("tests/test_adaptation.py", "-k", "discount")),
    M("short-guide-as-long", "the short guide forgets at the estimator's rate, in C and in the reference",
      (("csrc/mgw_ar2.c", "MGW_LOG(lambda) * MGW_GUIDE_SHORT_FACTOR", "MGW_LOG(lambda)"),
       ("gateway/reference.py", "math.log(lam) * GUIDE_SHORT_FACTOR", "math.log(lam)")),
      ("tests/test_adaptation.py", "-k", "guides")),
    M("retune-to-guide-step", "a retune moves the filter to the guide even where the estimate moved less",
      (("csrc/mgw_mode.c", "if (MGW_FABS(moved) < MGW_FABS(target - m->fw)) {", "if (0) {"),
       ("gateway/reference.py", "if abs(moved) < abs(target - self.fw):", "if False:")),
      ("tests/test_adaptation.py", "-k", "leaking")),
    M("retune-without-agreement", "a retune needs the guide only, not the estimate's move the same way",
      (("csrc/mgw_mode.c", "MGW_FABS(moved) > MGW_C(0.5) * m->cfg.tolerance * m->fw &&", ""),
       ("csrc/mgw_mode.c", "(moved > MGW_C(0.0)) == (drift < MGW_C(0.0))", "drift == drift"),
       ("gateway/reference.py", "abs(moved) > 0.5 * self.cfg.tolerance * self.fw", "True"),
       ("gateway/reference.py", "and (moved > 0.0) == (drift < 0.0)", "and drift == drift")),
      ("tests/test_adaptation.py", "-k", "leaking")),
    M("lag-gain-one", "the lag is the guides' difference itself, not scaled by the ratio of their ages",
      (("csrc/mgw_mode.c", "    return a / (a - as);", "    return (a - as) / (a - as);"),
       ("gateway/reference.py", "    return a / (a - a_s)", "    return (a - a_s) / (a - a_s)")),
      ("tests/test_lag_bounds.py", "-k", "drifts")),
    M("lag-unsmoothed", "the lag term is not smoothed over the short guide's memory",
      (("csrc/mgw_mode.c", "m->lag = ls * m->lag + (MGW_C(1.0) - ls) * b;", "m->lag = b;"),
       ("gateway/reference.py", "self.lag = e.short_lam * self.lag + (1.0 - e.short_lam) * b", "self.lag = b")),
      ("tests/test_lag_bounds.py", "-k", "stationary")),
    M("scan-shallow-valley", "a scan peak is judged against its shallower valley, not the deeper one",
      (("csrc/mgw_scan.c", "deep = (lo_side > hi_side) ? lo_side : hi_side;",
        "deep = (lo_side < hi_side) ? lo_side : hi_side;"),),
      ("tests/test_scan_peaks.py",)),
    M("separation-no-cap", "the cycles that separate a mode are not capped where the kernel's filter still fits",
      (("csrc/mgw_separation.c", "    if (cap < need) {", "    if (0) {"),),
      ("tests/test_separation.py",)),
    M("acquire-grid-first", "a scanned mode's frequency is put on the TuneRequest's grid before the separation rule",
      (("csrc/mgw_gateway.c", "c.mode_cfg.f0 = sc->peaks[k].freq_hz; /* its own line",
        "c.mode_cfg.f0 = on_grid(sc->peaks[k].freq_hz, MGW_FREQ_HZ_SCALE); /* its own line"),),
      ("tests/test_gateway_acquire.py",)),
    M("scanner-no-doubling", "the scan's request is repeated at a constant interval",
      (("csrc/mgw_scanner.c", "sc->wait = 2u * sc->wait < 0x40000000u ? 2u * sc->wait : 0x40000000u;",
        "sc->wait = sc->wait;"),),
      ("tests/test_gateway_acquire.py",)),
    M("acquire-no-cycles-cap", "a scanned mode may get more cycles than a TuneRequest carries",
      (("csrc/mgw_gateway.c", "        if (capped && c.mode_cfg.cycles > top) {", "        if (0) {"),),
      ("tests/test_gateway_acquire.py", "-k", "capped")),
    M("pair-normal-equations-transposed", "the extended IV's normal equations take R r for R^T r",
      (("csrc/mgw_pair.c", "            t += (double)p->R[k * N + i] * (double)p->r[k];",
        "            t += (double)p->R[i * N + k % N] * (double)p->r[k];"),),
      ("tests/test_pair.py", "-k", "recursion")),
    M("pair-covariance-lag0-only", "the pair's covariance is the scores' lag-0 sum (no long-run autocovariances)",
      (("csrc/mgw_pair.c", "        for (attempt = 0u; attempt < PAIR_TAPERS + 1u; ++attempt) {",
        "        for (attempt = PAIR_TAPERS; attempt < PAIR_TAPERS + 1u; ++attempt) {"),),
      ("tests/test_pair.py", "-k", "dominates or structured")),
    M("pair-covariance-untapered-first", "the pair's long-run covariance is tried untapered first",
      (("csrc/mgw_pair.c", "pair_taper[PAIR_TAPERS] = {MGW_C(0.25),", "pair_taper[PAIR_TAPERS] = {MGW_C(0.0),"),),
      ("tests/test_pair.py", "-k", "dominates or structured")),
    M("live-flutter-no-wait", "the daq's monitor gets the airspeed of the acquisition's time before its estimates",
      (("gateway/daq.py", "        if not self.tracker.started or self._waiting:", "        if False:"),),
      ("tests/test_daq_flutter.py", "-k", "pair_auto")),
    M("pair-from-every-peak", "the pair from the scan is the two strongest of every mode peak, kept or not",
      (("csrc/mgw_gateway.c", "        if (peaks[k].line || !peaks[k].chosen) {", "        if (peaks[k].line) {"),),
      ("tests/test_gateway_acquire_pair.py",)),
    M("pair-ties-to-the-higher-bin", "of equally strong modes the pair takes the higher bins",
      (("csrc/mgw_gateway.c", "        if (a < 0 || peaks[k].power > peaks[a].power) {",
        "        if (a < 0 || peaks[k].power >= peaks[a].power) {"),),
      ("tests/test_gateway_acquire_pair.py",)),
    M("raw-before-the-scan-estimated", "raw samples that come during the scan go to the pair estimator",
      (("csrc/mgw_gateway.c", "    if (gw->cfg.acquire && !gw->stats.acquired) { /* the pair's channels come with the scan */",
        "    if (0) {"),),
      ("tests/test_gateway_acquire_pair.py",)),
    M("startup-resend-to-streaming-mode", "the start-up request is resent to a mode that streams on a retune",
      (("csrc/mgw_gateway.c",
        "            if (((missing >> m) & 1u) && !(ch->have_rx && !ch->stale && ch->stats.tune_requests != 0u)) {",
        "            if ((missing >> m) & 1u) {"),),
      ("tests/test_gateway_node.py",)),
    M("acquire-float-cap-at-max", "the cycles' cap is 65.535 in float too, above what a TuneRequest packs",
      (("csrc/mgw_gateway.c", "    if ((double)top > MGW_CYCLES_MAX) {", "    if (0) {"),),
      ("tests/test_firmware.py", "-k", "acquires")),
    M("monitor-worse-sensor", "a test point takes each mode from the sensor with the larger damping variance",
      (("csrc/mgw_flutter_monitor.c", "mon->p_cand[s].var_z < mon->p_cand[best[j]].var_z",
        "mon->p_cand[s].var_z > mon->p_cand[best[j]].var_z"),),
      ("tests/test_flutter_monitor.py", "-k", "sensor")),
    M("lag-onset-one", "the frequency's bound is the larger of the variance's and the lag's, no onset allowance",
      (("csrc/mgw_config.h", "#define MGW_LAG_ONSET MGW_C(2.0)", "#define MGW_LAG_ONSET MGW_C(1.0)"),
       ("gateway/reference.py", "LAG_ONSET = 2.0", "LAG_ONSET = 1.0")),
      ("tests/test_lag_bounds.py", "-k", "95_percent")),
    M("rescan-towards-the-old-centre", "a re-acquisition's scan looks from the guide back towards the old centre",
      (("csrc/mgw_rescan.c", "    if (target > fw) {\n        lo = target * MGW_RESCAN_BACK;",
        "    if (target < fw) {\n        lo = target * MGW_RESCAN_BACK;"),
       ("gateway/reference.py", "    if target > fw:\n        lo, hi = target * RESCAN_BACK, target * RESCAN_SPAN",
        "    if target < fw:\n        lo, hi = target * RESCAN_BACK, target * RESCAN_SPAN")),
      ("tests/test_rescan.py",)),
    M("rescan-ignores-the-old-centre", "a re-acquisition's scan moves the filter even where the old centre's filter sees more",
      (("csrc/mgw_rescan.c", "        !(p[best] > power(scratch, r, decim, instants))) {",
        "        !(p[best] > MGW_C(0.0) * power(scratch, r, decim, instants))) {"),
       ("gateway/reference.py", "    if not p[best] > _power(wavelet_taps(fs, fw, cycles), ring, decim, instants):",
        "    if not p[best] > 0.0 * _power(wavelet_taps(fs, fw, cycles), ring, decim, instants):")),
      ("tests/test_rescan.py",)),
    M("rescan-instants-without-the-old-centre", "the scan's instants fit its range's filters but not the old centre's longer one",
      (("csrc/mgw_rescan.c", "mgw_rescan_instants(fs, cycles, decim, (lo < fw) ? lo : fw, wanted);",
        "mgw_rescan_instants(fs, cycles, decim, lo, wanted);"),
       ("gateway/reference.py", "rescan_instants(fs, cycles, decim, lo if lo < fw else fw, wanted)",
        "rescan_instants(fs, cycles, decim, lo, wanted)")),
      ("tests/test_rescan.py", "-k", "ring")),
    M("rescan-history-not-at-once", "a re-acquisition collects the new filter's outputs over the next instants",
      (("csrc/mgw_tracker.c", "    if (reacquiring && history_now(t)) {", "    if (0 && history_now(t)) {"),),
      ("tests/test_rescan.py", "tests/test_kernel_vs_reference.py")),
    M("node-rescan-history-reversed", "the node takes the accelerator's history of a moved filter newest first",
      (("csrc/mgw_channel.c", "    ch->est.phist[ch->rescan_got++] = value;",
        "    ch->est.phist[ch->rescan_need - 1u - ch->rescan_got++] = value;"),),
      ("tests/test_hil.py", "-k", "reacquires")),
    M("node-rescan-at-every-retune", "the node asks the accelerator's scan at every retune, not only at a re-acquisition",
      (("csrc/mgw_channel.c", "    if (!(ch->est.reacquiring && ch->est.cfg.rescan)) {",
        "    if (!ch->est.cfg.rescan) {"),),
      ("tests/test_channel.py", "-k", "through_retunes")),
    M("node-rescan-no-fallback", "an unanswered RescanRequest is abandoned like a TuneRequest, without the retune to the guide",
      (("csrc/mgw_channel.c", "    if (ch->rescan == RESCAN_ASKED && ch->retries >= ch->cfg.max_retries) {",
        "    if (0) {"),),
      ("tests/test_hil.py", "-k", "does_not_scan")),
    M("node-lost-pending-abandons", "a lost output of the new filter abandons the transition again",
      (("csrc/mgw_channel.c", "    update(ch, ch->stash_index, ch->stash_y, 1, bridged_pending(ch, a1, a2));",
        "    mgw_mode_cancel_retune(&ch->est);\n    update(ch, ch->stash_index, ch->stash_y, 0, a1 - a1);"),),
      ("tests/test_channel.py", "-k", "pending_output_is_lost and 80")),
    M("node-lost-history-zero", "a lost history output of a moved filter is taken as 0 instead of predicted",
      (("csrc/mgw_channel.c", "        ch->est.phist[ch->rescan_got] = predicted(ch->est.phist, ch->rescan_got, a1, a2);",
        "        ch->est.phist[ch->rescan_got] = a1 - a1;"),),
      ("tests/test_channel.py", "-k", "damaged")),
    M("node-fd-no-wait", "on FD frames an instant is fed without waiting for its pending partner's frame",
      (("csrc/mgw_channel.c", "        !(ch->have_win_pending && ch->win_newest_pending > at)) {",
        "        0) {"),),
      ("tests/test_hil.py", "-k", "streaming_ahead")),
    M("node-fd-lost-active-loses", "a lost FD frame of the old filter's outputs abandons the transition",
      (("csrc/mgw_channel.c", "            bridge_model(ch, &ch->gap_a1, &ch->gap_a2);",
        "            bridge_model(ch, &ch->gap_a1, &ch->gap_a2);\n            lose_transition(ch);"),),
      ("tests/test_channel.py", "-k", "fd_frame_is_lost")),
    M("node-no-late-swap", "a moved filter's history that never comes loses the transition again",
      (("csrc/mgw_channel.c", "        late_swap(ch, index, swap);\n        return;",
        "        lose_transition(ch);\n        return;"),),
      ("tests/test_channel.py", "-k", "swaps_late")),
    M("node-history-head-forward", "lost first history outputs are left at 0, not predicted backwards",
      (("csrc/mgw_channel.c", "        h[k - 1u] = a1 * y1 + a2 * y2;", "        h[k - 1u] = a1 * y1 * 0;"),),
      ("tests/test_channel.py", "-k", "fd_frame_is_lost")),
    M("accel-resend-applied-again", "the accelerator takes a resent TuneRequest as a new one",
      (("firmware_sim/accelerator.py", "        if last is not None and last[0] == request:",
        "        if last is not None and last[0] == request and False:"),),
      ("tests/test_accelerator.py", "-k", "resent")),
    M("e2e-wrong-sequence-dropped", "an intact frame whose counter jumped (WRONG_SEQUENCE) is dropped again",
      (("csrc/mgw_e2e.h", "e2e == MGW_E2E_OK_SOME_LOST || e2e == MGW_E2E_WRONG_SEQUENCE;",
        "e2e == MGW_E2E_OK_SOME_LOST;"),),
      ("tests/test_faults.py", "-k", "restarted")),
    M("node-history-reordered-lost", "a reordered history frame's output loses the transition again",
      (("csrc/mgw_channel.c", "        ch->est.phist[ch->rescan_got + gap / d] = value;\n        return;",
        "        lose_transition(ch);\n        return;"),),
      ("tests/test_channel.py", "-k", "damaged")),
    M("node-pending-unused-uncounted", "a new filter's output no transition takes at its instant is not counted",
      (("csrc/mgw_channel.c", "        ch->stats.pending_unused++; /* no transition takes it at its instant */",
        "        ; /* no transition takes it at its instant */"),),
      ("tests/test_channel.py", "-k", "no_transition_takes")),
]


def tracked_files() -> list[str]:
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, check=True, capture_output=True).stdout
    return [p for p in out.decode().split("\0") if p]


def apply(scratch: str, mutation: Mutation) -> str | None:
    """Apply the edits in ``scratch``; an error text if an edit's text is not there once."""
    for path, old, new in mutation.edits:
        full = os.path.join(scratch, path)
        with open(full, encoding="utf-8") as fh:
            text = fh.read()
        n = text.count(old)
        if n != 1:
            return f"{path}: the text to replace occurs {n} times (the code changed: update the mutation)"
        with open(full, "w", encoding="utf-8") as fh:
            fh.write(text.replace(old, new))
    return None


def run_one(mutation: Mutation, python: str, files: list[str]) -> tuple[str, str, float]:
    """(result, detail, seconds): result CAUGHT, SURVIVED, STALE or BUILD-FAILED."""
    start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="mgw-mutation-") as scratch:
        for rel in files:
            dst = os.path.join(scratch, rel)
            os.makedirs(os.path.dirname(dst), exist_ok=True)
            shutil.copy2(os.path.join(ROOT, rel), dst)
        problem = apply(scratch, mutation)
        if problem:
            return "STALE", problem, time.monotonic() - start
        env = dict(os.environ, PYTHONPATH=scratch, MGW_EXTRA_CFLAGS="-O1")
        build = subprocess.run([python, "setup.py", "build_ext", "--inplace"], cwd=scratch, env=env,
                               capture_output=True, text=True)
        if build.returncode != 0:
            return "BUILD-FAILED", build.stderr.strip().splitlines()[-1:], time.monotonic() - start
        where = subprocess.run([python, "-c", "import gateway; print(gateway.__file__)"], cwd=scratch, env=env,
                               capture_output=True, text=True).stdout.strip()
        if not where.startswith(scratch):
            return "BUILD-FAILED", f"the scratch copy is not the one imported ({where})", time.monotonic() - start
        test = subprocess.run([python, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "not vcan",
                               *mutation.tests], cwd=scratch, env=env, capture_output=True, text=True)
        seconds = time.monotonic() - start
        if test.returncode == 0:
            return "SURVIVED", "all selected tests passed", seconds
        if test.returncode in (1,):
            failed = [line.split(" ")[1] for line in test.stdout.splitlines() if line.startswith("FAILED ")]
            return "CAUGHT", (failed[0] if failed else "a test failed"), seconds
        return "SURVIVED", f"pytest exit {test.returncode} (not a test failure)", seconds


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="mutations to run (default: all)")
    parser.add_argument("--list", action="store_true", help="list the mutations")
    parser.add_argument("--python", default=sys.executable, help="a Python with the project's dependencies")
    args = parser.parse_args(argv)
    if args.list:
        for m in MUTATIONS:
            print(f"{m.name:<28} {m.what}")
        return 0
    chosen = [m for m in MUTATIONS if not args.names or m.name in args.names]
    unknown = set(args.names) - {m.name for m in MUTATIONS}
    if unknown:
        print(f"unknown mutation(s): {', '.join(sorted(unknown))}", file=sys.stderr)
        return 2
    files = tracked_files()
    bad = 0
    print(f"{'mutation':<28} {'result':<13} {'seconds':>7}  caught by / detail")
    for m in chosen:
        result, detail, seconds = run_one(m, args.python, files)
        bad += result != "CAUGHT"
        print(f"{m.name:<28} {result:<13} {seconds:7.1f}  {detail}", flush=True)
    print(f"{len(chosen) - bad} of {len(chosen)} caught")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
