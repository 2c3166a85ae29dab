#!/usr/bin/env bash
# Build and run every fuzz target for FUZZ_SECONDS (default 60) each; exit 1 on any finding.
#
#   fuzz/run.sh                 all targets
#   fuzz/run.sh kernel protocol some of them (kernel kernel_f32 pair frames channel gateway
#                               acquire protocol signal_io)
#
# libFuzzer targets (clang, -fsanitize=fuzzer,address,undefined): kernel (double build),
# kernel_f32 (MGW_USE_FLOAT), pair (csrc/mgw_pair.c, the AR(4) pair estimator), frames (csrc/mgw_frames.c over mgw_e2e.c and the generated
# mgw_dbc.c, if present), channel (csrc/mgw_channel.c: one mode's whole gateway logic over
# the kernel and the frames), gateway (csrc/mgw_gateway.c: the node, 1..4 channels behind one
# bus, its start-up handshake and heartbeat, over the channel), acquire (the node finding its
# modes in an accelerator's scan: mgw_scanner, mgw_scan, mgw_separation). atheris targets
# (pip install atheris, in the .venv): protocol, signal_io. The seed corpora are
# fuzz/corpus/<target>/ (read only); new inputs go to $FUZZ_OUT/corpus/<target>/ and
# findings (crash-*, timeout-*, oom-*) to $FUZZ_OUT/findings/<target>/. A summary line per
# target gives runs, execs/s and findings. FUZZ_SEED fixes the fuzzers' random seed.
set -uo pipefail
cd "$(dirname "$0")/.."
FUZZ_SECONDS=${FUZZ_SECONDS:-60}
FUZZ_OUT=${FUZZ_OUT:-build/fuzz}
PY=${PY:-.venv/bin/python}
CC=${FUZZ_CC:-clang}
CFLAGS="-g -O1 -std=c99 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -Icsrc"
KERNEL_SRC="csrc/mgw_ar2.c csrc/mgw_modal.c csrc/mgw_mode.c csrc/mgw_rescan.c csrc/mgw_tracker.c csrc/mgw_wavelet.c"
FRAMES_SRC="csrc/mgw_frames.c csrc/mgw_e2e.c csrc/mgw_dbc.c"
TARGETS=${*:-kernel kernel_f32 pair frames channel gateway acquire protocol signal_io}
mkdir -p "$FUZZ_OUT"
status=0
summary=()

build() {  # target -> binary path, or empty
  local t=$1 bin="$FUZZ_OUT/fuzz_$1"
  case $t in
    kernel) $CC $CFLAGS fuzz/fuzz_kernel.c $KERNEL_SRC -lm -o "$bin" ;;
    kernel_f32) $CC $CFLAGS -DMGW_USE_FLOAT fuzz/fuzz_kernel.c $KERNEL_SRC -lm -o "$bin" ;;
    pair) $CC $CFLAGS fuzz/fuzz_pair.c csrc/mgw_pair.c csrc/mgw_modal.c -lm -o "$bin" ;;
    frames) $CC $CFLAGS fuzz/fuzz_frames.c $FRAMES_SRC -lm -o "$bin" ;;
    channel) $CC $CFLAGS fuzz/fuzz_channel.c csrc/mgw_channel.c $FRAMES_SRC $KERNEL_SRC -lm -o "$bin" ;;
    gateway) $CC $CFLAGS fuzz/fuzz_gateway.c csrc/mgw_gateway.c csrc/mgw_channel.c csrc/mgw_flutter.c \
        csrc/mgw_scanner.c csrc/mgw_scan.c csrc/mgw_separation.c \
        csrc/mgw_flutter_monitor.c csrc/mgw_pair.c $FRAMES_SRC $KERNEL_SRC -lm \
               -o "$bin" ;;
    acquire) $CC $CFLAGS fuzz/fuzz_acquire.c csrc/mgw_gateway.c csrc/mgw_channel.c csrc/mgw_flutter.c \
        csrc/mgw_scanner.c csrc/mgw_scan.c csrc/mgw_separation.c \
        csrc/mgw_flutter_monitor.c csrc/mgw_pair.c $FRAMES_SRC $KERNEL_SRC -lm -o "$bin" ;;
  esac
}

for t in $TARGETS; do
  corpus="$FUZZ_OUT/corpus/$t" findings="$FUZZ_OUT/findings/$t" log="$FUZZ_OUT/$t.log"
  mkdir -p "$corpus" "$findings"
  seeds="fuzz/corpus/$t"
  args=(-max_total_time="$FUZZ_SECONDS" -artifact_prefix="$findings/" -print_final_stats=1)
  if [ -n "${FUZZ_SEED:-}" ]; then args+=(-seed="$FUZZ_SEED"); fi  # a reproducible campaign
  case $t in
    kernel|kernel_f32|pair|frames|channel|gateway|acquire)
      if [ "$t" = frames ] && [ ! -f csrc/mgw_frames.h ]; then
        summary+=("$t: skipped (no csrc/mgw_frames.h)"); continue
      fi
      if ! command -v "$CC" >/dev/null; then
        summary+=("$t: skipped (no $CC; apt-get install clang)"); status=1; continue
      fi
      build "$t" || { summary+=("$t: BUILD FAILED"); status=1; continue; }
      "$FUZZ_OUT/fuzz_$t" "${args[@]}" -max_len=8192 -rss_limit_mb=2048 "$corpus" "$seeds" >"$log" 2>&1
      rc=$? ;;
    protocol|signal_io)
      if ! "$PY" -c "import atheris" 2>/dev/null; then
        summary+=("$t: skipped (pip install atheris)"); status=1; continue
      fi
      "$PY" "fuzz/fuzz_$t.py" "${args[@]}" -max_len=2048 "$corpus" "$seeds" >"$log" 2>&1
      rc=$? ;;
    *) echo "unknown target $t" >&2; exit 2 ;;
  esac
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n1)
  speed=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -n1)
  found=$(find "$findings" -type f | wc -l)
  line="$t: ${runs:-?} runs, ${speed:-?} execs/s, $found findings (exit $rc; log $log)"
  if [ "$rc" -ne 0 ] || [ "$found" -ne 0 ]; then
    status=1
    line="$line  <-- FINDING: $(grep -m1 -E 'ERROR|SUMMARY|Error|Traceback' "$log")"
  fi
  summary+=("$line")
done
printf '%s\n' "${summary[@]}"
exit $status
