/*
 * LSI/CSI LS7366R 32-bit quadrature counter, register level, over an spi_bus (drv_bus.h): one
 * chip per HEDL 5540 encoder, so the counting is done in hardware at up to the chip's count
 * frequency (40 MHz at 5 V) and the Mega only reads a snapshot once per tick. This replaces
 * the pin-change decoder (drv_quad), whose 194-cycle handler tops out at ~82 500 edges/s for
 * both encoders (0.40 m/s of shell speed; the rover needs 206 000 edges/s per m/s).
 *
 * Datasheet: LSI/CSI LS7366R, "32-bit quadrature counter with serial interface".
 * SPI mode 0, MSB first, slave only. A transmission cycle starts with SS/ falling and ends
 * with SS/ rising; the first byte is always the instruction (IR), bytes 2..5 are data. The IR
 * byte (datasheet "IR" figure and table 1):
 *   B7 B6  function   00 CLR, 01 RD, 10 WR, 11 LOAD
 *   B5 B4 B3 register 001 MDR0, 010 MDR1, 011 DTR, 100 CNTR, 101 OTR, 110 STR (000/111 none)
 *   B2 B1 B0          don't care (sent as 0)
 * CLR MDR0/MDR1/CNTR/STR clears it to zero; RD MDR0/MDR1/OTR/STR shifts it out on MISO (RD
 * CNTR copies CNTR to OTR first); WR MDR0/MDR1/DTR takes the data bytes from MOSI; LOAD CNTR
 * copies DTR to CNTR, LOAD OTR copies CNTR to OTR "in parallel" (a snapshot that does not
 * disturb the counting). Multi-byte registers go MSB first, as many bytes as MDR1 configures
 * (4 here). Read and write cannot be combined in one cycle: a new instruction needs SS/ to
 * rise and fall again.
 *
 * The count as the rest of the firmware takes it: CNTR is a free-running 32-bit up/down
 * counter (modulo 2^32), handed over as int32_t two's complement (rc_inputs.encoder), the
 * same representation as drv_quad and the twin's encoder model (sim/sensors.py: floor(motor
 * angle / 2 pi * 2000)) and SB_ENCODERS's int32 fields; the core only differences counts
 * (wrap_diff), so the wrap is invisible.
 */
#ifndef DRV_LS7366R_H
#define DRV_LS7366R_H

#include <stdint.h>

#include "drv_bus.h"

/* IR function, bits 7:6 */
#define LS7366R_CLR 0x00u
#define LS7366R_RD 0x40u
#define LS7366R_WR 0x80u
#define LS7366R_LOAD 0xC0u
/* IR register, bits 5:3 */
#define LS7366R_MDR0 0x08u
#define LS7366R_MDR1 0x10u
#define LS7366R_DTR 0x18u
#define LS7366R_CNTR 0x20u
#define LS7366R_OTR 0x28u
#define LS7366R_STR 0x30u

/* MDR0 (mode register 0) */
#define LS7366R_MDR0_NON_QUAD 0x00u   /* B1:B0 count mode: A = clock, B = direction */
#define LS7366R_MDR0_QUAD_X1 0x01u
#define LS7366R_MDR0_QUAD_X2 0x02u
#define LS7366R_MDR0_QUAD_X4 0x03u    /* every edge of A or B is a count */
#define LS7366R_MDR0_FREE_RUN 0x00u   /* B3:B2 00 free-running (01 single, 10 range, 11 mod-n) */
#define LS7366R_MDR0_INDEX_OFF 0x00u  /* B5:B4 00 index disabled (01 load CNTR, 10 reset, 11 OTR) */
#define LS7366R_MDR0_INDEX_SYNC 0x40u /* B6 synchronous index (0 = asynchronous) */
#define LS7366R_MDR0_FILTER_DIV2 0x80u /* B7 filter clock = fCKi / 2 (0: fCKi / 1) */

/* MDR1 (mode register 1) */
#define LS7366R_MDR1_BYTES_4 0x00u    /* B1:B0 counter width: 00 4, 01 3, 10 2, 11 1 byte */
#define LS7366R_MDR1_COUNT_OFF 0x04u  /* B2 1 = counting disabled */
#define LS7366R_MDR1_FLAG_IDX 0x10u   /* B4..B7: FLAG/ on index, compare, borrow, carry */
#define LS7366R_MDR1_FLAG_CMP 0x20u
#define LS7366R_MDR1_FLAG_BW 0x40u
#define LS7366R_MDR1_FLAG_CY 0x80u

/* STR (status register): CY BW CMP IDX CEN PLS U/D S, bit 7 to bit 0 */
#define LS7366R_STR_CY 0x80u  /* carry: CNTR overflowed (latched) */
#define LS7366R_STR_BW 0x40u  /* borrow: CNTR underflowed (latched) */
#define LS7366R_STR_CMP 0x20u /* CNTR = DTR (latched) */
#define LS7366R_STR_IDX 0x10u /* index latched */
#define LS7366R_STR_CEN 0x08u /* counting enabled */
#define LS7366R_STR_PLS 0x04u /* power loss (latched at power-up): the chip was reset */
#define LS7366R_STR_UD 0x02u  /* last count direction: 1 up */
#define LS7366R_STR_S 0x01u   /* sign */

/* The rover's set-up: x4 quadrature (2000 counts per HEDL turn, as counts_per_turn), free
 * running, index disabled, filter clock = fCKi; 4-byte counter, counting enabled, no flags. */
#define LS7366R_MDR0_ROVER                                                                      \
    (LS7366R_MDR0_QUAD_X4 | LS7366R_MDR0_FREE_RUN | LS7366R_MDR0_INDEX_OFF)
#define LS7366R_MDR1_ROVER (LS7366R_MDR1_BYTES_4)

/* Set up one chip: WR MDR0, WR MDR1, read both back, CLR CNTR, CLR STR. DRV_OK, or
 * DRV_ERR_DEVICE when MDR0 or MDR1 does not read back as written (no chip on this select: MISO
 * floats to 0xFF or is pulled to 0x00; MDR0 = 0x03 is neither). */
int ls7366r_init(const spi_bus *bus, uint8_t mdr0, uint8_t mdr1);

/* CLR CNTR: the count to 0. */
void ls7366r_clear(const spi_bus *bus);

/* LOAD OTR: snapshot CNTR into OTR (one byte; the counting goes on). */
void ls7366r_latch(const spi_bus *bus);

/* RD OTR: the last snapshot, 4 bytes MSB first, as int32 modulo 2^32. */
int32_t ls7366r_read_otr(const spi_bus *bus);

/* RD STR: the status byte (LS7366R_STR_*). */
uint8_t ls7366r_status(const spi_bus *bus);

/* CLR STR: the latched status flags to 0. */
void ls7366r_clear_status(const spi_bus *bus);

/* 4 bytes as they come off MISO (MSB first) to the int32 count (two's complement, mod 2^32). */
int32_t ls7366r_count_from_bytes(const uint8_t bytes[4]);

/* Both encoders for one tick: LOAD OTR on encoder 1, LOAD OTR on encoder 2 (back to back: the
 * snapshots are one 1-byte transaction apart, docs/drivers.md has the skew in us), then RD OTR on
 * each. counts[0] = encoder 1 (motor 1), counts[1] = encoder 2 (motor 2). */
void ls7366r_read_pair(const spi_bus *enc1, const spi_bus *enc2, int32_t counts[2]);

#endif /* DRV_LS7366R_H */
