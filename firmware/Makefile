# Firmware reuse of the C kernel (csrc/): a freestanding Cortex-M4F test image run under QEMU,
# compared with the host builds of the same kernel.
#
#   make -C firmware all        build the images (build/fw*.elf) and the host check programs
#   make -C firmware run        run the images under QEMU, compare with the host, print sizes
#   make -C firmware channel    the gateway channel (mgw_channel) on recorded frame sequences:
#                               M4 vs host byte for byte, vs the double build and the Python node
#   make -C firmware size       code size and RAM-per-mode table
#   make -C firmware stack      stack frame of every kernel function
#   make -C firmware sanitize   host check with ASan + UBSan, double and float
#   make -C firmware lint       csrc/ warning-clean on host gcc and arm-none-eabi-gcc, cppcheck
#   make -C firmware callgrind  host instructions per input sample (x86, not M4 cycles)
#   make -C firmware icount     Cortex-M4 instructions per input sample, counted by QEMU
#   make -C firmware clean
#
# Tools (Debian): gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm cppcheck valgrind.
# PY must be a Python with the project installed (default: the repository's .venv).

PY ?= ../.venv/bin/python
BUILD ?= build
CSRC := ../csrc

ARM_PREFIX ?= arm-none-eabi-
ARM_CC := $(ARM_PREFIX)gcc
ARM_SIZE := $(ARM_PREFIX)size
ARM_NM := $(ARM_PREFIX)nm
ARM_LD := $(ARM_PREFIX)ld
QEMU ?= qemu-system-arm
QEMU_TIMEOUT ?= 120
HOST_CC ?= gcc
CPPCHECK ?= cppcheck
VALGRIND ?= valgrind

KERNEL := mgw_wavelet mgw_ar2 mgw_modal mgw_mode mgw_rescan mgw_tracker
KERNEL_SRC := $(KERNEL:%=$(CSRC)/%.c)
DRIVER := run_vectors report
# The CAN side (the kernel's test image does not call it; the channel image below does): the
# frame API, its E2E half, the bit layout generated from the DBC (mgw_dbc.c,
# scripts/generate_frames_c.py) and the gateway channel. An image that uses it links with --gc-sections (as ARM_LDFLAGS
# do) and compiles with -ffunction-sections, so that the generated functions nothing calls go.
FRAMES := mgw_frames mgw_e2e mgw_dbc mgw_channel mgw_flutter mgw_flutter_monitor mgw_pair mgw_gateway mgw_scan \
	mgw_separation mgw_scanner
FRAMES_SRC := $(FRAMES:%=$(CSRC)/%.c)
# The flutter margin and monitor, the pair estimator, the scan decision and the separation
# rule (cycles per mode found) are the gateway node's (FRAMES above).
FW_ONLY := startup semihost main_fw

# The warnings csrc/ must be clean under, on both compilers.
WARN := -std=c99 -Wall -Wextra -Wconversion -Wshadow -Wdouble-promotion -Werror

# Cortex-M4F, single-precision FPU, hard-float ABI, no hosted environment assumed.
# -ffp-contract=off: no fused multiply-add, so every rounding matches the host float build.
ARM_ARCH := -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
ARM_OPT ?= -O2
ARM_CFLAGS := $(ARM_ARCH) -ffreestanding $(WARN) $(ARM_OPT) -g -ffunction-sections -fdata-sections \
	-fno-math-errno -ffp-contract=off -DMGW_USE_FLOAT -I$(CSRC) -I. -I$(BUILD) -MMD -MP
# Own start-up (no crt0); newlib-nano for libm and memset/memcpy; nosys stubs for anything else.
# (Recursive: the link map is named after the target, $@.)
ARM_LDFLAGS = $(ARM_ARCH) -nostartfiles --specs=nano.specs --specs=nosys.specs -T mps2_an386.ld \
	-Wl,--gc-sections -Wl,-Map=$@.map
# Semihosting output goes to a file chardev (QEMU's own messages stay on stderr).
QEMU_FLAGS := -M mps2-an386 -cpu cortex-m4 -display none -monitor none -serial none
QEMU_SEMIHOST = -chardev file,id=semihost,path=$(1) -semihosting-config enable=on,target=native,chardev=semihost

# Host: the flags of the Python extension (gateway/_build.py), plus the same warnings.
HOST_CFLAGS := $(WARN) -fno-math-errno -I$(CSRC) -I. -I$(BUILD)
SAN_FLAGS := -O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=all
BENCH_FLAGS := -O3 -g

ARM_OBJ := $(BUILD)/arm
ARM_OBJS := $(patsubst %,$(ARM_OBJ)/%.o,$(KERNEL) $(DRIVER) $(FW_ONLY) vectors_data)
KERNEL_OBJS := $(KERNEL:%=$(ARM_OBJ)/%.o)
HOST_SRCS := $(KERNEL_SRC) $(DRIVER:%=%.c) host_check.c $(BUILD)/vectors_data.c
HOST_DEPS := $(HOST_SRCS) $(wildcard $(CSRC)/*.h) $(wildcard *.h)
HOST_BINS := $(BUILD)/host_check_double $(BUILD)/host_check_float

# Diagnostic pair with identical float libm functions on both sides (refmath.c): byte-identical.
REFMATH_ARM_OBJS := $(ARM_OBJS) $(ARM_OBJ)/refmath.o
REFMATH_HOST := $(BUILD)/host_check_refmath

# The same image with firmware-sized limits (a quarter of the RAM per mode): same estimates.
SMALL_LIMITS := -DMGW_MAX_TAPS=1024u -DMGW_MAX_HIST=128u
SMALL_OBJ := $(BUILD)/arm-small
SMALL_ARM_OBJS := $(patsubst %,$(SMALL_OBJ)/%.o,$(KERNEL) $(DRIVER)) \
	$(patsubst %,$(ARM_OBJ)/%.o,$(FW_ONLY) vectors_data)

# The gateway channel image (run_channel.c): the kernel, the CAN side and the recorded frame
# sequences (make_channel_vectors.py). fw_channel.elf uses newlib's libm (compared with the
# double build within tolerances); fw_channel_refmath.elf and host_channel_refmath use the same
# math functions (refmath.c) and must print the same bytes. host_channel_double is built with
# the Python extension's flags (gateway/_build.py) and must equal the Python node bit for bit.
CH_DRIVER := run_channel report
CH_ARM_OBJS := $(patsubst %,$(ARM_OBJ)/%.o,$(KERNEL) $(FRAMES) $(CH_DRIVER) startup semihost \
	main_channel_fw channel_data)
CH_HOST_SRCS := $(KERNEL_SRC) $(FRAMES_SRC) $(CH_DRIVER:%=%.c) host_channel.c $(BUILD)/channel_data.c
CH_HOST_DEPS := $(CH_HOST_SRCS) $(wildcard $(CSRC)/*.h) $(wildcard *.h)
EXT_FLAGS := -O3 -funroll-loops
CH_OUTPUTS := $(BUILD)/fw_channel.out $(BUILD)/fw_channel_refmath.out \
	$(BUILD)/channel_host_refmath.out $(BUILD)/channel_host_double.out

# RAM per mode (size_table.py): the default limits and a firmware-sized filter.
PROBES := $(BUILD)/probe/default.o $(BUILD)/probe/taps1024.o $(BUILD)/probe/taps1024_hist128.o

.PHONY: all image run channel monitor scan size stack sanitize lint callgrind clean
.DELETE_ON_ERROR:

all: image $(HOST_BINS)

image: $(BUILD)/fw.elf $(BUILD)/fw_refmath.elf $(BUILD)/fw_small.elf $(BUILD)/fw_channel.elf \
	$(BUILD)/fw_channel_refmath.elf $(BUILD)/fw_monitor.elf $(BUILD)/fw_scan.elf $(BUILD)/fw_acquire.elf

# --- test vectors ------------------------------------------------------------------------------

$(BUILD)/vectors_data.c $(BUILD)/vectors.npz &: make_vectors.py
	@mkdir -p $(BUILD)
	$(PY) make_vectors.py --out $(BUILD)

$(BUILD)/monitor_data.c $(BUILD)/monitor_vectors.npz &: make_monitor_vectors.py
	@mkdir -p $(BUILD)
	$(PY) make_monitor_vectors.py --out $(BUILD)

$(BUILD)/scan_data.c $(BUILD)/scan_vectors.npz &: make_scan_vectors.py
	@mkdir -p $(BUILD)
	$(PY) make_scan_vectors.py --out $(BUILD)

$(BUILD)/channel_data.c $(BUILD)/channel_vectors.npz &: make_channel_vectors.py make_vectors.py
	@mkdir -p $(BUILD)
	$(PY) make_channel_vectors.py --out $(BUILD)

# --- firmware image ----------------------------------------------------------------------------

$(ARM_OBJ)/%.o: $(CSRC)/%.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -c $< -o $@

$(ARM_OBJ)/%.o: %.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -c $< -o $@

# The generated vectors live in the build directory.
$(ARM_OBJ)/vectors_data.o: $(BUILD)/vectors_data.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -c $< -o $@

$(ARM_OBJ)/monitor_data.o: $(BUILD)/monitor_data.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -c $< -o $@

# The flutter monitor image (main_monitor_fw.c): the monitor on a flight test's estimates.
MON_ARM_OBJS := $(patsubst %,$(ARM_OBJ)/%.o,mgw_flutter mgw_flutter_monitor report startup semihost \
	main_monitor_fw monitor_data)

$(BUILD)/fw_monitor.elf: $(MON_ARM_OBJS) mps2_an386.ld
	$(ARM_CC) $(ARM_LDFLAGS) $(MON_ARM_OBJS) -lm -o $@

$(ARM_OBJ)/scan_data.o: $(BUILD)/scan_data.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -c $< -o $@

# The scan decision image (main_scan_fw.c): the gateway's reading of recorded scans.
SCAN_ARM_OBJS := $(patsubst %,$(ARM_OBJ)/%.o,mgw_scan report startup semihost main_scan_fw scan_data)

$(BUILD)/fw_scan.elf: $(SCAN_ARM_OBJS) mps2_an386.ld
	$(ARM_CC) $(ARM_LDFLAGS) $(SCAN_ARM_OBJS) -lm -o $@

# The gateway node's acquisition image (main_acquire_fw.c, run_acquire.c): the node configures
# its modes from the recorded scans' ScanBin frames; host_acquire_double is its reference (the
# same driver in double with the extension's optimisation, the C default limits).
ACQ_DRIVER := run_acquire report
ACQ_ARM_OBJS := $(patsubst %,$(ARM_OBJ)/%.o,$(KERNEL) $(FRAMES) $(ACQ_DRIVER) startup semihost \
	main_acquire_fw scan_data)
ACQ_HOST_DEPS := $(KERNEL_SRC) $(FRAMES_SRC) $(ACQ_DRIVER:%=%.c) host_acquire.c $(BUILD)/scan_data.c \
	$(wildcard $(CSRC)/*.h) $(wildcard *.h)

$(BUILD)/fw_acquire.elf: $(ACQ_ARM_OBJS) mps2_an386.ld
	$(ARM_CC) $(ARM_LDFLAGS) $(ACQ_ARM_OBJS) -lm -o $@

$(BUILD)/host_acquire_double: $(ACQ_HOST_DEPS)
	$(HOST_CC) $(HOST_CFLAGS) $(EXT_FLAGS) $(filter %.c,$^) -lm -o $@

$(BUILD)/acquire_host_double.out: $(BUILD)/host_acquire_double
	$< > $@.part
	mv $@.part $@

$(ARM_OBJ)/channel_data.o: $(BUILD)/channel_data.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -c $< -o $@

$(BUILD)/fw_channel.elf: $(CH_ARM_OBJS) mps2_an386.ld
	$(ARM_CC) $(ARM_LDFLAGS) $(CH_ARM_OBJS) -lm -o $@

$(BUILD)/fw_channel_refmath.elf: $(CH_ARM_OBJS) $(ARM_OBJ)/refmath.o mps2_an386.ld
	$(ARM_CC) $(ARM_LDFLAGS) $(CH_ARM_OBJS) $(ARM_OBJ)/refmath.o -lm -o $@

$(BUILD)/fw.elf: $(ARM_OBJS) mps2_an386.ld
	$(ARM_CC) $(ARM_LDFLAGS) $(ARM_OBJS) -lm -o $@

$(BUILD)/fw_refmath.elf: $(REFMATH_ARM_OBJS) mps2_an386.ld
	$(ARM_CC) $(ARM_LDFLAGS) $(REFMATH_ARM_OBJS) -lm -o $@

$(SMALL_OBJ)/%.o: $(CSRC)/%.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) $(SMALL_LIMITS) -c $< -o $@

$(SMALL_OBJ)/%.o: %.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) $(SMALL_LIMITS) -c $< -o $@

$(BUILD)/fw_small.elf: $(SMALL_ARM_OBJS) mps2_an386.ld
	$(ARM_CC) $(ARM_LDFLAGS) $(SMALL_ARM_OBJS) -lm -o $@

# QEMU exits with the image's status: non-zero fails the rule (the partial output is kept).
$(BUILD)/%.out: $(BUILD)/%.elf
	timeout $(QEMU_TIMEOUT) $(QEMU) $(QEMU_FLAGS) $(call QEMU_SEMIHOST,$@.part) -kernel $<
	mv $@.part $@

RUN_OUTPUTS := $(BUILD)/fw.out $(BUILD)/fw_small.out $(BUILD)/fw_refmath.out $(BUILD)/host_refmath.out

run: $(RUN_OUTPUTS) $(BUILD)/vectors.npz channel monitor scan
	$(PY) compare.py --vectors $(BUILD)/vectors.npz firmware $(BUILD)/fw.out \
		--identical $(BUILD)/fw_small.out $(BUILD)/fw.out \
		--identical $(BUILD)/fw_refmath.out $(BUILD)/host_refmath.out
	@$(MAKE) --no-print-directory size

# The channel: M4 (refmath) = host float (refmath) byte for byte; M4 (newlib) and the host
# double build within tolerances; the host double build = the Python node bit for bit.
channel: $(CH_OUTPUTS) $(BUILD)/channel_vectors.npz
	$(PY) compare_channel.py --vectors $(BUILD)/channel_vectors.npz \
		--identical $(BUILD)/fw_channel_refmath.out $(BUILD)/channel_host_refmath.out \
		--python $(BUILD)/channel_host_double.out \
		--tolerance $(BUILD)/fw_channel.out $(BUILD)/channel_host_double.out \
		--tolerance $(BUILD)/fw_channel_refmath.out $(BUILD)/channel_host_double.out

# The flutter monitor: M4 (float) against the double build through the Python binding.
monitor: $(BUILD)/fw_monitor.out $(BUILD)/monitor_vectors.npz
	$(PY) compare_monitor.py --vectors $(BUILD)/monitor_vectors.npz $(BUILD)/fw_monitor.out

# The scan decision: M4 (float) against the double build through the Python binding; the
# node's acquisition: M4 (float) against the host double build.
scan: $(BUILD)/fw_scan.out $(BUILD)/scan_vectors.npz $(BUILD)/fw_acquire.out $(BUILD)/acquire_host_double.out
	$(PY) compare_scan.py --vectors $(BUILD)/scan_vectors.npz $(BUILD)/fw_scan.out \
		--acquire $(BUILD)/fw_acquire.out $(BUILD)/acquire_host_double.out

# --- sizes -------------------------------------------------------------------------------------

$(BUILD)/probe/default.o: ram_probe.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -c $< -o $@

$(BUILD)/probe/taps1024.o: ram_probe.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -DMGW_MAX_TAPS=1024u -c $< -o $@

$(BUILD)/probe/taps1024_hist128.o: ram_probe.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -DMGW_MAX_TAPS=1024u -DMGW_MAX_HIST=128u -c $< -o $@

# The kernel once more at -Os, for the size table only.
KERNEL_OS_OBJS := $(KERNEL:%=$(BUILD)/arm-Os/%.o)
$(BUILD)/arm-Os/%.o: $(CSRC)/%.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -Os -c $< -o $@

FRAMES_OBJS := $(FRAMES:%=$(ARM_OBJ)/%.o)
FRAMES_OS_OBJS := $(FRAMES:%=$(BUILD)/arm-Os/%.o)

size: $(BUILD)/fw.elf $(PROBES) $(KERNEL_OBJS) $(KERNEL_OS_OBJS) $(FRAMES_OBJS) $(FRAMES_OS_OBJS)
	@$(PY) size_table.py --size $(ARM_SIZE) --nm $(ARM_NM) --ld $(ARM_LD) --image $(BUILD)/fw.elf \
		--vectors-object $(ARM_OBJ)/vectors_data.o $(foreach p,$(PROBES),--probe $(p)) \
		--label=$(ARM_OPT) --kernel $(KERNEL_OBJS) --kernel-os $(KERNEL_OS_OBJS) \
		--frames $(FRAMES_OBJS) --frames-os $(FRAMES_OS_OBJS) --generated mgw_dbc.o \
		--node-api mgw_gateway.o mgw_channel.o

# Stack frame of every kernel function (GCC -fstack-usage, image flags), largest last.
stack:
	@mkdir -p $(BUILD)/stack
	@for src in $(KERNEL_SRC); do \
		$(ARM_CC) $(ARM_CFLAGS) -fstack-usage -c $$src -o $(BUILD)/stack/$$(basename $$src .c).o \
		|| exit 1; done
	@cat $(BUILD)/stack/*.su | sed 's|.*/||' | sort -t'	' -k2 -n

# --- host check (sanitizers) and host instruction counts --------------------------------------

$(BUILD)/host_check_double: $(HOST_DEPS)
	$(HOST_CC) $(HOST_CFLAGS) $(SAN_FLAGS) $(filter %.c,$^) -lm -o $@

$(BUILD)/host_check_float: $(HOST_DEPS)
	$(HOST_CC) $(HOST_CFLAGS) $(SAN_FLAGS) -DMGW_USE_FLOAT $(filter %.c,$^) -lm -o $@

# The host half of the refmath pair needs no sanitizer runtime. -fno-builtin on refmath.c
# only: (float)exp((double)x) must stay a call of exp.
$(BUILD)/host/refmath.o: refmath.c
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) -O2 -fno-builtin -c $< -o $@

$(REFMATH_HOST): $(HOST_DEPS) $(BUILD)/host/refmath.o
	$(HOST_CC) $(HOST_CFLAGS) -O2 -DMGW_USE_FLOAT $(filter %.c %.o,$^) -lm -o $@

$(BUILD)/host_channel_refmath: $(CH_HOST_DEPS) $(BUILD)/host/refmath.o
	$(HOST_CC) $(HOST_CFLAGS) -O2 -DMGW_USE_FLOAT $(filter %.c %.o,$^) -lm -o $@

$(BUILD)/host_channel_double: $(CH_HOST_DEPS)
	$(HOST_CC) $(HOST_CFLAGS) $(EXT_FLAGS) $(filter %.c,$^) -lm -o $@

$(BUILD)/channel_host_%.out: $(BUILD)/host_channel_%
	$< > $@.part
	mv $@.part $@

$(BUILD)/host_bench_double: $(HOST_DEPS)
	$(HOST_CC) $(HOST_CFLAGS) $(BENCH_FLAGS) $(filter %.c,$^) -lm -o $@

$(BUILD)/host_bench_float: $(HOST_DEPS)
	$(HOST_CC) $(HOST_CFLAGS) $(BENCH_FLAGS) -DMGW_USE_FLOAT $(filter %.c,$^) -lm -o $@

$(BUILD)/host_%.out: $(BUILD)/host_check_%
	ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 $< > $@.part
	mv $@.part $@

sanitize: $(BUILD)/host_double.out $(BUILD)/host_float.out $(BUILD)/vectors.npz
	$(PY) compare.py --vectors $(BUILD)/vectors.npz host-double $(BUILD)/host_double.out \
		host-float $(BUILD)/host_float.out

callgrind: $(BUILD)/host_bench_double $(BUILD)/host_bench_float $(BUILD)/vectors.npz
	$(PY) callgrind_report.py --valgrind $(VALGRIND) --vectors $(BUILD)/vectors.npz \
		--out $(BUILD) $(BUILD)/host_bench_double $(BUILD)/host_bench_float

# --- Cortex-M4 instruction counts (QEMU TCG plugin) -------------------------------------------

# fw_icount.elf (main_icount.c) calls mgw_tracker_process, then the pair estimator
# mgw_pair_process (on a two-mode signal the image synthesises), once per sample and once per
# block; icount_plugin.c, a plugin for the same qemu-system-arm, counts every instruction of each
# call (icount_report.py runs both and prints the table). The plugin needs no QEMU header or
# library. mgw_pair needs mgw_modal, which is in KERNEL.
ICOUNT_ARM_OBJS := $(patsubst %,$(ARM_OBJ)/%.o,$(KERNEL) mgw_pair run_vectors report startup \
	semihost main_icount vectors_data)
ICOUNT_PLUGIN := $(BUILD)/icount_plugin.so

$(BUILD)/fw_icount.elf: $(ICOUNT_ARM_OBJS) mps2_an386.ld
	$(ARM_CC) $(ARM_LDFLAGS) $(ICOUNT_ARM_OBJS) -lm -o $@

$(ICOUNT_PLUGIN): icount_plugin.c
	@mkdir -p $(@D)
	$(HOST_CC) $(WARN) -O2 -shared -fPIC $< -o $@

.PHONY: icount
icount: $(BUILD)/fw_icount.elf $(ICOUNT_PLUGIN)
	$(PY) icount_report.py --qemu $(QEMU) --nm $(ARM_NM) --plugin $(ICOUNT_PLUGIN) \
		--timeout $(QEMU_TIMEOUT) --out $(BUILD) $(BUILD)/fw_icount.elf

# --- csrc/ portability checks ------------------------------------------------------------------

# -Wmaybe-uninitialized depends on the optimiser: check every level a build may use.
LINT_OPTS := -O0 -O2 -O3 -Os

# The generated mgw_dbc.c is held to the same warnings, but left out of cppcheck's style checks
# (cantools' code, regenerated, never edited: tests/test_frames_generated.py).
lint:
	@mkdir -p $(BUILD)/lint
	@set -e; for src in $(KERNEL_SRC) $(FRAMES_SRC); do for opt in $(LINT_OPTS); do \
		obj=$(BUILD)/lint/$$(basename $$src .c)$$opt; \
		$(HOST_CC) $(WARN) $$opt -c $$src -o $$obj.host.o; \
		$(HOST_CC) $(WARN) $$opt -DMGW_USE_FLOAT -c $$src -o $$obj.hostf.o; \
		$(ARM_CC) $(ARM_ARCH) -ffreestanding $(WARN) $$opt -DMGW_USE_FLOAT -c $$src -o $$obj.arm.o; \
		$(ARM_CC) $(ARM_ARCH) -ffreestanding $(WARN) $$opt -DMGW_USE_FLOAT -DMGW_MAX_TAPS=1024u \
			-DMGW_MAX_HIST=128u -c $$src -o $$obj.arm-small.o; \
	done; done
	$(CPPCHECK) --std=c99 --enable=warning,style,performance,portability --error-exitcode=1 -q \
		-i$(CSRC)/mgw_dbc.c $(CSRC)
	$(CPPCHECK) --std=c99 --enable=warning,style,performance,portability --error-exitcode=1 -q \
		-DMGW_USE_FLOAT -i$(CSRC)/mgw_dbc.c $(CSRC)
	@echo "lint: csrc/ clean at $(LINT_OPTS): host gcc double and float, arm-none-eabi-gcc float, cppcheck"

clean:
	rm -rf $(BUILD)

-include $(wildcard $(ARM_OBJ)/*.d $(SMALL_OBJ)/*.d $(BUILD)/arm-Os/*.d $(BUILD)/probe/*.d)
