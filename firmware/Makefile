# rover_core builds.
#   make host        build/host/librover_core.so  (the library the twin loads, software in the loop)
#   make test        build and run the cmocka unit tests on the host
#   make avr         build/avr/rover_core.elf and .hex for the ATmega2560 (core + MAVLink link +
#                    UART1 radio port) + size report: flash, static RAM, worst-case stack (fails
#                    above budget); also rover_core_pcint.elf (encoders on PCINT, not LS7366R)
#   make avr-sim     the same with the radio on UART0 (build/avr/rover_core_uart0.elf, .hex) and
#                    build/host/simavr_pty, which runs it in simavr with UART0 on a pty
#   make avr-sim-cost  its tick cost in simavr, armed over MAVLink through the pty
#                    (firmware_tools/run_sim.py)
#   make avr-bench   rc_link_rx / rc_tick / rc_link_tx cost on the ATmega2560, driven over
#                    MAVLink by a ground station on the AVR, measured in simavr (JSON line last)
CC ?= gcc
PYTHON ?= python3
# The MAVLink C library generated from protocol/spherebench.xml by the top-level `make protocol`
# (a system include: its headers are not ours to warn about).
MAVLINK_INC ?= ../build/protocol/c
CFLAGS_COMMON := -std=c99 -Wall -Wextra -Werror -pedantic -Iinclude -isystem $(MAVLINK_INC)
HOST_CFLAGS := $(CFLAGS_COMMON) -O2 -fPIC
SRC := src/rc_core.c src/rc_estimator.c src/rc_control.c src/rc_link.c src/rc_link_tx.c
# The Arduino Mega drivers (avr/drivers, docs/drivers.md): their pure parts (every file but the
# *_avr.c hardware parts) also build into the host tests tests/test_drv_*.c.
DRV_SRC := $(filter-out %_avr.c,$(wildcard avr/drivers/*.c))
DRV_HDR := $(wildcard avr/drivers/*.h)
HDR := include/rover_core.h include/rover_link.h src/rc_internal.h src/rc_link_internal.h \
	src/rc_link_sha256.h src/rc_link_framer.h $(MAVLINK_INC)/spherebench/mavlink.h
TESTS := $(wildcard tests/test_*.c)
TEST_HDR := $(wildcard tests/*.h)

# Arduino Mega: the same sources, avr-libc's libm for the float routines.
AVR_CC := avr-gcc
AVR_MCU := atmega2560
AVR_F_CPU := 16000000
AVR_CFLAGS := -mmcu=$(AVR_MCU) -Os -std=c99 -Wall -Wextra -Werror -pedantic -Iinclude -Isrc \
	-isystem $(MAVLINK_INC) -include avr/mavlink_avr.h \
	-DF_CPU=$(AVR_F_CPU)UL -ffunction-sections -fdata-sections
AVR_LDFLAGS := -Wl,--gc-sections
# avr/mavlink_avr.[ch]: the MAVLink library's message table in flash, no signing code (2.6 KB
# of RAM otherwise: avr-gcc keeps const data in RAM)
AVR_SRC := avr/main.c avr/mavlink_avr.c $(SRC) $(wildcard avr/drivers/*.c)
AVR_HDR := $(HDR) avr/mavlink_avr.h avr/loop_common.h $(DRV_HDR)
AVR_RAM_BUDGET_PCT := 50
# One object per source, each with its -fstack-usage frame sizes (.su) next to it:
# firmware_tools/size_report.py adds them up along the ELF's call graph for the worst-case stack.
AVR_FLIGHT_OBJ := $(patsubst %.c,build/avr/flight/%.o,$(notdir $(AVR_SRC)))
# the bench: avr/bench_main.c instead of the flight loop (avr/loop_common.h is what they share)
AVR_BENCH_SRC := avr/bench_main.c $(filter-out avr/main.c,$(AVR_SRC))
AVR_BENCH_OBJ := $(patsubst %.c,build/avr/bench/%.o,$(notdir $(AVR_BENCH_SRC)))
AVR_UART0_OBJ := $(patsubst %.c,build/avr/uart0/%.o,$(notdir $(AVR_SRC)))
SIMAVR_INC ?= /usr/include/simavr
# SHA-256's block function in AVR assembly (avr/rc_sha256_avr.S; docs/signing.md has its cost),
# linked into every AVR image that has rc_link; the two sha256_check programs test it in simavr
# against hashlib (tests/test_avr_sha256.py), the second with the portable C block function.
AVR_SHA_OBJ := build/avr/rc_sha256_avr.o
vpath %.c avr src avr/drivers

.PHONY: host test avr avr-bench avr-sim avr-sim-cost clean

host: build/host/librover_core.so

build/host/librover_core.so: $(SRC) $(HDR)
	@mkdir -p $(dir $@)
	$(CC) $(HOST_CFLAGS) -shared $(SRC) -o $@ -lm

build/host/test_%: tests/test_%.c $(SRC) $(HDR) $(TEST_HDR)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS_COMMON) -O1 -g -Isrc $< $(SRC) -o $@ -lcmocka -lm

build/host/test_drv_%: tests/test_drv_%.c $(SRC) $(DRV_SRC) $(HDR) $(DRV_HDR) $(TEST_HDR)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS_COMMON) -O1 -g -Isrc -Iavr/drivers $< $(SRC) $(DRV_SRC) -o $@ -lcmocka -lm

test: $(patsubst tests/%.c,build/host/%,$(TESTS))
	@set -e; for t in $^; do echo "== $$t"; ./$$t; done

avr: build/avr/rover_core.elf build/avr/rover_core.hex
	@PYTHONPATH=.. $(PYTHON) -m firmware_tools.size_report $< --mcu $(AVR_MCU) \
		--ram-budget-pct $(AVR_RAM_BUDGET_PCT) --su-dir build/avr/flight

build/avr/flight/%.o: %.c $(AVR_HDR)
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_CFLAGS) -fstack-usage -c $< -o $@

$(AVR_SHA_OBJ): avr/rc_sha256_avr.S
	@mkdir -p $(dir $@)
	$(AVR_CC) -mmcu=$(AVR_MCU) -c $< -o $@

build/avr/sha256_check.elf: avr/sha256_check.c src/rc_link_sha256.h $(AVR_SHA_OBJ)
	$(AVR_CC) $(AVR_CFLAGS) $(AVR_LDFLAGS) $< $(AVR_SHA_OBJ) -o $@

build/avr/sha256_check_c.elf: avr/sha256_check.c src/rc_link_sha256.h
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_CFLAGS) -DRC_SHA256_PORTABLE_C $(AVR_LDFLAGS) $< -o $@

avr-sha-check: build/avr/sha256_check.elf build/avr/sha256_check_c.elf
avr: avr-sha-check
.PHONY: avr-sha-check

build/avr/rover_core.elf: $(AVR_FLIGHT_OBJ) $(AVR_SHA_OBJ)
	$(AVR_CC) -mmcu=$(AVR_MCU) $(AVR_LDFLAGS) $^ -o $@ -lm

build/avr/%.hex: build/avr/%.elf
	avr-objcopy -O ihex -R .eeprom $< $@

# The flight build with its radio on UART0, and the harness that runs it in simavr on a pty.
build/avr/uart0/%.o: %.c $(AVR_HDR)
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_CFLAGS) -DRC_RADIO_UART0 -fstack-usage -c $< -o $@

build/avr/rover_core_uart0.elf: $(AVR_UART0_OBJ) $(AVR_SHA_OBJ)
	$(AVR_CC) -mmcu=$(AVR_MCU) $(AVR_LDFLAGS) $^ -o $@ -lm

build/host/simavr_pty: avr/simavr_pty.c avr/simavr_board.c avr/simavr_board.h
	@mkdir -p $(dir $@)
	$(CC) -std=c99 -O2 -Wall -Wextra -Werror -isystem $(SIMAVR_INC) avr/simavr_pty.c \
		avr/simavr_board.c -o $@ -lsimavr -lutil

avr-sim: build/avr/rover_core_uart0.elf build/avr/rover_core_uart0.hex build/host/simavr_pty
	@PYTHONPATH=.. $(PYTHON) -m firmware_tools.size_report $< --mcu $(AVR_MCU) \
		--ram-budget-pct $(AVR_RAM_BUDGET_PCT) --su-dir build/avr/uart0

avr-sim-cost: avr-sim
	cd .. && $(PYTHON) -m uv run --frozen python -m firmware_tools.run_sim \
		--json-out firmware/build/avr/sim_cost.json

# The measurement variant: the same core and link, a harness that plays the ground station and
# times every rc_link_rx, rc_tick and rc_link_tx with Timer1.
build/avr/bench/%.o: %.c $(AVR_HDR)
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_CFLAGS) -DRC_AVR_BENCH -fstack-usage -c $< -o $@

build/avr/rover_core_bench.elf: $(AVR_BENCH_OBJ) $(AVR_SHA_OBJ)
	$(AVR_CC) -mmcu=$(AVR_MCU) $(AVR_LDFLAGS) $^ -o $@ -lm

avr-bench: build/avr/rover_core_bench.elf
	@PYTHONPATH=.. $(PYTHON) -m firmware_tools.run_bench $< --mcu $(AVR_MCU) \
		--f-cpu $(AVR_F_CPU) --su-dir build/avr/bench --json-out build/avr/bench.json

# The drivers wired into a flight loop (avr/drivers/drv_example.c, the reference for main.c's
# integration): its own program so its size and stack are reported; `make avr` builds it too.
AVR_DRVEX_OBJ := $(patsubst %.c,build/avr/drvex/%.o,$(notdir $(filter-out avr/main.c,$(AVR_SRC))))

build/avr/drvex/%.o: %.c $(AVR_HDR)
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_CFLAGS) -DDRV_EXAMPLE_MAIN -fstack-usage -c $< -o $@

build/avr/drivers_example.elf: $(AVR_DRVEX_OBJ) $(AVR_SHA_OBJ)
	$(AVR_CC) -mmcu=$(AVR_MCU) $(AVR_LDFLAGS) $^ -o $@ -lm

avr-drivers: build/avr/drivers_example.elf
	@PYTHONPATH=.. $(PYTHON) -m firmware_tools.size_report $< --mcu $(AVR_MCU) \
		--ram-budget-pct $(AVR_RAM_BUDGET_PCT) --su-dir build/avr/drvex

avr: avr-drivers
.PHONY: avr-drivers

# The flight build on the pin-change encoder decoder instead of the LS7366R counters
# (-DRC_ENCODERS_PCINT: a bench without the counter board; docs/drivers.md has its 0.40 m/s
# limit); `make avr` builds it too, so the option cannot rot.
AVR_PCINT_OBJ := $(patsubst %.c,build/avr/pcint/%.o,$(notdir $(AVR_SRC)))

build/avr/pcint/%.o: %.c $(AVR_HDR)
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_CFLAGS) -DRC_ENCODERS_PCINT -fstack-usage -c $< -o $@

build/avr/rover_core_pcint.elf: $(AVR_PCINT_OBJ) $(AVR_SHA_OBJ)
	$(AVR_CC) -mmcu=$(AVR_MCU) $(AVR_LDFLAGS) $^ -o $@ -lm

avr-pcint: build/avr/rover_core_pcint.elf build/avr/rover_core_pcint.hex
	@PYTHONPATH=.. $(PYTHON) -m firmware_tools.size_report $< --mcu $(AVR_MCU) \
		--ram-budget-pct $(AVR_RAM_BUDGET_PCT) --su-dir build/avr/pcint

avr: avr-pcint
.PHONY: avr-pcint

clean:
	rm -rf build

include hil/hil.mk

# What MAVLink signing costs on the ATmega2560 (docs/signing.md): avr/signing_bench.c in simavr,
# about a minute, not part of `make test`.
build/avr/signing_bench.elf: avr/signing_bench.c $(SRC) $(HDR) avr/mavlink_avr.c avr/mavlink_avr.h $(AVR_SHA_OBJ) \
		tests/signing_vectors.h
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_CFLAGS) -Itests -Wno-error $(AVR_LDFLAGS) avr/signing_bench.c avr/mavlink_avr.c \
		$(SRC) $(AVR_SHA_OBJ) -o $@ -lm

avr-signing-bench: build/avr/signing_bench.elf
	simavr -m $(AVR_MCU) -f $(AVR_F_CPU) $<
.PHONY: avr-signing-bench
