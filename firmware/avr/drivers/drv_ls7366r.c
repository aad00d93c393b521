/* LS7366R quadrature counter: SPI instruction sequences (drv_ls7366r.h has the IR layout). */
#include "drv_ls7366r.h"

/* One transmission cycle: SS/ low, the instruction, n data bytes out (and in), SS/ high. */
static void cycle(const spi_bus *bus, uint8_t ir, const uint8_t *out, uint8_t *in, uint8_t n) {
    bus->select(bus->ctx, 1);
    (void)bus->transfer(bus->ctx, ir);
    for (uint8_t k = 0; k < n; ++k) {
        const uint8_t b = bus->transfer(bus->ctx, out ? out[k] : 0x00u);
        if (in) in[k] = b;
    }
    bus->select(bus->ctx, 0);
}

static void write1(const spi_bus *bus, uint8_t reg, uint8_t v) {
    cycle(bus, (uint8_t)(LS7366R_WR | reg), &v, 0, 1);
}

static uint8_t read1(const spi_bus *bus, uint8_t reg) {
    uint8_t v = 0;
    cycle(bus, (uint8_t)(LS7366R_RD | reg), 0, &v, 1);
    return v;
}

int ls7366r_init(const spi_bus *bus, uint8_t mdr0, uint8_t mdr1) {
    write1(bus, LS7366R_MDR0, mdr0);
    write1(bus, LS7366R_MDR1, mdr1);
    const uint8_t r0 = read1(bus, LS7366R_MDR0);
    const uint8_t r1 = read1(bus, LS7366R_MDR1);
    if (r0 != mdr0 || r1 != mdr1) return DRV_ERR_DEVICE;
    ls7366r_clear(bus);
    ls7366r_clear_status(bus);
    return DRV_OK;
}

void ls7366r_clear(const spi_bus *bus) { cycle(bus, LS7366R_CLR | LS7366R_CNTR, 0, 0, 0); }

void ls7366r_latch(const spi_bus *bus) { cycle(bus, LS7366R_LOAD | LS7366R_OTR, 0, 0, 0); }

int32_t ls7366r_count_from_bytes(const uint8_t bytes[4]) {
    const uint32_t u = (uint32_t)bytes[0] << 24 | (uint32_t)bytes[1] << 16 |
                       (uint32_t)bytes[2] << 8 | (uint32_t)bytes[3];
    /* two's complement without implementation-defined conversion of values above INT32_MAX */
    return u <= 0x7FFFFFFFu ? (int32_t)u : (int32_t)(u - 0x80000000u) - 0x7FFFFFFF - 1;
}

int32_t ls7366r_read_otr(const spi_bus *bus) {
    uint8_t b[4];
    cycle(bus, LS7366R_RD | LS7366R_OTR, 0, b, 4);
    return ls7366r_count_from_bytes(b);
}

uint8_t ls7366r_status(const spi_bus *bus) { return read1(bus, LS7366R_STR); }

void ls7366r_clear_status(const spi_bus *bus) { cycle(bus, LS7366R_CLR | LS7366R_STR, 0, 0, 0); }

void ls7366r_read_pair(const spi_bus *enc1, const spi_bus *enc2, int32_t counts[2]) {
    ls7366r_latch(enc1);
    ls7366r_latch(enc2);
    counts[0] = ls7366r_read_otr(enc1);
    counts[1] = ls7366r_read_otr(enc2);
}
