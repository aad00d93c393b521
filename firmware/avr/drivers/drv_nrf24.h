/*
 * nRF24L01+ driver, register level (Nordic nRF24L01+ Product Specification v1.0, section 8
 * SPI commands, section 9 register map), over an spi_bus (drv_bus.h).
 *
 * Role: the rover is the PTX (primary transmitter), the USB gateway the PRX
 * (docs/gateway.md, protocol/nrf24.py): the rover sends its telemetry in data packets, each
 * auto-acknowledged and retransmitted up to ARC times; the ground's bytes come back in the ACK
 * payloads the gateway loads, and land in the rover's RX FIFO like received packets.
 * Defaults (nrf24_config_default) equal the gateway's: channel 76 (2476 MHz), 250 kbps,
 * 5-byte address "SBRV1" (the gateway's reading pipe 1; on the rover TX_ADDR and RX_ADDR_P0,
 * which must match for the acks), ARD 1500 us / ARC 15 (RF24 setRetries(5, 15)), CRC 16 bit,
 * dynamic payloads and ACK payloads on, -12 dBm (the gateway's RF24_PA_LOW).
 *
 * Operation: nrf24_init leaves the chip powered up as PTX with CE held high (Standby-II with an
 * empty TX FIFO): every payload written with nrf24_send goes on air at once, back to back with
 * those already queued (3-deep TX FIFO). The main loop calls nrf24_poll (TX results: sent,
 * lost after ARC retransmissions, retries) and then nrf24_receive until it returns 0 (the ACK
 * payloads). After MAX_RT the TX FIFO is flushed (as RF24's write() does): the failed payload
 * and any queued behind it are lost, and the MAVLink parser at the far end resynchronises.
 * The chip needs 100 ms after power-on (Tpor) before nrf24_init. An nRF24L01 without "+" (no
 * FEATURE register before ACTIVATE) is refused at init.
 */
#ifndef DRV_NRF24_H
#define DRV_NRF24_H

#include <stdint.h>

#include "drv_bus.h"

/* SPI commands (table 16) */
#define NRF24_R_REGISTER 0x00u   /* | register, 1..5 data bytes read */
#define NRF24_W_REGISTER 0x20u   /* | register, 1..5 data bytes written */
#define NRF24_R_RX_PAYLOAD 0x61u
#define NRF24_W_TX_PAYLOAD 0xA0u
#define NRF24_FLUSH_TX 0xE1u
#define NRF24_FLUSH_RX 0xE2u
#define NRF24_R_RX_PL_WID 0x60u
#define NRF24_W_ACK_PAYLOAD 0xA8u /* | pipe 0..5 */
#define NRF24_NOP 0xFFu

/* Registers (table 28) */
#define NRF24_CONFIG 0x00u
#define NRF24_EN_AA 0x01u
#define NRF24_EN_RXADDR 0x02u
#define NRF24_SETUP_AW 0x03u
#define NRF24_SETUP_RETR 0x04u
#define NRF24_RF_CH 0x05u
#define NRF24_RF_SETUP 0x06u
#define NRF24_STATUS 0x07u
#define NRF24_OBSERVE_TX 0x08u
#define NRF24_RX_ADDR_P0 0x0Au
#define NRF24_TX_ADDR 0x10u
#define NRF24_FIFO_STATUS 0x17u
#define NRF24_DYNPD 0x1Cu
#define NRF24_FEATURE 0x1Du

/* Bits */
#define NRF24_CONFIG_EN_CRC 0x08u
#define NRF24_CONFIG_CRCO 0x04u    /* 2-byte CRC */
#define NRF24_CONFIG_PWR_UP 0x02u
#define NRF24_CONFIG_PRIM_RX 0x01u
#define NRF24_STATUS_RX_DR 0x40u
#define NRF24_STATUS_TX_DS 0x20u
#define NRF24_STATUS_MAX_RT 0x10u
#define NRF24_STATUS_RX_P_NO 0x0Eu /* 0x0E: RX FIFO empty */
#define NRF24_STATUS_TX_FULL 0x01u
#define NRF24_RF_DR_LOW 0x20u
#define NRF24_RF_DR_HIGH 0x08u
#define NRF24_FEATURE_EN_DPL 0x04u
#define NRF24_FEATURE_EN_ACK_PAY 0x02u
#define NRF24_AW_5_BYTES 0x03u

#define NRF24_MAX_PAYLOAD 32u
#define NRF24_ADDR_LEN 5u
#define NRF24_POWER_UP_US 5000u /* Tpd2stby: 1.5 ms, 4.5 ms with a high-ESR crystal; RF24: 5 */

enum nrf24_air_rate { NRF24_250KBPS = 0, NRF24_1MBPS = 1, NRF24_2MBPS = 2 };
/* RF_PWR (RF_SETUP bits 2:1): -18, -12, -6, 0 dBm */
enum nrf24_power { NRF24_PA_MIN = 0, NRF24_PA_LOW = 1, NRF24_PA_HIGH = 2, NRF24_PA_MAX = 3 };

typedef struct {
    uint8_t channel;  /* RF_CH, 0..125: 2400 + channel MHz */
    uint8_t air_rate; /* enum nrf24_air_rate */
    uint8_t power;    /* enum nrf24_power */
    uint8_t ard;      /* auto retransmit delay, (ard + 1) x 250 us, 0..15 */
    uint8_t arc;      /* auto retransmit count, 0..15 */
    uint8_t address[NRF24_ADDR_LEN]; /* in SPI order, least significant byte first */
} nrf24_config;

typedef struct {
    const spi_bus *bus;
    uint8_t status;      /* STATUS as the last command clocked it out */
    uint8_t pad[3];
    /* per poll, not per packet (docs/drivers.md): link-quality indications, not exact tallies */
    uint32_t sent;       /* polls that found TX_DS: payloads acknowledged */
    uint32_t lost;       /* polls that found MAX_RT: transmissions given up, TX FIFO flushed */
    uint32_t retries;    /* OBSERVE_TX ARC_CNT as each of those polls found it */
    uint32_t received;   /* ACK payloads read */
    uint32_t rx_dropped; /* RX payloads with an impossible width, flushed */
} nrf24;

/* Fill c with the gateway's settings (see above). */
void nrf24_config_default(nrf24_config *c);

/* The RF_SETUP value for c (air rate and output power bits). */
uint8_t nrf24_rf_setup(const nrf24_config *c);

/* Configure the chip as PTX from c, power it up and raise CE. Returns DRV_OK;
 * DRV_ERR_DEVICE when a read-back differs (no chip on the bus: MISO floats or is stuck, or
 * an nRF24L01 without FEATURE), or when c is out of range. */
int nrf24_init(nrf24 *d, const spi_bus *bus, const nrf24_config *c);

/* One register: write value / return its value. */
void nrf24_write_reg(nrf24 *d, uint8_t reg, uint8_t value);
uint8_t nrf24_read_reg(nrf24 *d, uint8_t reg);

/* Queue one payload (1..32 bytes) for transmission. Returns DRV_OK, DRV_ERR_BUSY when the TX
 * FIFO is full (try after the next nrf24_poll), DRV_ERR_DEVICE for a bad length. */
int nrf24_send(nrf24 *d, const uint8_t *data, uint8_t n);

/* Read STATUS and settle the TX results: counts sent / lost / retries, flushes the TX FIFO
 * after MAX_RT, clears TX_DS and MAX_RT. Returns the STATUS read (NRF24_STATUS_* bits). */
uint8_t nrf24_poll(nrf24 *d);

/* The next received payload (an ACK payload from the gateway) into buf; returns its length
 * (1..32), or 0 when the RX FIFO is empty (per the last STATUS seen: call nrf24_poll first).
 * A payload whose R_RX_PL_WID is 0 or above 32 is corrupt: the RX FIFO is flushed (datasheet
 * 7.3.4), rx_dropped counts it, 0 is returned. */
uint8_t nrf24_receive(nrf24 *d, uint8_t buf[NRF24_MAX_PAYLOAD]);

/* PRX only (the gateway's role; for completeness): load an ACK payload for pipe. */
int nrf24_write_ack_payload(nrf24 *d, uint8_t pipe, const uint8_t *data, uint8_t n);

#endif /* DRV_NRF24_H */
