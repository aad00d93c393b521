/*
 * Microchip MCP2515 stand-alone CAN controller, register level, over an spi_bus (drv_bus.h).
 * Datasheet: MCP2515 Stand-Alone CAN Controller with SPI Interface, DS20001801 (J). Every
 * register address below is from its register map (table 11-1); the SPI instruction set is
 * its table 12-1; bit layouts are those of its register descriptions, cited by number.
 *
 * SPI mode 0 (or 3), MSB first, up to 10 MHz; one instruction per chip-select cycle: CS low,
 * the instruction byte, its address / data bytes, CS high. Sequential READ and WRITE
 * auto-increment the address. READ RX BUFFER clears the buffer's CANINTF.RXnIF when CS rises
 * (section 12.4), so reading a frame and releasing its buffer is one transaction.
 *
 * Standard (11-bit) data frames only: that is what the HIL frame set of rover_hil_can.h uses.
 * A received extended or remote frame is counted and dropped (the filters below take standard
 * frames only, so none should get through).
 */
#ifndef DRV_MCP2515_H
#define DRV_MCP2515_H

#include <stdint.h>

#include "drv_bus.h"

/* ---- SPI instructions (table 12-1) ------------------------------------------------------ */
#define MCP2515_SPI_RESET 0xC0u
#define MCP2515_SPI_READ 0x03u        /* 0x03, address, data out ... */
#define MCP2515_SPI_WRITE 0x02u       /* 0x02, address, data in ... */
#define MCP2515_SPI_BIT_MODIFY 0x05u  /* 0x05, address, mask, data */
#define MCP2515_SPI_READ_STATUS 0xA0u /* section 12.8: the byte below, repeated */
#define MCP2515_SPI_RX_STATUS 0xB0u   /* section 12.9 */
#define MCP2515_SPI_LOAD_TX 0x40u     /* 0100 0abc: 0x40 TXB0SIDH, 0x42 TXB1SIDH, 0x44 TXB2SIDH
                                       * (+1: start at TXBnD0) */
#define MCP2515_SPI_RTS 0x80u         /* 1000 0nnn: bit n requests TXBn */
#define MCP2515_SPI_READ_RX 0x90u     /* 1001 0nm0: 0x90 RXB0SIDH, 0x94 RXB1SIDH (+2: RXBnD0) */

/* ---- registers (table 11-1) --------------------------------------------------------------- */
#define MCP2515_RXF0SIDH 0x00u /* RXFnSIDH: n 0..2 at 0x00, 0x04, 0x08; 3..5 at 0x10, 0x14, 0x18 */
#define MCP2515_RXF3SIDH 0x10u
#define MCP2515_BFPCTRL 0x0Cu
#define MCP2515_TXRTSCTRL 0x0Du
#define MCP2515_CANSTAT 0x0Eu  /* also at 0x1E, 0x2E, ... 0x7E */
#define MCP2515_CANCTRL 0x0Fu  /* also at 0x1F, ... 0x7F */
#define MCP2515_TEC 0x1Cu
#define MCP2515_REC 0x1Du
#define MCP2515_RXM0SIDH 0x20u
#define MCP2515_RXM1SIDH 0x24u
#define MCP2515_CNF3 0x28u
#define MCP2515_CNF2 0x29u
#define MCP2515_CNF1 0x2Au
#define MCP2515_CANINTE 0x2Bu
#define MCP2515_CANINTF 0x2Cu
#define MCP2515_EFLG 0x2Du
#define MCP2515_TXB0CTRL 0x30u /* TXBnCTRL at 0x30, 0x40, 0x50; SIDH +1, SIDL +2, DLC +5, D0 +6 */
#define MCP2515_RXB0CTRL 0x60u /* RXBnCTRL at 0x60, 0x70; SIDH +1, SIDL +2, DLC +5, D0 +6 */
#define MCP2515_RXB1CTRL 0x70u

/* CANCTRL (register 10-1): REQOP2:0 bits 7:5, ABAT 4, OSM 3, CLKEN 2, CLKPRE1:0 */
#define MCP2515_MODE_MASK 0xE0u
#define MCP2515_MODE_NORMAL 0x00u
#define MCP2515_MODE_SLEEP 0x20u
#define MCP2515_MODE_LOOPBACK 0x40u
#define MCP2515_MODE_LISTEN 0x60u
#define MCP2515_MODE_CONFIG 0x80u /* after reset */
/* CANSTAT (register 10-2): OPMOD2:0 bits 7:5 (same codes), ICOD2:0 bits 3:1 */

/* CANINTE / CANINTF (registers 7-1, 7-2) */
#define MCP2515_INT_RX0 0x01u
#define MCP2515_INT_RX1 0x02u
#define MCP2515_INT_TX0 0x04u
#define MCP2515_INT_TX1 0x08u
#define MCP2515_INT_TX2 0x10u
#define MCP2515_INT_ERR 0x20u
#define MCP2515_INT_WAK 0x40u
#define MCP2515_INT_MERR 0x80u

/* EFLG (register 6-3) */
#define MCP2515_EFLG_EWARN 0x01u
#define MCP2515_EFLG_RXWAR 0x02u
#define MCP2515_EFLG_TXWAR 0x04u
#define MCP2515_EFLG_RXEP 0x08u
#define MCP2515_EFLG_TXEP 0x10u
#define MCP2515_EFLG_TXBO 0x20u   /* bus-off: TEC reached 256 */
#define MCP2515_EFLG_RX0OVR 0x40u /* a frame arrived for RXB0 while it was full: lost */
#define MCP2515_EFLG_RX1OVR 0x80u /* ... for RXB1 */

/* TXBnCTRL (register 3-1): ABTF 6, MLOA 5, TXERR 4, TXREQ 3, TXP1:0 */
#define MCP2515_TXB_TXREQ 0x08u
/* RXB0CTRL (register 4-1): RXM1:0 bits 6:5, RXRTR 3, BUKT 2, BUKT1 1, FILHIT0 0;
 * RXB1CTRL (register 4-2): RXM1:0 bits 6:5, RXRTR 3, FILHIT2:0 */
#define MCP2515_RXM_FILTERS 0x00u /* receive the frames that pass the masks / filters */
#define MCP2515_RXM_ANY 0x60u     /* masks and filters off: receive everything */
#define MCP2515_RXB0_BUKT 0x04u   /* RXB0 full: a frame it accepts rolls over into RXB1 */
/* SIDL of a buffer (registers 3-4, 4-5): SID2:0 bits 7:5, SRR 4 (RX: remote), IDE 3,
 * EID17:16 1:0. DLC (registers 3-7, 4-8): RTR 6, DLC3:0. RXFnSIDL (register 4-11): EXIDE 3. */
#define MCP2515_SIDL_IDE 0x08u
#define MCP2515_SIDL_SRR 0x10u
#define MCP2515_DLC_RTR 0x40u

/* READ STATUS byte (section 12.8) */
#define MCP2515_STAT_RX0IF 0x01u
#define MCP2515_STAT_RX1IF 0x02u
#define MCP2515_STAT_TX0REQ 0x04u
#define MCP2515_STAT_TX0IF 0x08u
#define MCP2515_STAT_TX1REQ 0x10u
#define MCP2515_STAT_TX1IF 0x20u
#define MCP2515_STAT_TX2REQ 0x40u
#define MCP2515_STAT_TX2IF 0x80u

/* ---- bit timing (section 5) ---------------------------------------------------------------- */

/* 500 kbit/s from the module's 8 MHz crystal (docs/hil.md's wiring). A bit is SyncSeg + PropSeg
 * + PS1 + PS2 time quanta, TQ = 2 (BRP + 1) / Fosc (equation 5-1):
 *   BRP = 0: TQ = 2 / 8 MHz = 250 ns; 2 us / 250 ns = 8 TQ per bit, exactly 500 000 bit/s;
 *   SyncSeg 1 (fixed), PropSeg 2, PS1 3, PS2 2: 1 + 2 + 3 + 2 = 8;
 *   sample point after SyncSeg + PropSeg + PS1 = 6 TQ: 6 / 8 = 75.0 % (with 8 TQ the latest
 *     legal point: PS2 is at least 2 TQ, section 5.3);
 *   SJW 1 TQ; checks of section 5.3: PropSeg + PS1 = 5 >= PS2 = 2; PS2 = 2 > SJW = 1 and
 *     PS2 >= 2 (the information processing time); PropSeg 500 ns is the room for the round
 *     trip through both transceivers and the cable (a bench bus of a few metres; the TJA1050's
 *     loop delay was not checked against its datasheet here: lengthen PropSeg with BRP 0 and
 *     16 MHz if a long bus needs it).
 * Registers:
 *   CNF1 (register 5-1) = SJW1:0 << 6 | BRP5:0 = 0 << 6 | 0 = 0x00 (SJW = 1 TQ, BRP = 0)
 *   CNF2 (register 5-2) = BTLMODE 1 << 7 | SAM 0 << 6 | PHSEG1 (3 - 1) << 3 | PRSEG (2 - 1)
 *                       = 0x80 | 0x10 | 0x01 = 0x91 (PS2 from CNF3, one sample per bit)
 *   CNF3 (register 5-3) = SOF 0 << 7 | WAKFIL 0 << 6 | PHSEG2 (2 - 1) = 0x01 */
#define MCP2515_FOSC_HZ 8000000UL
#define MCP2515_CNF1_500K_8MHZ 0x00u
#define MCP2515_CNF2_500K_8MHZ 0x91u
#define MCP2515_CNF3_500K_8MHZ 0x01u

/* The bit timing that CNF1..3 give at fosc_hz (decoded from the register fields). */
typedef struct {
    uint32_t tq_ns;           /* time quantum, ns (rounded) */
    uint8_t tq_per_bit;       /* 1 + prop + ps1 + ps2 */
    uint8_t prop, ps1, ps2, sjw; /* TQ */
    uint16_t sample_permille; /* sample point, per mille of the bit */
    uint32_t bitrate_bps;     /* bit/s (fosc / (2 (BRP + 1) tq_per_bit), rounded down) */
    uint8_t exact;            /* 1 when that division has no remainder */
} mcp2515_timing;

/* Decodes the CNF registers into *t. Returns DRV_OK, or DRV_ERR_DEVICE when the timing breaks
 * a rule of section 5.3 (PS2 < 2, PS2 > PropSeg + PS1, SJW > PS2, BTLMODE 0 unsupported here). */
int mcp2515_timing_of(uint32_t fosc_hz, uint8_t cnf1, uint8_t cnf2, uint8_t cnf3,
                      mcp2515_timing *t);

/* ---- configuration ------------------------------------------------------------------------- */

typedef struct {
    uint8_t cnf1, cnf2, cnf3;
    uint8_t accept_all; /* 1: RXM = 11 on both buffers (masks and filters off) */
    uint8_t rollover;   /* 1: BUKT (RXB0 full -> RXB1) */
    uint16_t mask[2];   /* RXM0 (RXB0), RXM1 (RXB1): 11-bit, 1 = the bit must match */
    uint16_t filter[6]; /* RXF0, RXF1 (RXB0), RXF2..RXF5 (RXB1): 11-bit standard ids */
    uint8_t caninte;    /* CANINTE: which flags pull INT low (MCP2515_INT_*) */
} mcp2515_config;

/* One standard data frame. */
typedef struct {
    uint16_t id; /* 11 bit */
    uint8_t dlc; /* 0..8 */
    uint8_t data[8];
} mcp2515_frame;

/* What the driver counted (saturating is not needed: 32 bits at 2 kframes/s is 24 days). */
typedef struct {
    uint32_t rx_frames;      /* frames handed out */
    uint32_t rx_dropped;     /* remote or extended frames: not handed out */
    uint32_t rx0_overflows;  /* EFLG.RX0OVR seen (each clears it) */
    uint32_t rx1_overflows;  /* EFLG.RX1OVR seen */
    uint32_t tx_frames;      /* frames requested */
    uint32_t tx_busy;        /* sends refused: the buffer's TXREQ still set */
    uint32_t bus_off_events; /* EFLG.TXBO rising edges */
    uint8_t tec, rec, eflg;  /* last read of TEC, REC, EFLG */
} mcp2515_stats;

/* ---- SPI primitives (one CS cycle each) ------------------------------------------------- */

void mcp2515_write(const spi_bus *bus, uint8_t addr, const uint8_t *data, uint8_t n);
void mcp2515_read(const spi_bus *bus, uint8_t addr, uint8_t *data, uint8_t n);
uint8_t mcp2515_read_reg(const spi_bus *bus, uint8_t addr);
void mcp2515_bit_modify(const spi_bus *bus, uint8_t addr, uint8_t mask, uint8_t value);
uint8_t mcp2515_read_status(const spi_bus *bus); /* MCP2515_STAT_* */
/* RX STATUS (section 12.9): bits 7:6 buffers full, 4:3 frame type, 2:0 filter hit */
uint8_t mcp2515_rx_status(const spi_bus *bus);

/* Standard id <-> SIDH, SIDL (IDE 0). */
void mcp2515_sid_encode(uint16_t id, uint8_t *sidh, uint8_t *sidl);
uint16_t mcp2515_sid_decode(uint8_t sidh, uint8_t sidl);

/* RESET, 100 us for the oscillator start-up timer (128 Tosc = 16 us at 8 MHz), CANSTAT must
 * read configuration mode. DRV_OK or DRV_ERR_DEVICE (no chip: MISO 0xFF or 0x00). */
int mcp2515_reset(const spi_bus *bus);

/* reset; CNF3, CNF2, CNF1 in one sequential write; the filters and masks; RXB0CTRL, RXB1CTRL;
 * CANINTF cleared, CANINTE; CANCTRL normal mode (one-shot off, CLKOUT off); reads back CNF1..3
 * and CANSTAT, which must say normal mode. DRV_OK, or DRV_ERR_DEVICE (absent chip, a CNF that
 * does not read back, the mode not taken). */
int mcp2515_init(const spi_bus *bus, const mcp2515_config *c);

/* One frame into TXB txb (0..2): READ STATUS; DRV_ERR_BUSY (and stats->tx_busy) when its
 * TXREQ is still set; else LOAD TX BUFFER (SIDH, SIDL, EID8, EID0, DLC, data) and RTS. */
int mcp2515_send(const spi_bus *bus, uint8_t txb, const mcp2515_frame *f, mcp2515_stats *s);

/* The frames waiting: READ STATUS, then READ RX BUFFER of RXB0 and of RXB1 if full (13 bytes
 * each; the read frees the buffer). out[0] gets RXB0's, out[1] RXB1's, in that order (the
 * order they arrived in when RXB1's rolled over from RXB0). Returns how many (0..2); remote
 * and extended frames are dropped and counted. A caller whose filters put one stream into
 * both buffers orders the pair itself (drv_mcp2515_hil.h does for the HIL sample frames). */
uint8_t mcp2515_receive(const spi_bus *bus, mcp2515_frame out[2], mcp2515_stats *s);

/* TEC, REC (one sequential READ from 0x1C) and EFLG into *s; RX0OVR / RX1OVR counted and
 * cleared (BIT MODIFY, the only EFLG bits that can be written), TXBO edges counted. */
void mcp2515_poll_errors(const spi_bus *bus, mcp2515_stats *s);

#endif /* DRV_MCP2515_H */
