# HIL over CAN (include/rover_hil_can.h), included by firmware/Makefile.
#   build/host/rover_hil      the host-built firmware as a HIL board on an slcan line (pty)
#   build/host/test_hil_can   its cmocka tests (frame codec, assembler, board, slcan), run by
#                             `make test` with the others
HIL_SRC := hil/hil_can.c hil/hil_board.c
HIL_HDR := include/rover_hil_can.h

host: build/host/rover_hil

build/host/rover_hil: hil/rover_hil.c $(HIL_SRC) $(SRC) $(HDR) $(HIL_HDR)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS_COMMON) -O2 -Isrc hil/rover_hil.c $(HIL_SRC) $(SRC) -o $@ -lm

build/host/test_hil_can: tests/test_hil_can.c $(HIL_SRC) $(SRC) $(HDR) $(HIL_HDR) $(TEST_HDR)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS_COMMON) -O1 -g -Isrc -DHIL_VECTORS='"../tests/data/hil_can_vectors.txt"' \
		$< $(HIL_SRC) $(SRC) -o $@ -lcmocka -lm

# The MCP2515 driver's host tests need the HIL codec for their round trip (an explicit rule:
# it wins over the generic test_drv_% one).
build/host/test_drv_mcp2515: tests/test_drv_mcp2515.c $(SRC) $(DRV_SRC) $(HIL_SRC) $(HDR) \
		$(DRV_HDR) $(HIL_HDR) $(TEST_HDR)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS_COMMON) -O1 -g -Isrc -Iavr/drivers $< $(SRC) $(DRV_SRC) $(HIL_SRC) -o $@ \
		-lcmocka -lm

# build/avr/rover_hil.elf, .hex: the Mega as the HIL board (avr/main_hil.c: hil_board behind
# the MCP2515 on SPI, CS 48, INT5); `make avr` builds it with its size report.
HIL_AVR_SRC := avr/main_hil.c avr/mavlink_avr.c $(SRC) $(HIL_SRC) avr/drivers/drv_spi_avr.c \
	$(wildcard avr/drivers/drv_mcp2515*.c)
HIL_AVR_OBJ := $(patsubst %.c,build/avr/hil/%.o,$(notdir $(HIL_AVR_SRC)))
vpath %.c hil

build/avr/hil/%.o: %.c $(AVR_HDR) $(HIL_HDR)
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_CFLAGS) -fstack-usage -c $< -o $@

build/avr/rover_hil.elf: $(HIL_AVR_OBJ) $(AVR_SHA_OBJ)
	$(AVR_CC) -mmcu=$(AVR_MCU) $(AVR_LDFLAGS) $^ -o $@ -lm

avr-hil: build/avr/rover_hil.elf build/avr/rover_hil.hex
	@PYTHONPATH=.. $(PYTHON) -m firmware_tools.size_report $< --mcu $(AVR_MCU) \
		--ram-budget-pct $(AVR_RAM_BUDGET_PCT) --su-dir build/avr/hil

avr: avr-hil
.PHONY: avr-hil
