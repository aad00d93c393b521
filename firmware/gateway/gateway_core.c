/* The USB radio gateway's loop, pure part: see gateway_core.h and docs/gateway.md. */
#include "gateway_core.h"

#include <string.h>

int gw_radio_start_prx(nrf24 *radio, const spi_bus *bus) {
    nrf24_config c;
    nrf24_config_default(&c);
    const int r = nrf24_init(radio, bus, &c);
    if (r != DRV_OK) return r;
    /* nrf24_init leaves a PTX in Standby-II with an empty TX FIFO: nothing went on air.
     * CE low, PRIM_RX, CE high: listening after 130 us (Tstby2a). */
    bus->ce(bus->ctx, 0u);
    nrf24_write_reg(radio, NRF24_CONFIG, GW_CONFIG_PRX);
    bus->ce(bus->ctx, 1u);
    return nrf24_read_reg(radio, NRF24_CONFIG) == GW_CONFIG_PRX ? DRV_OK : DRV_ERR_DEVICE;
}

/* FLUSH_TX: drv_nrf24 issues it only after MAX_RT, which a PRX never sees; one command byte */
static void flush_tx(gw_core *g) {
    const spi_bus *b = g->bus;
    b->select(b->ctx, 1u);
    (void)b->transfer(b->ctx, NRF24_FLUSH_TX);
    b->select(b->ctx, 0u);
}

static void try_radio(gw_core *g, uint32_t now_ms) {
    g->last_radio_try_ms = now_ms;
    g->st.max_rt += g->fifo_loaded; /* a lost chip's ACK payloads: gone with it */
    g->radio_ok = gw_radio_start_prx(&g->radio, g->bus) == DRV_OK;
    g->fifo_loaded = 0;
}

void gw_core_init(gw_core *g, const spi_bus *bus, gw_sink out, uint32_t now_ms) {
    memset(g, 0, sizeof *g);
    g->bus = bus;
    g->out = out;
    gw_decoder_init(&g->host_rx);
    g->boot_ms = g->last_status_ms = g->last_rover_ms = now_ms;
    try_radio(g, now_ms);
}

static void send_frame(gw_core *g, uint8_t type, const uint8_t *body, uint8_t len) {
    uint8_t wire[GW_MAX_WIRE];
    const uint8_t n = (uint8_t)gw_encode_frame(type, g->tx_seq++, body, len, wire);
    g->out.write(g->out.ctx, wire, n);
}

static void rpd_push(gw_core *g, uint8_t above) {
    const uint8_t byte = (uint8_t)(g->rpd_next >> 3), bit = (uint8_t)(1u << (g->rpd_next & 7u));
    if (g->rpd_n == GW_RPD_WINDOW) {
        if (g->rpd_bits[byte] & bit) g->rpd_ones--; /* the oldest leaves the window */
    } else {
        g->rpd_n++;
    }
    if (above) {
        g->rpd_bits[byte] |= bit;
        g->rpd_ones++;
    } else {
        g->rpd_bits[byte] &= (uint8_t)~bit;
    }
    g->rpd_next = (uint8_t)((g->rpd_next + 1u) % GW_RPD_WINDOW);
}

void gw_core_host_byte(gw_core *g, uint8_t byte) {
    gw_frame f;
    if (!gw_decoder_feed(&g->host_rx, byte, &f) || f.type != GW_FRAME_PAYLOAD) return;
    if (g->queue_count == GW_QUEUE) {
        g->st.fifo_drops++;
        return;
    }
    const uint8_t slot = (uint8_t)((g->queue_head + g->queue_count) % GW_QUEUE);
    memcpy(g->queue[slot], f.body, f.body_len); /* 1..32: the decoder rejects the rest */
    g->queue_len[slot] = f.body_len;
    g->queue_count++;
}

/* fifo_loaded: +1 per ACK payload loaded, -1 per TX_DS (the PRX sets it when the rover's next
 * packet confirms the ACK payload that went with the previous ack: datasheet 7.4); TX_DS
 * flags merge when two confirmations fall between two polls, so FIFO_STATUS pins the count
 * at its ends (TX_EMPTY: 0, TX_FULL: 3). It only feeds queue_free_pct: loading itself asks
 * the chip (nrf24_write_ack_payload refuses on TX_FULL). */
static void service_radio(gw_core *g, uint32_t now_ms) {
    const uint8_t st = nrf24_poll(&g->radio);
    if ((st & NRF24_STATUS_TX_DS) && g->fifo_loaded) g->fifo_loaded--;
    const uint8_t fifo = nrf24_read_reg(&g->radio, NRF24_FIFO_STATUS);
    if (fifo & GW_FIFO_TX_EMPTY) {
        g->fifo_loaded = 0;
    } else if (fifo & GW_FIFO_TX_FULL) {
        g->fifo_loaded = GW_TX_FIFO;
    } else if (g->fifo_loaded == 0u || g->fifo_loaded == GW_TX_FIFO) {
        g->fifo_loaded = g->fifo_loaded ? GW_TX_FIFO - 1u : 1u;
    }
    /* every pass empties the RX FIFO: found full = filled up once since the last pass. A full
     * RX FIFO leaves the rover's packets unacknowledged; the rover retransmits or gives up
     * (its own PTX counters) */
    if (fifo & GW_FIFO_RX_FULL) g->st.rx_overflows++;

    uint8_t buf[NRF24_MAX_PAYLOAD];
    uint8_t n;
    while ((n = nrf24_receive(&g->radio, buf)) != 0u) {
        /* RPD belongs to the latest packet on air, not to the one read: the same for a
         * steady link, as RF24's testRPD() */
        rpd_push(g, nrf24_read_reg(&g->radio, GW_NRF24_RPD) & 1u);
        g->st.rx_packets++;
        g->last_rover_ms = now_ms;
        send_frame(g, GW_FRAME_PAYLOAD, buf, n);
    }

    while (g->queue_count &&
           nrf24_write_ack_payload(&g->radio, GW_ACK_PIPE, g->queue[g->queue_head],
                                   g->queue_len[g->queue_head]) == DRV_OK) {
        g->queue_head = (uint8_t)((g->queue_head + 1u) % GW_QUEUE);
        g->queue_count--;
        if (g->fifo_loaded < GW_TX_FIFO) g->fifo_loaded++;
        g->st.tx_packets++;
    }
}

/* The rover has not transmitted for GW_STALE_MS: what waits is an old command, which must not
 * reach it late; given up and counted in max_rt. */
static void drop_stale(gw_core *g, uint32_t now_ms) {
    if (now_ms - g->last_rover_ms < GW_STALE_MS) return;
    if (g->queue_count == 0u && g->fifo_loaded == 0u) return;
    g->st.max_rt += (uint32_t)g->queue_count + g->fifo_loaded;
    g->queue_count = 0;
    g->fifo_loaded = 0;
    if (g->radio_ok) flush_tx(g);
}

void gw_core_status(const gw_core *g, uint32_t now_ms, gw_status *out) {
    *out = g->st;
    out->version = GW_STATUS_VERSION;
    out->flags = g->radio_ok ? GW_FLAG_RADIO_OK : 0u; /* role bit clear: PRX */
    out->max_payload = GW_MAX_PAYLOAD;
    const uint8_t room = GW_QUEUE + GW_TX_FIFO;
    const uint8_t used = (uint8_t)(g->queue_count + g->fifo_loaded);
    out->queue_free_pct = (uint8_t)(100u * (uint8_t)(room - used) / room);
    out->link_quality = g->rpd_n ? (uint8_t)((254u * g->rpd_ones) / g->rpd_n) : 255u;
    out->reserved = 0;
    out->uptime_ms = now_ms - g->boot_ms;
    out->retries = 0; /* a PRX re-sends ACK payloads without telling its MCU (docs/gateway.md) */
    out->host_bad_frames = gw_decoder_bad_total(&g->host_rx);
}

void gw_core_step(gw_core *g, uint32_t now_ms) {
    if (g->radio_ok) service_radio(g, now_ms);
    drop_stale(g, now_ms);
    if (now_ms - g->last_status_ms < GW_STATUS_PERIOD_MS) return;
    g->last_status_ms += GW_STATUS_PERIOD_MS;
    if (now_ms - g->last_status_ms >= GW_STATUS_PERIOD_MS) g->last_status_ms = now_ms; /* late */
    /* still the PRX we configured? A chip that lost power reads CONFIG 0x08, none 0x00/0xFF */
    if (g->radio_ok && nrf24_read_reg(&g->radio, NRF24_CONFIG) != GW_CONFIG_PRX) g->radio_ok = 0;
    if (!g->radio_ok && now_ms - g->last_radio_try_ms >= GW_RADIO_RETRY_MS) try_radio(g, now_ms);
    gw_status s;
    gw_core_status(g, now_ms, &s);
    uint8_t body[GW_STATUS_LEN];
    gw_status_pack(&s, body);
    send_frame(g, GW_FRAME_STATUS, body, GW_STATUS_LEN);
}
