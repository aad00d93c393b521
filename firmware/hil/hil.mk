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
