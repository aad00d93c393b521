/*
 * The MCP2515 set up for the HIL frame set of rover_hil_can.h: 500 kbit/s at 8 MHz, acceptance
 * of exactly the plant->board ids, and the order of a pair of received sample frames.
 *
 * Filters (an 11-bit id passes a buffer when (id ^ filter) & mask == 0 for one of its filters,
 * DS20001801 section 4.5 and table 4-2):
 *   RXB0: mask RXM0 0x7F9, filters RXF0 = RXF1 = 0x101          -> 0x101, 0x103, 0x105, 0x107
 *   RXB1: mask RXM1 0x7FF, filters RXF2 0x102, RXF3 0x104, RXF4 0x106, RXF5 0x300
 *                                                               -> 0x102, 0x104, 0x106, 0x300
 * i.e. PEND_GYRO .. TICK and MAVLINK_UP and nothing else: the board's own ids (0x010, 0x200,
 * 0x201, 0x301) and every other node's never wake the Mega. No single mask takes the seven
 * sample ids without 0x100 as well, so the samples alternate between the buffers, which the
 * plant sends in id order: a reader one frame behind finds the next frame's buffer empty.
 * RXB0 rolls over into RXB1 when full (BUKT). Both buffers full means the reader fell behind;
 * the pair is then put in arrival order by its sample keys (mcp2515_hil_order).
 */
#ifndef DRV_MCP2515_HIL_H
#define DRV_MCP2515_HIL_H

#include <stdint.h>

#include "drv_mcp2515.h"
#include "rover_hil_can.h"

/* The HIL configuration above: CNF 500 kbit/s at 8 MHz, filters, BUKT, RX0IE | RX1IE. */
void mcp2515_hil_config(mcp2515_config *c);

/* Puts the n (0..2) frames one mcp2515_receive returned in arrival order. Two sample frames
 * (HIL_ID_PEND_GYRO..HIL_ID_TICK, 8 bytes) are ordered by their seq (byte HIL_SEQ_BYTE, mod
 * 256: the plant sends sets in seq order), then by id (it sends a set in id order); any other
 * pair stays RXB0 first (its streams are independent, or RXB1's rolled over from RXB0). */
void mcp2515_hil_order(mcp2515_frame f[2], uint8_t n);

/* The same frame as the HIL HAL's type. */
void mcp2515_hil_to_frame(const mcp2515_frame *in, hil_frame *out);
void mcp2515_hil_from_frame(const hil_frame *in, mcp2515_frame *out);

#endif /* DRV_MCP2515_HIL_H */
