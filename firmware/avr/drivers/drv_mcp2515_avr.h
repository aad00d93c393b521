/*
 * The MCP2515 CAN controller on the Mega's SPI (drv_spi_avr.h: SCK 52, MOSI 51, MISO 50, the
 * NRF24's 8 MHz, mode 0; the MCP2515 takes up to 10 MHz, DS20001801's SPI timing):
 *   CS  = pin 48 (PL1), driven high before it becomes an output;
 *   INT = pin 3 (PE5, INT5), input with pull-up; the chip holds it low while an enabled
 *         CANINTF flag (RX0IF / RX1IF here) is set, so the interrupt is level-triggered (low
 *         level): a second frame that lands while the first is read keeps it low and is
 *         served on the next entry, where a falling edge would have been missed.
 * The receive path: the program's ISR(INT5_vect) calls mcp2515_avr_service(), which empties
 * the chip's two buffers into a ring of frames (the caller's storage) that the main loop drains
 * with mcp2515_avr_pop(). Everything else on the SPI from the main loop (send, error polls)
 * runs with INT5 masked, so the ISR's transactions never interleave with it. A program that
 * also drives the NRF24 or the LS7366R counters from its main loop must mask INT5 around
 * those accesses as well (the HIL image has neither).
 */
#ifndef DRV_MCP2515_AVR_H
#define DRV_MCP2515_AVR_H

#include <stdint.h>

#include "drv_mcp2515.h"

/* Orders a pair read in one service (mcp2515_hil_order for the HIL frame set); may be 0. */
typedef void (*mcp2515_avr_order_fn)(mcp2515_frame f[2], uint8_t n);

/* CS and INT pins, the shared SPI (spi_avr_init: also drives the NRF24's CSN high and CE
 * low), mcp2515_init(c), then INT5 enabled on a low level. ring: ring_len frames (a power of
 * two, 2..128) the receive ring lives in, kept by the caller for good. Call with interrupts
 * on or off; the ISR must exist. DRV_OK, or DRV_ERR_DEVICE (no chip, or it refused the
 * configuration: INT5 stays off; a bad ring_len). */
int mcp2515_avr_init(const mcp2515_config *c, mcp2515_avr_order_fn order, mcp2515_frame *ring,
                     uint8_t ring_len);

/* From ISR(INT5_vect): the waiting frames into the ring (a full ring counts the frame in
 * mcp2515_avr_ring_lost and drops it, which frees the chip's buffer either way). */
void mcp2515_avr_service(void);

/* The oldest received frame into *f: 1, or 0 when none is waiting. Main loop only. */
uint8_t mcp2515_avr_pop(mcp2515_frame *f);

/* mcp2515_send on TXB txb with INT5 masked. */
int mcp2515_avr_send(uint8_t txb, const mcp2515_frame *f);

/* mcp2515_poll_errors with INT5 masked. */
void mcp2515_avr_poll_errors(void);

/* The driver's counters (the ISR updates the rx fields: read them as a debugger would). */
const mcp2515_stats *mcp2515_avr_stats(void);

/* Frames dropped because the ring was full. */
uint16_t mcp2515_avr_ring_lost(void);

#endif /* DRV_MCP2515_AVR_H */
