/* MCP2515 CAN controller: SPI instruction sequences (drv_mcp2515.h has the registers and the
 * datasheet references). */
#include "drv_mcp2515.h"

#define RESET_WAIT_US 100u   /* oscillator start-up timer: 128 Tosc = 16 us at 8 MHz */
#define MODE_POLLS 10u       /* a mode request waits for the bus to be idle (11 bits, 22 us) */
#define MODE_POLL_US 10u
#define RX_HEADER 5u         /* SIDH, SIDL, EID8, EID0, DLC */

static void begin(const spi_bus *bus, uint8_t ins) {
    bus->select(bus->ctx, 1);
    (void)bus->transfer(bus->ctx, ins);
}

static void end(const spi_bus *bus) { bus->select(bus->ctx, 0); }

void mcp2515_write(const spi_bus *bus, uint8_t addr, const uint8_t *data, uint8_t n) {
    begin(bus, MCP2515_SPI_WRITE);
    (void)bus->transfer(bus->ctx, addr);
    for (uint8_t k = 0; k < n; ++k) (void)bus->transfer(bus->ctx, data[k]);
    end(bus);
}

void mcp2515_read(const spi_bus *bus, uint8_t addr, uint8_t *data, uint8_t n) {
    begin(bus, MCP2515_SPI_READ);
    (void)bus->transfer(bus->ctx, addr);
    for (uint8_t k = 0; k < n; ++k) data[k] = bus->transfer(bus->ctx, 0x00u);
    end(bus);
}

uint8_t mcp2515_read_reg(const spi_bus *bus, uint8_t addr) {
    uint8_t v = 0;
    mcp2515_read(bus, addr, &v, 1);
    return v;
}

static void write_reg(const spi_bus *bus, uint8_t addr, uint8_t v) {
    mcp2515_write(bus, addr, &v, 1);
}

void mcp2515_bit_modify(const spi_bus *bus, uint8_t addr, uint8_t mask, uint8_t value) {
    begin(bus, MCP2515_SPI_BIT_MODIFY);
    (void)bus->transfer(bus->ctx, addr);
    (void)bus->transfer(bus->ctx, mask);
    (void)bus->transfer(bus->ctx, value);
    end(bus);
}

static uint8_t status_ins(const spi_bus *bus, uint8_t ins) {
    begin(bus, ins);
    const uint8_t v = bus->transfer(bus->ctx, 0x00u);
    end(bus);
    return v;
}

uint8_t mcp2515_read_status(const spi_bus *bus) { return status_ins(bus, MCP2515_SPI_READ_STATUS); }

uint8_t mcp2515_rx_status(const spi_bus *bus) { return status_ins(bus, MCP2515_SPI_RX_STATUS); }

void mcp2515_sid_encode(uint16_t id, uint8_t *sidh, uint8_t *sidl) {
    *sidh = (uint8_t)((id >> 3) & 0xFFu);
    *sidl = (uint8_t)((id & 0x07u) << 5); /* IDE 0: standard */
}

uint16_t mcp2515_sid_decode(uint8_t sidh, uint8_t sidl) {
    return (uint16_t)((uint16_t)sidh << 3 | (uint16_t)(sidl >> 5));
}

int mcp2515_timing_of(uint32_t fosc_hz, uint8_t cnf1, uint8_t cnf2, uint8_t cnf3,
                      mcp2515_timing *t) {
    const uint32_t brp = (uint32_t)(cnf1 & 0x3Fu);
    t->sjw = (uint8_t)((cnf1 >> 6) + 1u);
    t->ps1 = (uint8_t)(((cnf2 >> 3) & 0x07u) + 1u);
    t->prop = (uint8_t)((cnf2 & 0x07u) + 1u);
    t->ps2 = (uint8_t)((cnf3 & 0x07u) + 1u);
    t->tq_per_bit = (uint8_t)(1u + t->prop + t->ps1 + t->ps2);
    const uint32_t div = 2u * (brp + 1u) * t->tq_per_bit; /* Fosc clocks per bit */
    t->bitrate_bps = fosc_hz / div;
    t->exact = (uint8_t)(fosc_hz % div == 0u);
    const uint32_t fosc_khz = fosc_hz / 1000u;
    t->tq_ns = fosc_khz ? (2u * (brp + 1u) * 1000000u + fosc_khz / 2u) / fosc_khz : 0u;
    t->sample_permille = (uint16_t)((1u + t->prop + t->ps1) * 1000u / t->tq_per_bit);
    if (!(cnf2 & 0x80u)) return DRV_ERR_DEVICE; /* BTLMODE 0: PS2 implied; not used here */
    if (t->ps2 < 2u || t->ps2 > t->prop + t->ps1 || t->sjw > t->ps2) return DRV_ERR_DEVICE;
    if (t->tq_per_bit < 5u || t->tq_per_bit > 25u || fosc_khz == 0u) return DRV_ERR_DEVICE;
    return DRV_OK;
}

int mcp2515_reset(const spi_bus *bus) {
    begin(bus, MCP2515_SPI_RESET);
    end(bus);
    bus->delay_us(bus->ctx, RESET_WAIT_US);
    const uint8_t st = mcp2515_read_reg(bus, MCP2515_CANSTAT);
    return (st & MCP2515_MODE_MASK) == MCP2515_MODE_CONFIG ? DRV_OK : DRV_ERR_DEVICE;
}

/* n 11-bit ids as RXFnSIDH, SIDL (EXIDE 0: standard frames only), EID8, EID0 = 0. */
static void write_ids(const spi_bus *bus, uint8_t addr, const uint16_t *ids, uint8_t n) {
    uint8_t buf[12];
    for (uint8_t k = 0; k < n; ++k) {
        mcp2515_sid_encode(ids[k], &buf[4u * k], &buf[4u * k + 1u]);
        buf[4u * k + 2u] = 0u;
        buf[4u * k + 3u] = 0u;
    }
    mcp2515_write(bus, addr, buf, (uint8_t)(4u * n));
}

int mcp2515_init(const spi_bus *bus, const mcp2515_config *c) {
    if (mcp2515_reset(bus) != DRV_OK) return DRV_ERR_DEVICE;
    const uint8_t cnf[3] = {c->cnf3, c->cnf2, c->cnf1}; /* 0x28 CNF3, 0x29 CNF2, 0x2A CNF1 */
    mcp2515_write(bus, MCP2515_CNF3, cnf, 3);
    write_ids(bus, MCP2515_RXF0SIDH, &c->filter[0], 3); /* RXF0..RXF2: 0x00..0x0B */
    write_ids(bus, MCP2515_RXF3SIDH, &c->filter[3], 3); /* RXF3..RXF5: 0x10..0x1B */
    write_ids(bus, MCP2515_RXM0SIDH, c->mask, 2);       /* RXM0, RXM1: 0x20..0x27 */
    const uint8_t rxm = c->accept_all ? MCP2515_RXM_ANY : MCP2515_RXM_FILTERS;
    write_reg(bus, MCP2515_RXB0CTRL, (uint8_t)(rxm | (c->rollover ? MCP2515_RXB0_BUKT : 0u)));
    write_reg(bus, MCP2515_RXB1CTRL, rxm);
    const uint8_t ints[2] = {c->caninte, 0x00u}; /* CANINTE, then CANINTF cleared */
    mcp2515_write(bus, MCP2515_CANINTE, ints, 2);
    uint8_t back[3];
    mcp2515_read(bus, MCP2515_CNF3, back, 3);
    if (back[0] != cnf[0] || back[1] != cnf[1] || back[2] != cnf[2]) return DRV_ERR_DEVICE;
    write_reg(bus, MCP2515_CANCTRL, MCP2515_MODE_NORMAL); /* one-shot off, CLKOUT off */
    for (uint8_t k = 0; k < MODE_POLLS; ++k) {
        if ((mcp2515_read_reg(bus, MCP2515_CANSTAT) & MCP2515_MODE_MASK) == MCP2515_MODE_NORMAL)
            return DRV_OK;
        bus->delay_us(bus->ctx, MODE_POLL_US);
    }
    return DRV_ERR_DEVICE;
}

int mcp2515_send(const spi_bus *bus, uint8_t txb, const mcp2515_frame *f, mcp2515_stats *s) {
    if (txb > 2u || f->dlc > 8u || f->id > 0x7FFu) return DRV_ERR_DEVICE;
    if (mcp2515_read_status(bus) & (uint8_t)(MCP2515_STAT_TX0REQ << (2u * txb))) {
        s->tx_busy++;
        return DRV_ERR_BUSY;
    }
    uint8_t sidh, sidl;
    mcp2515_sid_encode(f->id, &sidh, &sidl);
    begin(bus, (uint8_t)(MCP2515_SPI_LOAD_TX | (uint8_t)(txb << 1)));
    (void)bus->transfer(bus->ctx, sidh);
    (void)bus->transfer(bus->ctx, sidl);
    (void)bus->transfer(bus->ctx, 0x00u); /* EID8 */
    (void)bus->transfer(bus->ctx, 0x00u); /* EID0 */
    (void)bus->transfer(bus->ctx, f->dlc); /* RTR 0: a data frame */
    for (uint8_t k = 0; k < f->dlc; ++k) (void)bus->transfer(bus->ctx, f->data[k]);
    end(bus);
    begin(bus, (uint8_t)(MCP2515_SPI_RTS | (uint8_t)(1u << txb)));
    end(bus);
    s->tx_frames++;
    return DRV_OK;
}

/* READ RX BUFFER of RXBn from SIDH: the header, then as many data bytes as its DLC says (the
 * rest of the 13 need not be clocked); CS rising frees the buffer. 1 when *f is a standard
 * data frame. */
static int read_rx(const spi_bus *bus, uint8_t n, mcp2515_frame *f, mcp2515_stats *s) {
    uint8_t h[RX_HEADER];
    begin(bus, (uint8_t)(MCP2515_SPI_READ_RX | (uint8_t)(n << 2)));
    for (uint8_t k = 0; k < RX_HEADER; ++k) h[k] = bus->transfer(bus->ctx, 0x00u);
    uint8_t dlc = (uint8_t)(h[4] & 0x0Fu);
    if (dlc > 8u) dlc = 8u; /* DLC 9..15 mean 8 bytes (ISO 11898-1) */
    for (uint8_t k = 0; k < dlc; ++k) f->data[k] = bus->transfer(bus->ctx, 0x00u);
    end(bus);
    if (h[1] & (MCP2515_SIDL_IDE | MCP2515_SIDL_SRR)) {
        s->rx_dropped++;
        return 0;
    }
    f->id = mcp2515_sid_decode(h[0], h[1]);
    f->dlc = dlc;
    for (uint8_t k = dlc; k < 8u; ++k) f->data[k] = 0u;
    s->rx_frames++;
    return 1;
}

uint8_t mcp2515_receive(const spi_bus *bus, mcp2515_frame out[2], mcp2515_stats *s) {
    const uint8_t st = mcp2515_read_status(bus);
    uint8_t n = 0;
    if ((st & MCP2515_STAT_RX0IF) && read_rx(bus, 0, &out[n], s)) n++;
    if ((st & MCP2515_STAT_RX1IF) && read_rx(bus, 1, &out[n], s)) n++;
    return n;
}

void mcp2515_poll_errors(const spi_bus *bus, mcp2515_stats *s) {
    uint8_t ec[2];
    mcp2515_read(bus, MCP2515_TEC, ec, 2); /* 0x1C TEC, 0x1D REC */
    s->tec = ec[0];
    s->rec = ec[1];
    const uint8_t eflg = mcp2515_read_reg(bus, MCP2515_EFLG);
    if (eflg & MCP2515_EFLG_RX0OVR) s->rx0_overflows++;
    if (eflg & MCP2515_EFLG_RX1OVR) s->rx1_overflows++;
    if (eflg & (MCP2515_EFLG_RX0OVR | MCP2515_EFLG_RX1OVR))
        mcp2515_bit_modify(bus, MCP2515_EFLG, MCP2515_EFLG_RX0OVR | MCP2515_EFLG_RX1OVR, 0x00u);
    if ((eflg & MCP2515_EFLG_TXBO) && !(s->eflg & MCP2515_EFLG_TXBO)) s->bus_off_events++;
    s->eflg = eflg;
}
