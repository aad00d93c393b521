/* A modelled nRF24L01+ on an spi_bus, for the host tests of the code that drives one
 * (tests/test_drv_nrf24.c: the driver; gateway/tests/test_gateway_core.c: the USB gateway).
 *
 * The fake keeps the register file and the 3-deep FIFOs, answers STATUS / FIFO_STATUS like the
 * nRF24L01+ Product Specification v1.0 says (section 8.3: STATUS clocked out with every command
 * byte; table 28 register map), and logs every bus event so a test can compare the exact
 * traffic with a golden sequence. Received payloads are on pipe 0 (RX_P_NO 000), where both
 * the rover's acks and, on the gateway, the rover's packets arrive.
 *
 * The air, from the chip's side: fake_rx_arrives (a payload lands in the RX FIFO),
 * fake_tx_done (PTX: a packet acknowledged or given up) and fake_prx_packet (PRX: a packet
 * from the PTX, answered with the ACK payload at the TX FIFO's head, which leaves the FIFO
 * when the next packet confirms it: section 7.4, the transactions with ACK payload).
 *
 * Include after <cmocka.h> and drv_nrf24.h. */
#ifndef FAKE_NRF24_H
#define FAKE_NRF24_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

/* bus event tokens: a MOSI byte is its value */
#define SEL 0x10000u  /* CSN low */
#define DES 0x20000u  /* CSN high */
#define CE(v) (0x30000u | (v))
#define DLY(us) (0x40000u | (uint32_t)(us))
#define ADDR 'S', 'B', 'R', 'V', '1' /* the link's address (docs/gateway.md) */
#define FAKE_NRF24_RPD 0x09u         /* RPD register: bit 0, received power above -64 dBm */

typedef struct {
    uint8_t regs[32];
    uint8_t addr[3][5]; /* RX_ADDR_P0, RX_ADDR_P1, TX_ADDR */
    uint8_t txf[3][32], txn[3];
    uint8_t txp[3];   /* W_ACK_PAYLOAD's pipe per TX FIFO entry (W_TX_PAYLOAD: 0xFF) */
    int tx_count;
    uint8_t rxf[3][32], rxn[3];
    int rx_count;
    uint8_t flags;    /* STATUS bits 6:4 */
    uint8_t ce;
    int miso_stuck;   /* >= 0: no chip, MISO reads this */
    uint8_t plus;     /* 0: nRF24L01 without '+': FEATURE reads 0 */
    int ack_in_flight; /* PRX: index + 1 of the TX FIFO entry that went with the last ack */
    uint8_t log_off;  /* 1: keep no log (long runs) */
    /* transaction in progress */
    int idx;
    uint8_t cmd;
    uint32_t log[512];
    size_t n;
} fake_nrf;

static inline void log_ev(fake_nrf *f, uint32_t ev) {
    if (f->log_off) return;
    assert_true(f->n < sizeof f->log / sizeof f->log[0]);
    f->log[f->n++] = ev;
}

static inline uint8_t status_of(const fake_nrf *f) {
    const uint8_t p_no = f->rx_count ? 0u : 7u; /* pipe 0 */
    return (uint8_t)(f->flags | (p_no << 1) | (f->tx_count == 3 ? 1u : 0u));
}

static inline int addr_slot(uint8_t reg) {
    return reg == NRF24_RX_ADDR_P0 ? 0 : reg == 0x0Bu ? 1 : reg == NRF24_TX_ADDR ? 2 : -1;
}

static inline uint8_t reg_read(const fake_nrf *f, uint8_t reg, int k) {
    const int slot = addr_slot(reg);
    if (slot >= 0) return k < 5 ? f->addr[slot][k] : 0u;
    if (reg == NRF24_STATUS) return status_of(f);
    if (reg == NRF24_FIFO_STATUS) {
        return (uint8_t)((f->tx_count == 3) << 5 | (f->tx_count == 0) << 4 |
                         (f->rx_count == 3) << 1 | (f->rx_count == 0));
    }
    if (reg == NRF24_FEATURE && !f->plus) return 0u;
    return f->regs[reg];
}

static inline void reg_write(fake_nrf *f, uint8_t reg, int k, uint8_t v) {
    const int slot = addr_slot(reg);
    if (slot >= 0) {
        if (k < 5) f->addr[slot][k] = v;
    } else if (k == 0 && reg == NRF24_STATUS) {
        f->flags &= (uint8_t)~(v & 0x70u); /* write 1 to clear */
    } else if (k == 0) {
        f->regs[reg] = v;
    }
}

static inline void rx_pop(fake_nrf *f) {
    for (int k = 1; k < f->rx_count; ++k) {
        memcpy(f->rxf[k - 1], f->rxf[k], 32);
        f->rxn[k - 1] = f->rxn[k];
    }
    f->rx_count--;
}

static inline void tx_remove(fake_nrf *f, int at) {
    for (int k = at + 1; k < f->tx_count; ++k) {
        memcpy(f->txf[k - 1], f->txf[k], 32);
        f->txn[k - 1] = f->txn[k];
        f->txp[k - 1] = f->txp[k];
    }
    f->tx_count--;
}

static inline void tx_pop(fake_nrf *f) { tx_remove(f, 0); }

static inline void f_select(void *ctx, uint8_t active) {
    fake_nrf *f = ctx;
    log_ev(f, active ? SEL : DES);
    if (active) {
        f->idx = 0;
        return;
    }
    if (f->miso_stuck >= 0 || f->idx == 0) return;
    /* commands that act when CSN rises */
    if (f->cmd == NRF24_FLUSH_TX) {
        f->tx_count = 0;
        f->ack_in_flight = 0;
    }
    if (f->cmd == NRF24_FLUSH_RX) f->rx_count = 0;
    if (f->cmd == NRF24_R_RX_PAYLOAD && f->rx_count) rx_pop(f);
    if ((f->cmd == NRF24_W_TX_PAYLOAD || (f->cmd & 0xF8u) == NRF24_W_ACK_PAYLOAD) &&
        f->idx > 1 && f->tx_count < 3) {
        f->txp[f->tx_count] = f->cmd == NRF24_W_TX_PAYLOAD ? 0xFFu : (uint8_t)(f->cmd & 7u);
        f->txn[f->tx_count++] = (uint8_t)(f->idx - 1);
    }
}

static inline uint8_t f_transfer(void *ctx, uint8_t out) {
    fake_nrf *f = ctx;
    log_ev(f, out);
    const int k = f->idx++ - 1; /* data byte index, -1 for the command byte */
    if (f->miso_stuck >= 0) return (uint8_t)f->miso_stuck;
    if (k < 0) {
        f->cmd = out;
        return status_of(f);
    }
    const uint8_t c = f->cmd;
    if ((c & 0xE0u) == NRF24_R_REGISTER) return reg_read(f, c & 0x1Fu, k);
    if ((c & 0xE0u) == NRF24_W_REGISTER) {
        reg_write(f, c & 0x1Fu, k, out);
        return 0;
    }
    if (c == NRF24_R_RX_PL_WID) return f->rx_count ? f->rxn[0] : 0u;
    if (c == NRF24_R_RX_PAYLOAD) return f->rx_count && k < 32 ? f->rxf[0][k] : 0u;
    if ((c == NRF24_W_TX_PAYLOAD || (c & 0xF8u) == NRF24_W_ACK_PAYLOAD) && f->tx_count < 3 &&
        k < 32) {
        f->txf[f->tx_count][k] = out;
    }
    return 0;
}

static inline void f_ce(void *ctx, uint8_t high) {
    fake_nrf *f = ctx;
    log_ev(f, CE(high));
    f->ce = high;
}

static inline void f_delay(void *ctx, uint16_t us) { log_ev(ctx, DLY(us)); }

/* The chip's side of the air: an ACK payload arrives (RX_DR), a packet is acknowledged after
 * arc retransmissions (TX_DS) or given up (MAX_RT, the payload stays at the FIFO's head). */
static inline void fake_rx_arrives(fake_nrf *f, const uint8_t *data, uint8_t n) {
    assert_true(f->rx_count < 3);
    memcpy(f->rxf[f->rx_count], data, n);
    f->rxn[f->rx_count++] = n;
    f->flags |= NRF24_STATUS_RX_DR;
}

static inline void fake_tx_done(fake_nrf *f, int acked, uint8_t arc) {
    assert_true(f->tx_count > 0);
    f->regs[NRF24_OBSERVE_TX] = (uint8_t)((f->regs[NRF24_OBSERVE_TX] & 0xF0u) | arc);
    if (acked) {
        tx_pop(f);
        f->flags |= NRF24_STATUS_TX_DS;
    } else {
        f->flags |= NRF24_STATUS_MAX_RT;
    }
}

/* PRX: a new packet (data[0..n)) from the PTX on pipe 0, received with power above (rpd = 1)
 * or below the -64 dBm RPD threshold. A full RX FIFO discards it unacknowledged (the PTX
 * retransmits): returns -1. Otherwise it is stored (RX_DR), it confirms the ACK payload that
 * went with the previous ack (removed, TX_DS), and its own ack carries the oldest ACK payload
 * loaded for pipe 0, copied to ack (ack_len set; 0: an empty ack). Returns 0. */
static inline int fake_prx_packet(fake_nrf *f, const uint8_t *data, uint8_t n, uint8_t rpd,
                                  uint8_t ack[32], uint8_t *ack_len) {
    *ack_len = 0;
    if (f->rx_count == 3) return -1;
    if (f->ack_in_flight) {
        tx_remove(f, f->ack_in_flight - 1);
        f->flags |= NRF24_STATUS_TX_DS;
    }
    f->ack_in_flight = 0;
    fake_rx_arrives(f, data, n);
    f->regs[FAKE_NRF24_RPD] = rpd ? 1u : 0u;
    for (int k = 0; k < f->tx_count; ++k) {
        if (f->txp[k] != 0u) continue;
        memcpy(ack, f->txf[k], f->txn[k]);
        *ack_len = f->txn[k];
        f->ack_in_flight = k + 1;
        break;
    }
    return 0;
}

static inline void fake_init(fake_nrf *f, spi_bus *bus) {
    memset(f, 0, sizeof *f);
    f->miso_stuck = -1;
    f->plus = 1;
    /* reset values (table 28) that matter here */
    f->regs[NRF24_CONFIG] = 0x08u;
    f->regs[NRF24_EN_AA] = 0x3Fu;
    f->regs[NRF24_EN_RXADDR] = 0x03u;
    f->regs[NRF24_SETUP_AW] = 0x03u;
    f->regs[NRF24_SETUP_RETR] = 0x03u;
    f->regs[NRF24_RF_CH] = 0x02u;
    f->regs[NRF24_RF_SETUP] = 0x0Eu;
    memset(f->addr[0], 0xE7, 5);
    memset(f->addr[1], 0xC2, 5);
    memset(f->addr[2], 0xE7, 5);
    bus->ctx = f;
    bus->select = f_select;
    bus->transfer = f_transfer;
    bus->ce = f_ce;
    bus->delay_us = f_delay;
}

static inline void assert_log(const fake_nrf *f, const uint32_t *golden, size_t n) {
    for (size_t k = 0; k < n && k < f->n; ++k) {
        if (f->log[k] != golden[k]) {
            fail_msg("SPI event %zu: 0x%05x, golden 0x%05x", k, (unsigned)f->log[k],
                     (unsigned)golden[k]);
        }
    }
    assert_int_equal(f->n, n);
}

#endif /* FAKE_NRF24_H */
