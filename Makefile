# Two commands for a newcomer: `make demo` (the main job) and `make test`.
# Both create the virtual environment .venv on first use.

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
CLI := $(VENV)/bin/modal-gateway
OUT ?= out

.PHONY: all venv demo test test-vcan firmware fuzz fault-matrix accuracy flutter-accuracy mutation bench bench-gateway clean

all: test

$(VENV)/.installed: pyproject.toml setup.py gateway/_build.py $(wildcard csrc/*.c csrc/*.h)
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@

venv: $(VENV)/.installed

# The full HIL loop on a simulated wing through flutter: plant -> accelerator -> CAN -> gateway.
demo: $(VENV)/.installed
	$(CLI) demo --out $(OUT)/demo

test: $(VENV)/.installed
	$(PY) -m pytest -q

# The vcan HIL test on a real SocketCAN vcan0: natively where the kernel has one, else in a
# small VM (Debian: qemu-system-x86 linux-image-amd64 busybox-static; virtme-ng from PyPI).
# The VM's output goes through a file: virtme reopens its stdout, which would truncate a log.
test-vcan: $(VENV)/.installed
	@if [ -e /sys/class/net/vcan0 ]; then \
		$(PY) -m pytest -q -m vcan tests/test_hil.py tests/test_controller_errors.py; \
	else \
		$(PY) -m pip install --quiet virtme-ng || exit 1; \
		log=$$(mktemp); \
		PATH=$(abspath $(VENV))/bin:$$PATH vng --disable-kvm --run $$(ls /boot/vmlinuz-* | tail -n 1) \
			--user root --rwdir /tmp -- "modprobe vcan && ip link add dev vcan0 type vcan && \
			ip link set up vcan0 && cd $(CURDIR) && $(abspath $(PY)) -m pytest -q -p no:cacheprovider \
			-m vcan tests/test_hil.py tests/test_controller_errors.py" > $$log 2>&1; \
		rc=$$?; cat $$log; rm -f $$log; exit $$rc; \
	fi

# The Cortex-M4F image under QEMU, compared with the host builds; size table.
firmware: $(VENV)/.installed
	$(MAKE) -C firmware run PY=$(abspath $(PY))

# Bounded fuzzing: libFuzzer (clang) on the C kernel and frame decoder, atheris on the
# Python protocol decoder and signal reader; fails on any finding. Seeds in fuzz/corpus/.
FUZZ_SECONDS ?= 60
FUZZ_SEED ?=
fuzz: $(VENV)/.installed
	$(PY) -m pip install --quiet atheris
	FUZZ_SECONDS=$(FUZZ_SECONDS) FUZZ_SEED=$(FUZZ_SEED) PY=$(PY) fuzz/run.sh

# Regenerate csrc/mgw_dbc.[ch], the frames' bit layout, from the DBC with cantools (commit
# them with the DBC change; tests/test_frames_generated.py fails while they differ).
.PHONY: frames-c
frames-c: $(VENV)/.installed
	$(PY) scripts/generate_frames_c.py

# The fault-injection matrix over the HIL loop, as a table.
fault-matrix: $(VENV)/.installed
	$(PY) scripts/fault_matrix.py

accuracy: $(VENV)/.installed
	$(PY) scripts/accuracy.py

# The flutter monitor on tracked estimates (track --pair, flutter), both wing variants, 8 seeds;
# then the Cramer-Rao bounds of the margin and what they leave of the prediction.
flutter-accuracy: $(VENV)/.installed
	$(PY) scripts/flutter_accuracy.py
	$(PY) scripts/flutter_crb.py

# Planted bugs, one at a time, each against the tests that should catch it (scripts/mutation.py;
# about 15 minutes; not part of `make test`). Fails if any survives.
mutation: $(VENV)/.installed
	$(PY) scripts/mutation.py --python $(PY)

bench: $(VENV)/.installed
	$(CLI) bench

bench-gateway: $(VENV)/.installed
	$(CLI) bench-gateway --seconds 120 --repeats 3 --find-rate

clean:
	$(MAKE) -C firmware clean
	rm -rf $(VENV) $(OUT) build *.egg-info gateway/*.so gateway/_mgw_kernel*.c
