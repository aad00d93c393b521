/*
 * The two LS7366R quadrature counters on the Mega's SPI, the bus the NRF24L01+ uses
 * (drv_spi_avr.h: SCK 52, MOSI 51, MISO 50; the NRF24's CSN stays on 53, the MCP2515's planned
 * CS on 48):
 *   encoder 1 (motor 1) counter SS/ = pin 46 (PL3)
 *   encoder 2 (motor 2) counter SS/ = pin 45 (PL4)
 * Each chip counts its HEDL 5540's A/B lines in x4 (2000 counts per motor turn) from its own
 * fCKi clock (10 MHz crystal); the Mega reads a snapshot of both once per tick (drv_ls7366r.h:
 * LOAD OTR on both back to back, then RD OTR on each), at LS7366R_AVR_SPI_HZ, restoring the
 * NRF24's 8 MHz after each access. Both chips and the NRF24 are SPI mode 0; the bus is used
 * from the main loop only (no interrupt handler touches it), so their transactions never
 * interleave. docs/drivers.md has the wiring, the timing and the skew between the two snapshots.
 */
#ifndef DRV_LS7366R_AVR_H
#define DRV_LS7366R_AVR_H

#include <stdint.h>

/* SCK for the counters, Hz: F_CPU / 8. A conservative choice (docs/drivers.md); 4000000 (F_CPU / 4)
 * and 8000000 (F_CPU / 2) are the other settings this driver supports. */
#ifndef LS7366R_AVR_SPI_HZ
#define LS7366R_AVR_SPI_HZ 2000000UL
#endif

/* Chip selects high (idle) then outputs, the shared SPI set up as drv_spi_avr does (call it
 * before nrf24_init: it drives the NRF24's CE low), then ls7366r_init on each chip (x4, free
 * running, 4 bytes, counts at 0). Returns the chips that answered: bit 0 encoder 1, bit 1
 * encoder 2 (3 = both). A missing chip is never read: its count stays 0. */
uint8_t ls7366r_avr_init(void);

/* Both counts for rc_inputs.encoder (counts[0] motor 1, counts[1] motor 2), int32 modulo 2^32;
 * a chip that failed its init reads as 0. ~0.1 ms of SPI at 2 MHz (12 bytes). */
void ls7366r_avr_read(int32_t counts[2]);

/* Both status registers (LS7366R_STR_*; 0 for a missing chip). */
void ls7366r_avr_status(uint8_t status[2]);

#endif /* DRV_LS7366R_AVR_H */
