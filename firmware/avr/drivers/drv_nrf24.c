/* nRF24L01+ driver, pure part: SPI command sequences over an spi_bus. */
#include "drv_nrf24.h"

static const uint8_t DEFAULT_ADDRESS[NRF24_ADDR_LEN] = {'S', 'B', 'R', 'V', '1'};

void nrf24_config_default(nrf24_config *c) {
    c->channel = 76u;
    c->air_rate = NRF24_250KBPS;
    c->power = NRF24_PA_LOW;
    c->ard = 5u; /* 1500 us */
    c->arc = 15u;
    for (uint8_t k = 0; k < NRF24_ADDR_LEN; ++k) c->address[k] = DEFAULT_ADDRESS[k];
}

uint8_t nrf24_rf_setup(const nrf24_config *c) {
    /* RF_DR_LOW:RF_DR_HIGH = 1:0 250 kbps, 0:0 1 Mbps, 0:1 2 Mbps (table 28, RF_SETUP) */
    const uint8_t rate = c->air_rate == NRF24_250KBPS ? NRF24_RF_DR_LOW
                         : c->air_rate == NRF24_2MBPS ? NRF24_RF_DR_HIGH
                                                      : 0u;
    return (uint8_t)(rate | (uint8_t)((c->power & 3u) << 1));
}

/* One SPI transaction: command byte, then n data bytes out (out NULL: NOP bytes) and in
 * (in NULL: discarded). The STATUS register comes back with the command byte. */
static uint8_t command(nrf24 *d, uint8_t cmd, const uint8_t *out, uint8_t *in, uint8_t n) {
    const spi_bus *b = d->bus;
    b->select(b->ctx, 1u);
    d->status = b->transfer(b->ctx, cmd);
    for (uint8_t k = 0; k < n; ++k) {
        const uint8_t r = b->transfer(b->ctx, out ? out[k] : NRF24_NOP);
        if (in) in[k] = r;
    }
    b->select(b->ctx, 0u);
    return d->status;
}

void nrf24_write_reg(nrf24 *d, uint8_t reg, uint8_t value) {
    command(d, (uint8_t)(NRF24_W_REGISTER | (reg & 0x1Fu)), &value, 0, 1u);
}

uint8_t nrf24_read_reg(nrf24 *d, uint8_t reg) {
    uint8_t v = 0;
    command(d, (uint8_t)(NRF24_R_REGISTER | (reg & 0x1Fu)), 0, &v, 1u);
    return v;
}

int nrf24_init(nrf24 *d, const spi_bus *bus, const nrf24_config *c) {
    d->bus = bus;
    d->status = 0;
    d->pad[0] = d->pad[1] = d->pad[2] = 0;
    d->sent = d->lost = d->retries = d->received = d->rx_dropped = 0;
    if (c->channel > 125u || c->air_rate > NRF24_2MBPS || c->power > NRF24_PA_MAX ||
        c->ard > 15u || c->arc > 15u) {
        return DRV_ERR_DEVICE;
    }
    bus->ce(bus->ctx, 0u);
    /* powered down while configuring: PTX, CRC 2 bytes, every interrupt source on IRQ */
    nrf24_write_reg(d, NRF24_CONFIG, NRF24_CONFIG_EN_CRC | NRF24_CONFIG_CRCO);
    nrf24_write_reg(d, NRF24_SETUP_RETR, (uint8_t)((c->ard << 4) | c->arc));
    nrf24_write_reg(d, NRF24_RF_SETUP, nrf24_rf_setup(c));
    nrf24_write_reg(d, NRF24_RF_CH, c->channel);
    nrf24_write_reg(d, NRF24_SETUP_AW, NRF24_AW_5_BYTES);
    /* a chip that is there reads back what it was told (MISO floating or stuck reads 0x00 or
     * 0xFF: neither is 0x03) */
    if (nrf24_read_reg(d, NRF24_SETUP_AW) != NRF24_AW_5_BYTES) return DRV_ERR_DEVICE;
    command(d, NRF24_W_REGISTER | NRF24_RX_ADDR_P0, c->address, 0, NRF24_ADDR_LEN);
    command(d, NRF24_W_REGISTER | NRF24_TX_ADDR, c->address, 0, NRF24_ADDR_LEN);
    nrf24_write_reg(d, NRF24_EN_AA, 0x01u);     /* ENAA_P0: the acks arrive on pipe 0 */
    nrf24_write_reg(d, NRF24_EN_RXADDR, 0x01u); /* ERX_P0 */
    nrf24_write_reg(d, NRF24_FEATURE, NRF24_FEATURE_EN_DPL | NRF24_FEATURE_EN_ACK_PAY);
    nrf24_write_reg(d, NRF24_DYNPD, 0x01u);     /* DPL_P0 */
    if (nrf24_read_reg(d, NRF24_FEATURE) != (NRF24_FEATURE_EN_DPL | NRF24_FEATURE_EN_ACK_PAY)) {
        return DRV_ERR_DEVICE;
    }
    nrf24_write_reg(d, NRF24_STATUS,
                    NRF24_STATUS_RX_DR | NRF24_STATUS_TX_DS | NRF24_STATUS_MAX_RT);
    command(d, NRF24_FLUSH_RX, 0, 0, 0u);
    command(d, NRF24_FLUSH_TX, 0, 0, 0u);
    nrf24_write_reg(d, NRF24_CONFIG,
                    NRF24_CONFIG_EN_CRC | NRF24_CONFIG_CRCO | NRF24_CONFIG_PWR_UP);
    bus->delay_us(bus->ctx, NRF24_POWER_UP_US);
    bus->ce(bus->ctx, 1u); /* Standby-II: transmits whenever the TX FIFO holds a payload */
    return DRV_OK;
}

int nrf24_send(nrf24 *d, const uint8_t *data, uint8_t n) {
    if (n < 1u || n > NRF24_MAX_PAYLOAD) return DRV_ERR_DEVICE;
    if (command(d, NRF24_NOP, 0, 0, 0u) & NRF24_STATUS_TX_FULL) return DRV_ERR_BUSY;
    command(d, NRF24_W_TX_PAYLOAD, data, 0, n);
    return DRV_OK;
}

uint8_t nrf24_poll(nrf24 *d) {
    const uint8_t st = command(d, NRF24_NOP, 0, 0, 0u);
    const uint8_t tx = (uint8_t)(st & (NRF24_STATUS_TX_DS | NRF24_STATUS_MAX_RT));
    if (tx) {
        d->retries += nrf24_read_reg(d, NRF24_OBSERVE_TX) & 0x0Fu; /* ARC_CNT */
        if (st & NRF24_STATUS_TX_DS) d->sent++;
        if (st & NRF24_STATUS_MAX_RT) {
            d->lost++;
            command(d, NRF24_FLUSH_TX, 0, 0, 0u);
        }
        nrf24_write_reg(d, NRF24_STATUS, tx); /* write 1 to clear */
        d->status = st;                       /* what this poll saw, not the clear's echo */
    }
    return st;
}

uint8_t nrf24_receive(nrf24 *d, uint8_t buf[NRF24_MAX_PAYLOAD]) {
    if ((d->status & NRF24_STATUS_RX_P_NO) == NRF24_STATUS_RX_P_NO) return 0u; /* empty */
    uint8_t width = 0;
    command(d, NRF24_R_RX_PL_WID, 0, &width, 1u);
    if (width < 1u || width > NRF24_MAX_PAYLOAD) {
        command(d, NRF24_FLUSH_RX, 0, 0, 0u);
        nrf24_write_reg(d, NRF24_STATUS, NRF24_STATUS_RX_DR);
        d->rx_dropped++;
        d->status = (uint8_t)(d->status | NRF24_STATUS_RX_P_NO); /* flushed: empty now */
        return 0u;
    }
    command(d, NRF24_R_RX_PAYLOAD, 0, buf, width);
    /* read, then clear RX_DR (8.5, RX_DR); the STATUS clocked out with the clear has RX_P_NO
     * of the next payload, or 111 when the FIFO is now empty */
    nrf24_write_reg(d, NRF24_STATUS, NRF24_STATUS_RX_DR);
    d->received++;
    return width;
}

int nrf24_write_ack_payload(nrf24 *d, uint8_t pipe, const uint8_t *data, uint8_t n) {
    if (pipe > 5u || n < 1u || n > NRF24_MAX_PAYLOAD) return DRV_ERR_DEVICE;
    if (command(d, NRF24_NOP, 0, 0, 0u) & NRF24_STATUS_TX_FULL) return DRV_ERR_BUSY;
    command(d, (uint8_t)(NRF24_W_ACK_PAYLOAD | pipe), data, 0, n);
    return DRV_OK;
}
