# The USB radio gateway firmware (docs/gateway.md) for an Arduino Nano / Uno (ATmega328P,
# 16 MHz): bare avr-libc, the rover's own nRF24 and SPI drivers, the gateway framing in C.
#   make avr        build/gateway.elf and build/gateway.hex (flash it: docs/gateway.md) and the size
#                   report: fails when flash or static RAM exceeds its budget (below)
#   make test       the loop's host tests (tests/test_gateway_core.c, cmocka, the modelled
#                   nRF24 of ../tests/fake_nrf24.h), then sim-check
#   make sim-check  the .elf in simavr without a radio (firmware_tools/gateway_sim_check.py):
#                   boots, reports status on its UART in the bridge's framing, takes host frames
#   make host       build/libgateway_framing.so: the framing alone, for a host cross-check
#   make avr GW_BAUD=500000   the serial line at 500 kbaud (serial:PORT@500000 on the host)
# The rover's drivers come from ../avr/drivers (tests/test_serial_gateway_c.py builds a copy of
# firmware/gateway and firmware/avr/drivers in the same layout).
#
# Budgets: flash 30720 bytes, the 32 KB less the 2 KB boot section the old Nano bootloader
# takes (Optiboot on the Uno and new Nanos takes 512 B). Static RAM (.data + .bss) 1024 bytes,
# half the 2 KB: the other half is the stack's (the loop's deepest chain is a few hundred bytes:
# frame buffers live on it) with room to spare, the rover's rule (50 %) on the small chip.
CC ?= gcc
PYTHON ?= python3
AVR_CC := avr-gcc
AVR_MCU := atmega328p
AVR_F_CPU := 16000000
GW_BAUD ?= 115200
FLASH_BUDGET := 30720
RAM_BUDGET := 1024
WARN := -Wall -Wextra -Werror
DRV := ../avr/drivers
AVR_CFLAGS := -mmcu=$(AVR_MCU) -Os -std=c99 -pedantic $(WARN) -I. -I$(DRV) \
	-DF_CPU=$(AVR_F_CPU)UL -DGW_BAUD=$(GW_BAUD)UL -ffunction-sections -fdata-sections
AVR_SRC := gateway.c gateway_core.c gateway_framing.c gw_uart_avr.c \
	$(DRV)/drv_nrf24.c $(DRV)/drv_spi_avr.c
HDR := gateway_core.h gateway_framing.h gw_uart_avr.h $(DRV)/drv_bus.h $(DRV)/drv_nrf24.h \
	$(DRV)/drv_spi_avr.h
AVR_OBJ := $(patsubst %.c,build/avr/%.o,$(notdir $(AVR_SRC)))
TEST_CFLAGS := -std=c99 -pedantic $(WARN) -O1 -g -I. -I$(DRV) -I../tests
TEST_SRC := gateway_core.c gateway_framing.c $(DRV)/drv_nrf24.c
vpath %.c . $(DRV)

.PHONY: host avr test sim-check clean FORCE

host: build/libgateway_framing.so

build/libgateway_framing.so: gateway_framing.c gateway_framing.h
	@mkdir -p $(@D)
	$(CC) -std=c99 -pedantic $(WARN) -O2 -fPIC -shared -o $@ gateway_framing.c

# the flags as a file: a different GW_BAUD rebuilds everything
build/avr/cflags: FORCE
	@mkdir -p $(@D)
	@echo '$(AVR_CFLAGS)' | cmp -s - $@ || echo '$(AVR_CFLAGS)' > $@

build/avr/%.o: %.c $(HDR) build/avr/cflags
	$(AVR_CC) $(AVR_CFLAGS) -fstack-usage -c $< -o $@

build/gateway.elf: $(AVR_OBJ)
	$(AVR_CC) -mmcu=$(AVR_MCU) -Wl,--gc-sections $^ -o $@

build/gateway.hex: build/gateway.elf
	avr-objcopy -O ihex -R .eeprom $< $@

avr: build/gateway.elf build/gateway.hex
	@avr-size --format=avr --mcu=$(AVR_MCU) build/gateway.elf
	@avr-size -A build/gateway.elf | awk -v fb=$(FLASH_BUDGET) -v rb=$(RAM_BUDGET) ' \
		$$1 == ".text" || $$1 == ".data" { flash += $$2 } \
		$$1 == ".data" || $$1 == ".bss" || $$1 == ".noinit" { ram += $$2 } \
		END { printf "gateway.hex: flash %d of %d bytes budget, static RAM %d of %d bytes budget\n", \
			flash, fb, ram, rb; \
			if (flash > fb || ram > rb) { print "gateway: over budget"; exit 1 } }'

build/host/test_gateway_core: tests/test_gateway_core.c $(TEST_SRC) $(HDR) ../tests/fake_nrf24.h
	@mkdir -p $(@D)
	$(CC) $(TEST_CFLAGS) $< $(TEST_SRC) -o $@ -lcmocka

test: build/host/test_gateway_core
	./build/host/test_gateway_core
	@$(MAKE) --no-print-directory sim-check

sim-check: avr
	@$(MAKE) --no-print-directory -C .. build/host/simavr_pty
	cd ../.. && $(PYTHON) -m uv run --frozen python -m firmware_tools.gateway_sim_check \
		firmware/gateway/build/gateway.elf --simavr firmware/build/host/simavr_pty

clean:
	rm -rf build
