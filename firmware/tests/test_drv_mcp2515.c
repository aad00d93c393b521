/* MCP2515 CAN controller (avr/drivers/drv_mcp2515, drv_mcp2515_hil): the exact SPI traffic of
 * reset + configuration, send and receive against golden sequences written from the datasheet
 * (DS20001801: SPI instructions table 12-1, register map table 11-1, SIDH/SIDL layout registers
 * 3-3/3-4 and 4-4/4-5, READ STATUS section 12.8), against a fake chip on the spi_bus interface
 * that models
 * the register file, the write protection of configuration mode, the three TX and two RX
 * buffers, acceptance filtering with masks (section 4.5, including the EID mask bits applying
 * to data bytes 0 and 1 of standard frames), rollover (BUKT), the overflow flags and the
 * interrupt flags behind INT. The bit timing is checked against 500 kbit/s at 8 MHz from the
 * datasheet's formulas, and a HIL sample set goes through the fake chip's buffers and out of
 * the driver into the HIL assembler as the same rc_inputs it was packed from. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "drv_mcp2515.h"
#include "drv_mcp2515_hil.h"
#include "rover_hil_can.h"

/* bus event tokens */
#define SEL 0x10000u
#define DES 0x20000u
#define MOSI(b) (0x30000u | (uint32_t)(b))
#define DELAY(us) (0x40000u | (uint32_t)(us))

/* register addresses, written here from table 11-1 (not taken from the driver's header) */
enum {
    R_CANSTAT = 0x0E, R_CANCTRL = 0x0F, R_TEC = 0x1C, R_REC = 0x1D, R_CNF3 = 0x28, R_CNF2 = 0x29,
    R_CNF1 = 0x2A, R_CANINTE = 0x2B, R_CANINTF = 0x2C, R_EFLG = 0x2D, R_TXB0CTRL = 0x30,
    R_RXB0CTRL = 0x60, R_RXB1CTRL = 0x70
};

typedef struct {
    uint8_t reg[128];
    uint32_t ev[1024];
    size_t n;
    int miso_stuck;     /* >= 0: no chip, MISO reads this */
    int refuse_normal;  /* 1: the chip never leaves configuration mode */
    int idx;            /* bytes of this CS cycle so far */
    uint8_t ins, addr, mask;
    mcp2515_frame sent[16];
    int n_sent;
} fake_chip;

static void log_ev(fake_chip *c, uint32_t e) {
    assert_true(c->n < sizeof c->ev / sizeof c->ev[0]);
    c->ev[c->n++] = e;
}

static uint8_t alias(uint8_t a) {
    a &= 0x7Fu;
    if ((a & 0x0Fu) == 0x0Eu) return R_CANSTAT; /* CANSTAT, CANCTRL repeat in every row */
    if ((a & 0x0Fu) == 0x0Fu) return R_CANCTRL;
    return a;
}

static uint8_t opmode(const fake_chip *c) { return c->reg[R_CANSTAT] & 0xE0u; }

static void chip_reset(fake_chip *c) {
    /* filters and masks are undefined after reset (reset value x in the register map):
     * garbage, so a driver that leaves one unwritten filters on it */
    for (int a = 0; a < 0x28; ++a) c->reg[a] = 0xA5u;
    for (int a = 0x28; a < 128; ++a) c->reg[a] = 0x00u;
    c->reg[R_TEC] = c->reg[R_REC] = 0;
    c->reg[R_CANSTAT] = 0x80u; /* configuration mode */
    c->reg[R_CANCTRL] = 0x87u;
}

static int config_only(uint8_t a) {
    return a <= 0x0Bu || (a >= 0x10u && a <= 0x1Bu) || (a >= 0x20u && a <= 0x2Au) || a == 0x0Du;
}

static void reg_write(fake_chip *c, uint8_t a, uint8_t v) {
    a = alias(a);
    if (config_only(a) && opmode(c) != 0x80u) return; /* write-protected outside config mode */
    if (a == R_CANSTAT || a == R_TEC || a == R_REC) return;   /* read only */
    if (a == R_EFLG) {
        c->reg[a] = (uint8_t)((c->reg[a] & 0x3Fu) | (c->reg[a] & v & 0xC0u)); /* only clear 7:6 */
        return;
    }
    c->reg[a] = v;
    if (a == R_CANCTRL) {
        const uint8_t req = v & 0xE0u;
        if (!(c->refuse_normal && req != 0x80u))
            c->reg[R_CANSTAT] = (uint8_t)((c->reg[R_CANSTAT] & 0x1Fu) | req);
    }
}

static uint8_t read_status_byte(const fake_chip *c) {
    const uint8_t f = c->reg[R_CANINTF];
    uint8_t s = (uint8_t)(f & 0x03u); /* RX0IF, RX1IF */
    for (int n = 0; n < 3; ++n) {
        if (c->reg[R_TXB0CTRL + 0x10 * n] & 0x08u) s |= (uint8_t)(0x04u << (2 * n)); /* TXREQ */
        if (f & (0x04u << n)) s |= (uint8_t)(0x08u << (2 * n));                    /* TXnIF */
    }
    return s;
}

static uint8_t rx_status_byte(const fake_chip *c) {
    const uint8_t f = c->reg[R_CANINTF];
    uint8_t s = (uint8_t)((f & 0x01u) << 6 | (f & 0x02u) << 6);
    const int b = (f & 0x01u) ? 0 : ((f & 0x02u) ? 1 : -1);
    if (b < 0) return s;
    const uint8_t sidl = c->reg[0x62 + 0x10 * b];
    const uint8_t ext = (sidl & 0x08u) ? 1u : 0u;
    const uint8_t dlc = c->reg[0x65 + 0x10 * b];
    const uint8_t rtr = ext ? (dlc & 0x40u ? 1u : 0u) : (sidl & 0x10u ? 1u : 0u);
    s |= (uint8_t)(ext << 4 | rtr << 3);
    const uint8_t ctrl = c->reg[R_RXB0CTRL + 0x10 * b];
    s |= b == 0 ? (uint8_t)(ctrl & 0x01u) : (uint8_t)(ctrl & 0x07u);
    return s;
}

static void fake_select(void *ctx, uint8_t active) {
    fake_chip *c = ctx;
    log_ev(c, active ? SEL : DES);
    if (active) {
        c->idx = 0;
        return;
    }
    if (c->miso_stuck >= 0 || c->idx == 0) return;
    if (c->ins == 0xC0u) chip_reset(c);
    if ((c->ins & 0xF9u) == 0x90u) /* READ RX BUFFER: CS rising frees the buffer */
        c->reg[R_CANINTF] &= (uint8_t)~(1u << ((c->ins >> 2) & 1u));
}

static uint8_t fake_transfer(void *ctx, uint8_t out) {
    fake_chip *c = ctx;
    log_ev(c, MOSI(out));
    const int k = c->idx++;
    if (c->miso_stuck >= 0) return (uint8_t)c->miso_stuck;
    if (k == 0) {
        c->ins = out;
        if ((out & 0xF8u) == 0x80u) /* RTS */
            for (int n = 0; n < 3; ++n)
                if (out & (1u << n)) c->reg[R_TXB0CTRL + 0x10 * n] |= 0x08u;
        if ((out & 0xF8u) == 0x40u && (out & 0x07u) <= 5u) /* LOAD TX BUFFER */
            c->addr = (uint8_t)(0x31u + 0x10u * (out >> 1 & 3u) + ((out & 1u) ? 5u : 0u));
        if ((out & 0xF9u) == 0x90u) /* READ RX BUFFER */
            c->addr = (uint8_t)(0x61u + 0x10u * (out >> 2 & 1u) + ((out & 2u) ? 5u : 0u));
        return 0x00u;
    }
    switch (c->ins) {
    case 0x03: /* READ */
        if (k == 1) {
            c->addr = out;
            return 0;
        }
        return c->reg[alias(c->addr++)];
    case 0x02: /* WRITE */
        if (k == 1) {
            c->addr = out;
        } else {
            reg_write(c, c->addr++, out);
        }
        return 0;
    case 0x05: /* BIT MODIFY */
        if (k == 1) c->addr = out;
        if (k == 2) c->mask = out;
        if (k == 3) {
            const uint8_t a = alias(c->addr);
            reg_write(c, a, (uint8_t)((c->reg[a] & ~c->mask) | (out & c->mask)));
        }
        return 0;
    case 0xA0: return read_status_byte(c);
    case 0xB0: return rx_status_byte(c);
    default:
        break;
    }
    if ((c->ins & 0xF8u) == 0x40u) {
        c->reg[c->addr++ & 0x7Fu] = out;
        return 0;
    }
    if ((c->ins & 0xF9u) == 0x90u) return c->reg[c->addr++ & 0x7Fu];
    return 0;
}

static void fake_ce(void *ctx, uint8_t high) {
    (void)ctx;
    (void)high;
}

static void fake_delay(void *ctx, uint16_t us) { log_ev(ctx, DELAY(us)); }

static spi_bus bus_of(fake_chip *c) {
    spi_bus b = {c, fake_select, fake_transfer, fake_ce, fake_delay};
    return b;
}

static void chip_init(fake_chip *c) {
    memset(c, 0, sizeof *c);
    c->miso_stuck = -1;
    chip_reset(c);
}

/* ---- the CAN side of the fake --------------------------------------------------------------- */

static uint16_t sid_of(const fake_chip *c, int a) {
    return (uint16_t)(c->reg[a] << 3 | c->reg[a + 1] >> 5);
}

/* Filter n (0..5) with mask m against a standard frame: SID bits, and the EID15:0 bits against
 * data bytes 0 and 1 (section 4.5.1); EXIDE 1 filters take extended frames only. */
static int passes(const fake_chip *c, int n, int m, uint16_t id, int ext, const uint8_t *d,
                  uint8_t dlc) {
    const int fa = n < 3 ? 4 * n : 0x10 + 4 * (n - 3);
    const int ma = 0x20 + 4 * m;
    if (((c->reg[fa + 1] & 0x08u) != 0) != (ext != 0)) return 0;
    if ((id ^ sid_of(c, fa)) & sid_of(c, ma)) return 0;
    const uint8_t d0 = dlc > 0 ? d[0] : 0u, d1 = dlc > 1 ? d[1] : 0u;
    if ((d0 ^ c->reg[fa + 2]) & c->reg[ma + 2]) return 0;
    if ((d1 ^ c->reg[fa + 3]) & c->reg[ma + 3]) return 0;
    return 1;
}

static void load_rx(fake_chip *c, int b, uint8_t filhit, uint16_t id, int ext, int rtr,
                    const uint8_t *d, uint8_t dlc) {
    const int a = 0x61 + 0x10 * b;
    c->reg[a] = (uint8_t)(id >> 3);
    c->reg[a + 1] = (uint8_t)((id & 7u) << 5 | (ext ? 0x08u : 0u) | (!ext && rtr ? 0x10u : 0u));
    c->reg[a + 2] = c->reg[a + 3] = 0;
    c->reg[a + 4] = (uint8_t)(dlc | (ext && rtr ? 0x40u : 0u));
    for (int k = 0; k < 8; ++k) c->reg[a + 5 + k] = k < dlc ? d[k] : 0u;
    const int ctrl = R_RXB0CTRL + 0x10 * b;
    c->reg[ctrl] = (uint8_t)((c->reg[ctrl] & (b == 0 ? 0xFEu : 0xF8u)) | filhit);
    c->reg[R_CANINTF] |= (uint8_t)(1u << b);
}

/* A frame on the bus: where the chip puts it (section 4.2, receive buffers): 0 RXB0, 1 RXB1, -1 not
 * accepted, -2 accepted but lost (RXnOVR set). Nothing is received outside normal mode. */
static int deliver(fake_chip *c, uint16_t id, int ext, int rtr, const uint8_t *d, uint8_t dlc) {
    if (opmode(c) != 0x00u) return -1;
    const uint8_t rx0 = c->reg[R_RXB0CTRL], rx1 = c->reg[R_RXB1CTRL];
    const int any0 = (rx0 & 0x60u) == 0x60u, any1 = (rx1 & 0x60u) == 0x60u;
    int hit0 = any0 ? 0 : -1, hit1 = any1 ? 2 : -1;
    for (int n = 0; n < 2 && hit0 < 0; ++n)
        if (passes(c, n, 0, id, ext, d, dlc)) hit0 = n;
    for (int n = 2; n < 6 && hit1 < 0; ++n)
        if (passes(c, n, 1, id, ext, d, dlc)) hit1 = n;
    const int full0 = c->reg[R_CANINTF] & 1u, full1 = c->reg[R_CANINTF] & 2u;
    if (hit0 >= 0) {
        if (!full0) {
            load_rx(c, 0, (uint8_t)hit0, id, ext, rtr, d, dlc);
            return 0;
        }
        if ((rx0 & 0x04u) && !full1) { /* rollover: RXB1 with FILHIT 000 / 001 */
            load_rx(c, 1, (uint8_t)hit0, id, ext, rtr, d, dlc);
            return 1;
        }
        c->reg[R_EFLG] |= 0x40u;
        return -2;
    }
    if (hit1 >= 0) {
        if (!full1) {
            load_rx(c, 1, (uint8_t)hit1, id, ext, rtr, d, dlc);
            return 1;
        }
        c->reg[R_EFLG] |= 0x80u;
        return -2;
    }
    return -1;
}

static int deliver_frame(fake_chip *c, const hil_frame *f) {
    return deliver(c, f->id, 0, 0, f->data, f->dlc);
}

/* The bus takes every requested TX buffer (highest buffer first, equal TXP). */
static void bus_run(fake_chip *c) {
    if (opmode(c) != 0x00u) return;
    for (int n = 2; n >= 0; --n) {
        const int a = R_TXB0CTRL + 0x10 * n;
        if (!(c->reg[a] & 0x08u)) continue;
        mcp2515_frame *f = &c->sent[c->n_sent++];
        f->id = sid_of(c, a + 1);
        f->dlc = c->reg[a + 5] & 0x0Fu;
        memcpy(f->data, &c->reg[a + 6], 8);
        c->reg[a] &= (uint8_t)~0x08u;
        c->reg[R_CANINTF] |= (uint8_t)(0x04u << n);
    }
}

static int int_low(const fake_chip *c) { return (c->reg[R_CANINTE] & c->reg[R_CANINTF]) != 0; }

static void assert_log(const fake_chip *c, const uint32_t *want, size_t n) {
    for (size_t k = 0; k < n && k < c->n; ++k) {
        if (c->ev[k] != want[k])
            fail_msg("bus event %zu: got 0x%05x, want 0x%05x", k, c->ev[k], want[k]);
    }
    assert_int_equal(c->n, n);
}

#define N(a) (sizeof(a) / sizeof((a)[0]))

/* ---- configuration ------------------------------------------------------------------------- */

static const uint32_t GOLDEN_INIT[] = {
    SEL, MOSI(0xC0), DES,                    /* RESET */
    DELAY(100),                              /* oscillator start-up */
    SEL, MOSI(0x03), MOSI(0x0E), MOSI(0), DES, /* READ CANSTAT: configuration mode? */
    /* WRITE from CNF3 (0x28): CNF3 0x01, CNF2 0x91, CNF1 0x00 */
    SEL, MOSI(0x02), MOSI(0x28), MOSI(0x01), MOSI(0x91), MOSI(0x00), DES,
    /* WRITE from RXF0SIDH (0x00): RXF0 = RXF1 = 0x101 (SIDH 0x20, SIDL 001 << 5), RXF2 0x102 */
    SEL, MOSI(0x02), MOSI(0x00), MOSI(0x20), MOSI(0x20), MOSI(0), MOSI(0), MOSI(0x20), MOSI(0x20),
    MOSI(0), MOSI(0), MOSI(0x20), MOSI(0x40), MOSI(0), MOSI(0), DES,
    /* WRITE from RXF3SIDH (0x10): RXF3 0x104, RXF4 0x106, RXF5 0x300 (SIDH 0110 0000) */
    SEL, MOSI(0x02), MOSI(0x10), MOSI(0x20), MOSI(0x80), MOSI(0), MOSI(0), MOSI(0x20), MOSI(0xC0),
    MOSI(0), MOSI(0), MOSI(0x60), MOSI(0x00), MOSI(0), MOSI(0), DES,
    /* WRITE from RXM0SIDH (0x20): RXM0 0x7F9 (0xFF, 001 << 5), RXM1 0x7FF (0xFF, 0xE0); EID 0 */
    SEL, MOSI(0x02), MOSI(0x20), MOSI(0xFF), MOSI(0x20), MOSI(0), MOSI(0), MOSI(0xFF), MOSI(0xE0),
    MOSI(0), MOSI(0), DES,
    SEL, MOSI(0x02), MOSI(0x60), MOSI(0x04), DES, /* RXB0CTRL: RXM 00 (filters), BUKT */
    SEL, MOSI(0x02), MOSI(0x70), MOSI(0x00), DES, /* RXB1CTRL: RXM 00 */
    SEL, MOSI(0x02), MOSI(0x2B), MOSI(0x03), MOSI(0x00), DES, /* CANINTE RX0IE|RX1IE, CANINTF 0 */
    SEL, MOSI(0x03), MOSI(0x28), MOSI(0), MOSI(0), MOSI(0), DES, /* READ CNF3..CNF1 back */
    SEL, MOSI(0x02), MOSI(0x0F), MOSI(0x00), DES, /* CANCTRL: REQOP 000 normal */
    SEL, MOSI(0x03), MOSI(0x0E), MOSI(0), DES,    /* READ CANSTAT: OPMOD 000? */
};

static void test_init_sends_the_datasheet_sequence_and_leaves_the_chip_in_normal_mode(
    void **state) {
    (void)state;
    fake_chip c;
    chip_init(&c);
    c.reg[R_CANSTAT] = 0x00u; /* whatever it was before: the RESET puts it in config mode */
    const spi_bus b = bus_of(&c);
    mcp2515_config cfg;
    mcp2515_hil_config(&cfg);
    assert_int_equal(mcp2515_init(&b, &cfg), DRV_OK);
    assert_log(&c, GOLDEN_INIT, N(GOLDEN_INIT));
    assert_int_equal(opmode(&c), 0x00u);
    assert_int_equal(c.reg[R_CNF1], 0x00u);
    assert_int_equal(c.reg[R_CNF2], 0x91u);
    assert_int_equal(c.reg[R_CNF3], 0x01u);
    assert_int_equal(c.reg[R_CANINTE], 0x03u);
    assert_false(int_low(&c));
}

static void test_absent_chip_is_refused_after_the_reset_check(void **state) {
    (void)state;
    static const uint32_t golden[] = {SEL, MOSI(0xC0), DES, DELAY(100),
                                      SEL, MOSI(0x03), MOSI(0x0E), MOSI(0), DES};
    const int stuck[2] = {0xFF, 0x00}; /* MISO floating high, or pulled low */
    for (int k = 0; k < 2; ++k) {
        fake_chip c;
        chip_init(&c);
        c.miso_stuck = stuck[k];
        const spi_bus b = bus_of(&c);
        mcp2515_config cfg;
        mcp2515_hil_config(&cfg);
        assert_int_equal(mcp2515_init(&b, &cfg), DRV_ERR_DEVICE);
        assert_log(&c, golden, N(golden)); /* nothing written after the failed check */
    }
}

static void test_a_chip_that_never_takes_normal_mode_is_refused(void **state) {
    (void)state;
    fake_chip c;
    chip_init(&c);
    c.refuse_normal = 1;
    const spi_bus b = bus_of(&c);
    mcp2515_config cfg;
    mcp2515_hil_config(&cfg);
    assert_int_equal(mcp2515_init(&b, &cfg), DRV_ERR_DEVICE);
    assert_int_equal(opmode(&c), 0x80u);
    /* the golden up to the mode request, then CANSTAT polled 10 times, 10 us apart */
    const size_t head = N(GOLDEN_INIT) - 5;
    for (size_t k = 0; k < head; ++k) assert_int_equal(c.ev[k], GOLDEN_INIT[k]);
    assert_int_equal(c.n, head + 10 * 6);
    for (size_t k = 0; k < 10; ++k) {
        const uint32_t poll[] = {SEL, MOSI(0x03), MOSI(0x0E), MOSI(0), DES, DELAY(10)};
        for (size_t j = 0; j < 6; ++j) assert_int_equal(c.ev[head + 6 * k + j], poll[j]);
    }
}

static void test_bit_timing_is_exactly_500_kbit_at_8_mhz_sampled_at_75_percent(void **state) {
    (void)state;
    mcp2515_timing t;
    assert_int_equal(mcp2515_timing_of(8000000u, MCP2515_CNF1_500K_8MHZ, MCP2515_CNF2_500K_8MHZ,
                                       MCP2515_CNF3_500K_8MHZ, &t),
                     DRV_OK);
    /* equation 5-1: TQ = 2 (BRP + 1) / Fosc = 2 / 8 MHz = 250 ns; 1 + 2 + 3 + 2 = 8 TQ = 2 us */
    assert_int_equal(t.tq_ns, 250u);
    assert_int_equal(t.prop, 2);
    assert_int_equal(t.ps1, 3);
    assert_int_equal(t.ps2, 2);
    assert_int_equal(t.sjw, 1);
    assert_int_equal(t.tq_per_bit, 8);
    assert_int_equal(t.bitrate_bps, 500000u);
    assert_int_equal((uint32_t)t.tq_ns * t.tq_per_bit * 500000u, 1000000000u); /* 2 us a bit */
    assert_true(t.exact);
    assert_int_equal(t.sample_permille, 750); /* (1 + 2 + 3) / 8 */
    /* docs/hil.md's 16 MHz option: the same quanta give 1 Mbit/s */
    assert_int_equal(mcp2515_timing_of(16000000u, MCP2515_CNF1_500K_8MHZ, MCP2515_CNF2_500K_8MHZ,
                                       MCP2515_CNF3_500K_8MHZ, &t),
                     DRV_OK);
    assert_int_equal(t.bitrate_bps, 1000000u);
    /* section 5.3 rules: PS2 of 1 TQ, SJW 2 > PS2 ... refused */
    assert_int_equal(mcp2515_timing_of(8000000u, 0x00, 0x91, 0x00, &t), DRV_ERR_DEVICE);
    assert_int_equal(mcp2515_timing_of(8000000u, 0xC0, 0x91, 0x01, &t), DRV_ERR_DEVICE);
    /* BTLMODE 0 */
    assert_int_equal(mcp2515_timing_of(8000000u, 0x00, 0x11, 0x01, &t), DRV_ERR_DEVICE);
    /* 125 kbit/s at 8 MHz, BRP 3: 8 MHz / (2 * 4 * 8) exactly */
    assert_int_equal(mcp2515_timing_of(8000000u, 0x03, 0x91, 0x01, &t), DRV_OK);
    assert_int_equal(t.bitrate_bps, 125000u);
    assert_true(t.exact);
}

/* ---- send ------------------------------------------------------------------------------------ */

static void init_hil(fake_chip *c, spi_bus *b) {
    chip_init(c);
    *b = bus_of(c);
    mcp2515_config cfg;
    mcp2515_hil_config(&cfg);
    assert_int_equal(mcp2515_init(b, &cfg), DRV_OK);
    c->n = 0;
}

static void test_send_loads_the_buffer_requests_it_and_refuses_while_it_is_pending(void **state) {
    (void)state;
    fake_chip c;
    spi_bus b;
    init_hil(&c, &b);
    mcp2515_stats s;
    memset(&s, 0, sizeof s);
    const mcp2515_frame sp = {0x010u, 8, {0x34, 0x12, 0xCC, 0xFF, 7, 2, 0, 0}}; /* a SETPOINT */
    assert_int_equal(mcp2515_send(&b, 0, &sp, &s), DRV_OK);
    static const uint32_t golden[] = {
        SEL, MOSI(0xA0), MOSI(0), DES, /* READ STATUS: TXB0 free */
        /* LOAD TX BUFFER 0 from SIDH: 0x010 -> SIDH 0000 0010, SIDL 000 << 5; EID 0, DLC 8 */
        SEL, MOSI(0x40), MOSI(0x02), MOSI(0x00), MOSI(0), MOSI(0), MOSI(8), MOSI(0x34), MOSI(0x12),
        MOSI(0xCC), MOSI(0xFF), MOSI(7), MOSI(2), MOSI(0), MOSI(0), DES,
        SEL, MOSI(0x81), DES, /* RTS TXB0 */
    };
    assert_log(&c, golden, N(golden));
    /* not yet on the bus: TXREQ still set, so a second frame is refused with one READ STATUS */
    c.n = 0;
    assert_int_equal(mcp2515_send(&b, 0, &sp, &s), DRV_ERR_BUSY);
    static const uint32_t busy[] = {SEL, MOSI(0xA0), MOSI(0), DES};
    assert_log(&c, busy, N(busy));
    assert_int_equal(s.tx_busy, 1);
    bus_run(&c);
    assert_int_equal(c.n_sent, 1);
    assert_int_equal(c.sent[0].id, 0x010u);
    assert_int_equal(c.sent[0].dlc, 8);
    assert_memory_equal(c.sent[0].data, sp.data, 8);
    /* a 3-byte tunnel frame through TXB2: LOAD 0x44, 3 data bytes only, RTS 0x84 */
    c.n = 0;
    const mcp2515_frame down = {0x301u, 3, {0xFD, 0x09, 0x00}};
    assert_int_equal(mcp2515_send(&b, 2, &down, &s), DRV_OK);
    static const uint32_t golden2[] = {
        SEL, MOSI(0xA0), MOSI(0), DES,
        SEL, MOSI(0x44), MOSI(0x60), MOSI(0x20), MOSI(0), MOSI(0), MOSI(3), MOSI(0xFD), MOSI(0x09),
        MOSI(0x00), DES,
        SEL, MOSI(0x84), DES,
    };
    assert_log(&c, golden2, N(golden2));
    bus_run(&c);
    assert_int_equal(c.n_sent, 2);
    assert_int_equal(c.sent[1].id, 0x301u);
    assert_int_equal(c.sent[1].dlc, 3);
    assert_int_equal(s.tx_frames, 2);
    assert_int_equal(mcp2515_send(&b, 3, &down, &s), DRV_ERR_DEVICE); /* there is no TXB3 */
}

/* ---- receive --------------------------------------------------------------------------------- */

static void test_receive_reads_both_buffers_rxb0_first_and_frees_them(void **state) {
    (void)state;
    fake_chip c;
    spi_bus b;
    init_hil(&c, &b);
    mcp2515_stats s;
    memset(&s, 0, sizeof s);
    const uint8_t d1[8] = {1, 2, 3, 4, 5, 6, 9, 0}, d2[8] = {8, 7, 6, 5, 4, 3, 9, 0};
    assert_int_equal(deliver(&c, 0x101u, 0, 0, d1, 8), 0); /* odd sample id: RXB0 */
    assert_int_equal(deliver(&c, 0x103u, 0, 0, d2, 8), 1); /* RXB0 full: rolls over to RXB1 */
    assert_true(int_low(&c));
    mcp2515_frame f[2];
    assert_int_equal(mcp2515_receive(&b, f, &s), 2);
    uint32_t golden[4 + 2 * 16];
    size_t n = 0;
    golden[n++] = SEL;
    golden[n++] = MOSI(0xA0);
    golden[n++] = MOSI(0);
    golden[n++] = DES;
    for (int k = 0; k < 2; ++k) { /* READ RX BUFFER 0x90 / 0x94 from SIDH: 5 + 8 bytes */
        golden[n++] = SEL;
        golden[n++] = MOSI(k ? 0x94 : 0x90);
        for (int j = 0; j < 13; ++j) golden[n++] = MOSI(0);
        golden[n++] = DES;
    }
    assert_log(&c, golden, n);
    assert_int_equal(f[0].id, 0x101u);
    assert_memory_equal(f[0].data, d1, 8);
    assert_int_equal(f[1].id, 0x103u);
    assert_memory_equal(f[1].data, d2, 8);
    assert_int_equal(c.reg[R_CANINTF] & 3u, 0u); /* both freed by the reads */
    assert_false(int_low(&c));
    assert_int_equal(s.rx_frames, 2);
    /* a 2-byte tunnel frame: RXB1 only, 5 + 2 bytes clocked */
    c.n = 0;
    const uint8_t up[2] = {0xFD, 0x1C};
    assert_int_equal(deliver(&c, 0x300u, 0, 0, up, 2), 1);
    assert_int_equal(mcp2515_rx_status(&b), 0x80u | 5u); /* RXB1, standard data, RXF5 */
    c.n = 0;
    assert_int_equal(mcp2515_receive(&b, f, &s), 1);
    static const uint32_t tunnel[] = {SEL, MOSI(0xA0), MOSI(0), DES, SEL, MOSI(0x94), MOSI(0),
                                      MOSI(0), MOSI(0), MOSI(0), MOSI(0), MOSI(0), MOSI(0), DES};
    assert_log(&c, tunnel, N(tunnel));
    assert_int_equal(f[0].id, 0x300u);
    assert_int_equal(f[0].dlc, 2);
    assert_memory_equal(f[0].data, up, 2);
    assert_int_equal(mcp2515_receive(&b, f, &s), 0);
}

static void test_filters_accept_exactly_the_plant_to_board_ids(void **state) {
    (void)state;
    fake_chip c;
    spi_bus b;
    init_hil(&c, &b);
    mcp2515_stats s;
    memset(&s, 0, sizeof s);
    const uint16_t want[] = {HIL_ID_PEND_GYRO, HIL_ID_PEND_ACCEL, HIL_ID_DIFF_GYRO,
                             HIL_ID_DIFF_ACCEL, HIL_ID_MOTOR1, HIL_ID_MOTOR2, HIL_ID_TICK,
                             HIL_ID_MAVLINK_UP};
    int accepted = 0;
    const uint8_t d[8] = {0x5A, 0xA5, 0, 0, 0, 0, 0, 0};
    for (uint16_t id = 0; id < 0x800u; ++id) {
        int expected = 0;
        for (size_t k = 0; k < N(want); ++k) expected |= want[k] == id;
        c.n = 0; /* the bus log is not under test here */
        const int where = deliver(&c, id, 0, 0, d, 8);
        mcp2515_frame f[2];
        const uint8_t n = mcp2515_receive(&b, f, &s);
        if (expected) {
            assert_true(where >= 0);
            assert_int_equal(n, 1);
            assert_int_equal(f[0].id, id);
            accepted++;
        } else {
            if (where != -1) fail_msg("id 0x%03x accepted", id);
            assert_int_equal(n, 0);
        }
        /* an extended frame whose top 11 bits are this id: never (EXIDE 0 filters) */
        assert_int_equal(deliver(&c, id, 1, 0, d, 8), -1);
    }
    assert_int_equal(accepted, 8);
    /* a standard remote frame on an accepted id passes the filters; the driver drops it */
    assert_true(deliver(&c, HIL_ID_TICK, 0, 1, d, 0) >= 0);
    mcp2515_frame f[2];
    assert_int_equal(mcp2515_receive(&b, f, &s), 0);
    assert_int_equal(s.rx_dropped, 1);
    assert_int_equal(c.reg[R_CANINTF] & 3u, 0u);
}

static void test_overflows_are_counted_and_cleared_and_bus_off_counted_once(void **state) {
    (void)state;
    fake_chip c;
    spi_bus b;
    init_hil(&c, &b);
    mcp2515_stats s;
    memset(&s, 0, sizeof s);
    const uint8_t d[8] = {0};
    assert_int_equal(deliver(&c, 0x101u, 0, 0, d, 8), 0);
    assert_int_equal(deliver(&c, 0x103u, 0, 0, d, 8), 1);  /* rollover */
    assert_int_equal(deliver(&c, 0x105u, 0, 0, d, 8), -2); /* both full: RX0OVR */
    assert_int_equal(deliver(&c, 0x300u, 0, 0, d, 1), -2); /* RXB1 full: RX1OVR */
    c.reg[R_TEC] = 9;
    c.reg[R_REC] = 130;
    c.n = 0;
    mcp2515_poll_errors(&b, &s);
    static const uint32_t golden[] = {
        SEL, MOSI(0x03), MOSI(0x1C), MOSI(0), MOSI(0), DES,        /* READ TEC, REC */
        SEL, MOSI(0x03), MOSI(0x2D), MOSI(0), DES,                 /* READ EFLG */
        SEL, MOSI(0x05), MOSI(0x2D), MOSI(0xC0), MOSI(0x00), DES,  /* BIT MODIFY: RXnOVR to 0 */
    };
    assert_log(&c, golden, N(golden));
    assert_int_equal(s.rx0_overflows, 1);
    assert_int_equal(s.rx1_overflows, 1);
    assert_int_equal(s.tec, 9);
    assert_int_equal(s.rec, 130);
    assert_int_equal(c.reg[R_EFLG] & 0xC0u, 0u);
    mcp2515_poll_errors(&b, &s); /* cleared: not counted again */
    assert_int_equal(s.rx0_overflows, 1);
    c.reg[R_EFLG] |= 0x20u | 0x10u; /* TXBO, TXEP */
    mcp2515_poll_errors(&b, &s);
    mcp2515_poll_errors(&b, &s);
    assert_int_equal(s.bus_off_events, 1);
    c.reg[R_EFLG] = 0;
    mcp2515_poll_errors(&b, &s);
    c.reg[R_EFLG] = 0x20u;
    mcp2515_poll_errors(&b, &s);
    assert_int_equal(s.bus_off_events, 2);
}

/* ---- HIL round trip -------------------------------------------------------------------------- */

static void sample_inputs(rc_inputs *in, uint32_t k) {
    memset(in, 0, sizeof *in);
    in->t_us = 4000000000u + 10000u * k; /* past 2^31: the u32 survives */
    for (int i = 0; i < 3; ++i) {
        in->gyro_pend[i] = (int16_t)(-32768 + 1000 * i + (int)k);
        in->accel_pend[i] = (int16_t)(8192 - 77 * i - (int)k);
        in->gyro_diff[i] = (int16_t)(32767 - 3 * i);
        in->accel_diff[i] = (int16_t)(-5 * i - 1);
    }
    in->encoder[0] = -2147483647 - 1 + (int32_t)k;
    in->encoder[1] = 123456789 - (int32_t)k;
    in->adc_pack_v = (uint16_t)(1023u - k);
    in->adc_pack_i = (uint16_t)(512u + k);
    in->adc_fresh = (uint8_t)(k & 1u);
}

static void assert_inputs_equal(const rc_inputs *a, const rc_inputs *b) {
    assert_int_equal(a->t_us, b->t_us);
    assert_memory_equal(a->gyro_pend, b->gyro_pend, sizeof a->gyro_pend);
    assert_memory_equal(a->accel_pend, b->accel_pend, sizeof a->accel_pend);
    assert_memory_equal(a->gyro_diff, b->gyro_diff, sizeof a->gyro_diff);
    assert_memory_equal(a->accel_diff, b->accel_diff, sizeof a->accel_diff);
    assert_int_equal(a->encoder[0], b->encoder[0]);
    assert_int_equal(a->encoder[1], b->encoder[1]);
    assert_int_equal(a->adc_pack_v, b->adc_pack_v);
    assert_int_equal(a->adc_pack_i, b->adc_pack_i);
    assert_int_equal(a->adc_fresh, b->adc_fresh);
}

/* Drains the chip the way the Mega's INT5 handler does and feeds the assembler. */
static int drain_into(const spi_bus *b, mcp2515_stats *s, hil_assembler *a, hil_counters *hc,
                      rc_inputs *got) {
    mcp2515_frame f[2];
    const uint8_t n = mcp2515_receive(b, f, s);
    mcp2515_hil_order(f, n);
    int done = 0;
    for (uint8_t k = 0; k < n; ++k) {
        hil_frame h;
        mcp2515_hil_to_frame(&f[k], &h);
        done += hil_asm_push(a, &h, got, hc);
    }
    return done;
}

static void test_sample_sets_through_the_chip_come_out_as_the_same_inputs(void **state) {
    (void)state;
    fake_chip c;
    spi_bus b;
    init_hil(&c, &b);
    mcp2515_stats s;
    memset(&s, 0, sizeof s);
    hil_assembler a;
    hil_asm_reset(&a);
    hil_counters hc;
    memset(&hc, 0, sizeof hc);
    /* seqs across the wrap; the reader services after every frame, then every second frame
     * (both buffers full each time), then lags by one frame throughout */
    for (uint32_t k = 0; k < 6; ++k) {
        const uint8_t seq = (uint8_t)(253u + k);
        rc_inputs in, got;
        sample_inputs(&in, k);
        hil_frame fr[HIL_SAMPLE_FRAMES];
        hil_pack_sample(&in, seq, fr);
        int done = 0;
        for (unsigned j = 0; j < HIL_SAMPLE_FRAMES; ++j) {
            assert_true(deliver_frame(&c, &fr[j]) >= 0); /* never lost */
            const int service = k < 2 ? 1 : (k < 4 ? (j % 2u == 1u) : (j > 0u));
            if (service) done += drain_into(&b, &s, &a, &hc, &got);
        }
        done += drain_into(&b, &s, &a, &hc, &got);
        assert_int_equal(done, 1);
        assert_inputs_equal(&got, &in);
    }
    assert_int_equal(hc.sets_ok, 6);
    assert_int_equal(hc.frames_lost, 0);
    assert_int_equal(hc.frames_late, 0);
    assert_int_equal(hc.ticks_missed, 0);
    assert_int_equal(s.rx_frames, 6 * HIL_SAMPLE_FRAMES);
}

static void test_a_pair_read_late_is_put_back_in_arrival_order(void **state) {
    (void)state;
    fake_chip c;
    spi_bus b;
    init_hil(&c, &b);
    mcp2515_stats s;
    memset(&s, 0, sizeof s);
    rc_inputs in;
    sample_inputs(&in, 1);
    hil_frame fr[HIL_SAMPLE_FRAMES];
    hil_pack_sample(&in, 255, fr);
    /* DIFF_ACCEL 0x104 lands in RXB1, MOTOR1 0x105 in RXB0: the chip hands RXB0 out first */
    assert_int_equal(deliver_frame(&c, &fr[3]), 1);
    assert_int_equal(deliver_frame(&c, &fr[4]), 0);
    mcp2515_frame f[2];
    assert_int_equal(mcp2515_receive(&b, f, &s), 2);
    assert_int_equal(f[0].id, HIL_ID_MOTOR1);
    mcp2515_hil_order(f, 2);
    assert_int_equal(f[0].id, HIL_ID_DIFF_ACCEL);
    assert_int_equal(f[1].id, HIL_ID_MOTOR1);
    /* across sets and the seq wrap: TICK of seq 255 in RXB1 (rolled over) is older than
     * PEND_ACCEL of seq 0 in RXB0 ... ordered by seq mod 256 whatever the buffers */
    mcp2515_frame p[2] = {{HIL_ID_PEND_GYRO, 8, {0}}, {HIL_ID_TICK, 8, {0}}};
    p[0].data[HIL_SEQ_BYTE] = 0;
    p[1].data[HIL_SEQ_BYTE] = 255;
    mcp2515_hil_order(p, 2);
    assert_int_equal(p[0].id, HIL_ID_TICK);
    assert_int_equal(p[1].id, HIL_ID_PEND_GYRO);
    mcp2515_hil_order(p, 2); /* already in order: unchanged */
    assert_int_equal(p[0].id, HIL_ID_TICK);
    /* a tunnel frame and a sample stay as read (independent streams) */
    mcp2515_frame q[2] = {{HIL_ID_MOTOR1, 8, {0}}, {HIL_ID_MAVLINK_UP, 2, {0}}};
    mcp2515_hil_order(q, 2);
    assert_int_equal(q[0].id, HIL_ID_MOTOR1);
    assert_int_equal(q[1].id, HIL_ID_MAVLINK_UP);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_init_sends_the_datasheet_sequence_and_leaves_the_chip_in_normal_mode),
        cmocka_unit_test(test_absent_chip_is_refused_after_the_reset_check),
        cmocka_unit_test(test_a_chip_that_never_takes_normal_mode_is_refused),
        cmocka_unit_test(test_bit_timing_is_exactly_500_kbit_at_8_mhz_sampled_at_75_percent),
        cmocka_unit_test(test_send_loads_the_buffer_requests_it_and_refuses_while_it_is_pending),
        cmocka_unit_test(test_receive_reads_both_buffers_rxb0_first_and_frees_them),
        cmocka_unit_test(test_filters_accept_exactly_the_plant_to_board_ids),
        cmocka_unit_test(test_overflows_are_counted_and_cleared_and_bus_off_counted_once),
        cmocka_unit_test(test_sample_sets_through_the_chip_come_out_as_the_same_inputs),
        cmocka_unit_test(test_a_pair_read_late_is_put_back_in_arrival_order),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
