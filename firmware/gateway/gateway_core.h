/* The USB radio gateway's loop, pure part (docs/gateway.md): the NRF24 as PRX on the
 * rover's link, received payloads out to the host as PAYLOAD frames, the host's PAYLOAD
 * frames queued and loaded as ACK payloads for the rover's next packets, and a STATUS frame
 * every GW_STATUS_PERIOD_MS with the radio's counters.
 *
 * No hardware and no clock here: the radio is reached through an spi_bus (drv_bus.h; on the
 * Nano drv_spi_avr.c, in the host tests the modelled chip of tests/fake_nrf24.h), bytes for
 * the host go to a gw_sink, and every call takes the time `now_ms` (ms since boot, wrapping
 * modulo 2^32) from its caller. gateway.c wires it to the ATmega328P.
 *
 * Radio: nrf24_init's link (channel 76, 250 kbps, address "SBRV1", CRC 16, dynamic payloads,
 * ACK payloads, auto-ack on pipe 0, ARD 1500 us / ARC 15 as the rover), then switched to PRX
 * (PRIM_RX) and listening. The address sits on pipe 0, where nrf24_init writes it: a pipe is a
 * slot inside the chip, the air carries only the address, so the rover cannot tell.
 */
#ifndef GATEWAY_CORE_H
#define GATEWAY_CORE_H

#include <stddef.h>
#include <stdint.h>

#include "drv_bus.h"
#include "drv_nrf24.h"
#include "gateway_framing.h"

#define GW_STATUS_PERIOD_MS 100u /* STATUS_PERIOD_S in protocol/gateway_framing.py */
#define GW_STALE_MS 500u         /* waiting ACK payloads are dropped after this rover silence */
#define GW_QUEUE 8u              /* host payloads waiting for a TX FIFO slot */
#define GW_TX_FIFO 3u            /* the nRF24's TX FIFO: ACK payloads loaded */
#define GW_RPD_WINDOW 64u        /* received packets behind link_quality */
#define GW_RADIO_RETRY_MS 1000u  /* an absent or reset radio: configured again this often */
#define GW_ACK_PIPE 0u
#define GW_NRF24_RPD 0x09u       /* RPD register (table 28): bit 0, carrier above -64 dBm */
#define GW_FIFO_TX_FULL 0x20u    /* FIFO_STATUS bits */
#define GW_FIFO_TX_EMPTY 0x10u
#define GW_FIFO_RX_FULL 0x02u
#define GW_CONFIG_PRX                                                                       \
    (NRF24_CONFIG_EN_CRC | NRF24_CONFIG_CRCO | NRF24_CONFIG_PWR_UP | NRF24_CONFIG_PRIM_RX)

/* Where the frames for the host go: write() takes n bytes and returns when it has them all
 * (on the Nano it blocks while the UART's ring is full: the RX FIFO then fills and the chip
 * stops acknowledging, so the rover retransmits: back-pressure, nothing is dropped here). */
typedef struct {
    void *ctx;
    void (*write)(void *ctx, const uint8_t *data, uint8_t n);
} gw_sink;

typedef struct {
    nrf24 radio;
    const spi_bus *bus;
    gw_sink out;
    gw_decoder host_rx;
    gw_status st;
    uint8_t radio_ok;    /* configured as PRX and still reads so */
    uint8_t tx_seq;      /* seq of the next frame to the host */
    uint8_t fifo_loaded; /* ACK payloads in the TX FIFO, 0..3 (see gateway_core.c) */
    uint8_t queue[GW_QUEUE][GW_MAX_PAYLOAD];
    uint8_t queue_len[GW_QUEUE];
    uint8_t queue_head, queue_count;
    uint8_t rpd_bits[GW_RPD_WINDOW / 8u];
    uint8_t rpd_n, rpd_next, rpd_ones;
    uint32_t boot_ms, last_status_ms, last_rover_ms, last_radio_try_ms;
} gw_core;

/* Configure the chip on bus as the link's PRX (nrf24_init, then PRIM_RX with CE high).
 * DRV_OK, or DRV_ERR_DEVICE when no nRF24L01+ answers. The chip needs 100 ms after power-on
 * first. */
int gw_radio_start_prx(nrf24 *radio, const spi_bus *bus);

/* Start the gateway at now_ms: counters at 0, the radio configured (an absent radio is
 * retried every GW_RADIO_RETRY_MS; the gateway reports meanwhile, radio_ok clear). */
void gw_core_init(gw_core *g, const spi_bus *bus, gw_sink out, uint32_t now_ms);

/* One byte from the host. A whole PAYLOAD frame (1..32 bytes) is queued for the rover, or
 * counted in fifo_drops when GW_QUEUE payloads already wait; rejected frames are counted in
 * host_bad_frames; a STATUS frame from the host means nothing and is ignored. */
void gw_core_host_byte(gw_core *g, uint8_t byte);

/* One pass of the loop at now_ms: radio results, received payloads to the host, queued
 * payloads into the TX FIFO, waiting payloads dropped after GW_STALE_MS of rover silence,
 * the STATUS frame when due. Call it as often as possible (every packet's ACK payload is
 * loaded here). */
void gw_core_step(gw_core *g, uint32_t now_ms);

/* The STATUS body as the next report would send it at now_ms. */
void gw_core_status(const gw_core *g, uint32_t now_ms, gw_status *out);

#endif /* GATEWAY_CORE_H */
