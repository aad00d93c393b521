/* LS7366R quadrature counter (avr/drivers/drv_ls7366r): the exact SPI traffic of init, clear,
 * latch + read and status against golden sequences written from the LS7366R datasheet (IR
 * byte: B7:B6 CLR 00 / RD 01 / WR 10 / LOAD 11, B5:B3 MDR0 001 / MDR1 010 / DTR 011 / CNTR 100
 * / OTR 101 / STR 110; MDR0 B1:B0 11 = x4, B3:B2 00 free-running, B5:B4 00 index off, B7 0
 * filter clock fCKi/1; MDR1 B1:B0 00 = 4 bytes, B2 0 = counting enabled, B7:B4 no flags),
 * against fake chips on the spi_bus interface that keep the register file and count the A/B
 * lines of a simulated HEDL 5540 shaft edge by edge.
 *
 * The shaft's lines are defined here from the encoder's waveform (as in test_drv_quad.c): with
 * the true position p in counts (4 per line period), A is high for p mod 4 in {1, 2} and B,
 * a quarter period behind, for p mod 4 in {2, 3}; forward, A leads B. The expected count is
 * the twin's encoder model (sim/sensors.py): floor(motor angle / 2 pi * 2000), as int32
 * modulo 2^32.
 *
 * The fake's input filter is an assumption, not a datasheet figure: an edge that comes less
 * than FILTER_CLOCKS periods of the filter clock (fCKi = 10 MHz, division 1) after the last
 * edge it validated is not seen, and the chip reads the lines at its next validated edge (two
 * states apart: an error, no count). The tests show the rover's speeds are two decades inside
 * that limit, and that the limit bites in the fake (so "counted exactly" can fail). */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "drv_ls7366r.h"
#include "drv_quad.h"
#include "rc_test_util.h"

/* bus event tokens, chip c = 1 or 2: a MOSI byte b is MOSI(c, b) */
#define SEL(c) (0x10000u | (uint32_t)(c))
#define DES(c) (0x20000u | (uint32_t)(c))
#define MOSI(c, b) (0x30000u | (uint32_t)(c) << 8 | (uint32_t)(b))

#define FCKI_HZ 10e6
#define FILTER_CLOCKS 4.0
#define SHELL_R 0.25   /* m: rover.xml, rc_params.shell_radius_m */
#define GEAR 81.0      /* motor turns per joint turn: rc_params.gear_ratio */
#define COUNTS 2000.0  /* per motor turn: HEDL 5540, 500 lines x4 */
#define TICK_S 0.01
#define STEP_S 1e-6    /* shaft simulation step */

typedef struct {
    uint32_t ev[4096];
    size_t n;
} bus_log;

typedef struct {
    int id;
    bus_log *log;
    int miso_stuck; /* >= 0: no chip on this select, MISO reads this */
    uint8_t mdr0, mdr1, str;
    uint32_t dtr, cntr, otr;
    int idx;        /* bytes of this transmission cycle so far */
    uint8_t ir;
    /* quadrature inputs */
    int64_t shaft;      /* true position, counts: the lines follow it */
    uint8_t seen;       /* line state (gray code 0..3) at the last validated edge */
    double t_valid;     /* time of the last validated edge, s */
    uint32_t lost, errors;
} fake_ls;

static void log_ev(fake_ls *f, uint32_t ev) {
    assert_true(f->log->n < sizeof f->log->ev / sizeof f->log->ev[0]);
    f->log->ev[f->log->n++] = ev;
}

static unsigned nbytes(const fake_ls *f) { return 4u - (f->mdr1 & 0x03u); }

static uint32_t mask(const fake_ls *f) {
    return nbytes(f) == 4u ? 0xFFFFFFFFu : (1u << (8u * nbytes(f))) - 1u;
}

static uint8_t reg_byte(const fake_ls *f, uint8_t reg, int k) {
    if (reg == LS7366R_MDR0) return k == 0 ? f->mdr0 : 0u;
    if (reg == LS7366R_MDR1) return k == 0 ? f->mdr1 : 0u;
    if (reg == LS7366R_STR) return k == 0 ? f->str : 0u;
    if (reg == LS7366R_OTR && k < (int)nbytes(f)) {
        return (uint8_t)(f->otr >> (8u * (nbytes(f) - 1u - (unsigned)k)));
    }
    return 0u;
}

static void f_select(void *ctx, uint8_t active) {
    fake_ls *f = ctx;
    log_ev(f, active ? SEL(f->id) : DES(f->id));
    f->idx = 0;
}

static uint8_t f_transfer(void *ctx, uint8_t out) {
    fake_ls *f = ctx;
    log_ev(f, MOSI(f->id, out));
    const int k = f->idx++ - 1; /* data byte index, -1 for the instruction */
    if (f->miso_stuck >= 0) return (uint8_t)f->miso_stuck;
    if (k < 0) {
        f->ir = out;
        const uint8_t fn = out & 0xC0u, reg = out & 0x38u;
        if (fn == LS7366R_CLR) {
            if (reg == LS7366R_MDR0) f->mdr0 = 0;
            if (reg == LS7366R_MDR1) f->mdr1 = 0;
            if (reg == LS7366R_CNTR) f->cntr = 0;
            if (reg == LS7366R_STR) f->str &= (uint8_t)(LS7366R_STR_CEN | LS7366R_STR_UD);
        } else if (fn == LS7366R_LOAD) {
            if (reg == LS7366R_CNTR) f->cntr = f->dtr & mask(f);
            if (reg == LS7366R_OTR) f->otr = f->cntr;
        } else if (fn == LS7366R_RD && reg == LS7366R_CNTR) {
            f->otr = f->cntr;
        }
        return 0x00u;
    }
    const uint8_t fn = f->ir & 0xC0u, reg = f->ir & 0x38u;
    if (fn == LS7366R_RD) return reg_byte(f, reg == LS7366R_CNTR ? LS7366R_OTR : reg, k);
    if (fn == LS7366R_WR) {
        if (reg == LS7366R_MDR0 && k == 0) f->mdr0 = out;
        if (reg == LS7366R_MDR1 && k == 0) {
            f->mdr1 = out;
            f->str = (uint8_t)((f->str & ~LS7366R_STR_CEN) |
                               ((out & LS7366R_MDR1_COUNT_OFF) ? 0u : LS7366R_STR_CEN));
        }
        if (reg == LS7366R_DTR && k < (int)nbytes(f)) f->dtr = f->dtr << 8 | out;
    }
    return 0x00u; /* CLR / LOAD take no data bytes: the rest of the cycle is ignored */
}

static void f_ce(void *ctx, uint8_t high) {
    (void)ctx;
    (void)high;
    fail_msg("the LS7366R has no CE line");
}

static void f_delay(void *ctx, uint16_t us) {
    (void)ctx;
    (void)us;
}

static uint8_t gray(int64_t p) {
    const int64_t m = ((p % 4) + 4) % 4;
    const uint8_t a = (uint8_t)(m == 1 || m == 2), b = (uint8_t)(m == 2 || m == 3);
    return (uint8_t)(a ? (b ? 2u : 1u) : (b ? 3u : 0u)); /* 00 -> 0, 10 -> 1, 11 -> 2, 01 -> 3 */
}

static void fake_init(fake_ls *f, spi_bus *bus, int id, bus_log *log) {
    memset(f, 0, sizeof *f);
    f->id = id;
    f->log = log;
    f->miso_stuck = -1;
    f->str = LS7366R_STR_PLS | LS7366R_STR_CEN; /* power-up: MDRs 0, counting, power loss */
    f->t_valid = -1.0;
    bus->ctx = f;
    bus->select = f_select;
    bus->transfer = f_transfer;
    bus->ce = f_ce;
    bus->delay_us = f_delay;
}

/* The chip's count logic on one validated edge: x4 quadrature, one count per state change. */
static void count_edge(fake_ls *f, uint8_t now) {
    const uint8_t d = (uint8_t)((now - f->seen) & 3u);
    f->seen = now;
    if (d == 0u) return;
    if (d == 2u) {
        f->errors++;
        return;
    }
    if ((f->mdr0 & 0x03u) != LS7366R_MDR0_QUAD_X4 || (f->mdr1 & LS7366R_MDR1_COUNT_OFF)) {
        return; /* other count modes are not modelled: they count nothing here */
    }
    const uint32_t m = mask(f);
    if (d == 1u) {
        if (f->cntr == m) f->str |= LS7366R_STR_CY;
        f->cntr = (f->cntr + 1u) & m;
        f->str |= LS7366R_STR_UD;
    } else {
        if (f->cntr == 0u) f->str |= LS7366R_STR_BW;
        f->cntr = (f->cntr - 1u) & m;
        f->str &= (uint8_t)~LS7366R_STR_UD;
    }
}

/* The shaft moves to p over (t0, t1]: its edges spread evenly over the interval. */
static void fake_shaft_to(fake_ls *f, int64_t p, double t0, double t1) {
    const int64_t n = p > f->shaft ? p - f->shaft : f->shaft - p;
    for (int64_t j = 1; j <= n; ++j) {
        f->shaft += p > f->shaft ? 1 : -1;
        const double t = t0 + (t1 - t0) * (double)j / (double)n;
        if (f->t_valid >= 0.0 && t - f->t_valid < FILTER_CLOCKS / FCKI_HZ) {
            f->lost++;
            continue;
        }
        f->t_valid = t;
        count_edge(f, gray(f->shaft));
    }
}

static void fake_start_at(fake_ls *f, int64_t p) {
    f->shaft = p;
    f->seen = gray(p);
}

static void assert_log(const bus_log *log, const uint32_t *golden, size_t n) {
    for (size_t k = 0; k < n && k < log->n; ++k) {
        if (log->ev[k] != golden[k]) {
            fail_msg("SPI event %zu: 0x%05x, golden 0x%05x", k, (unsigned)log->ev[k],
                     (unsigned)golden[k]);
        }
    }
    assert_int_equal(log->n, n);
}

/* ---- register traffic ------------------------------------------------------------------- */

static void test_init_writes_x4_free_running_4_byte_mode_reads_it_back_and_clears(void **state) {
    (void)state;
    bus_log log = {0};
    fake_ls f;
    spi_bus bus;
    fake_init(&f, &bus, 1, &log);
    f.cntr = 12345u; /* whatever the chip counted before the Mega booted */
    assert_int_equal(ls7366r_init(&bus, LS7366R_MDR0_ROVER, LS7366R_MDR1_ROVER), DRV_OK);
    static const uint32_t golden[] = {
        SEL(1), MOSI(1, 0x88), MOSI(1, 0x03), DES(1), /* WR MDR0: x4, free-run, no index, /1 */
        SEL(1), MOSI(1, 0x90), MOSI(1, 0x00), DES(1), /* WR MDR1: 4 bytes, enabled, no flags */
        SEL(1), MOSI(1, 0x48), MOSI(1, 0x00), DES(1), /* RD MDR0 */
        SEL(1), MOSI(1, 0x50), MOSI(1, 0x00), DES(1), /* RD MDR1 */
        SEL(1), MOSI(1, 0x20), DES(1),                /* CLR CNTR */
        SEL(1), MOSI(1, 0x30), DES(1),                /* CLR STR */
    };
    assert_log(&log, golden, sizeof golden / sizeof golden[0]);
    assert_int_equal(f.mdr0, 0x03);
    assert_int_equal(f.mdr1, 0x00);
    assert_int_equal(f.cntr, 0u);
    assert_int_equal(f.str & LS7366R_STR_PLS, 0); /* the power-loss flag is cleared */
    assert_int_equal(f.str & LS7366R_STR_CEN, LS7366R_STR_CEN);
}

static void test_init_refuses_a_select_with_no_chip_behind_it(void **state) {
    (void)state;
    static const int floating[] = {0x00, 0xFF}; /* MISO pulled down (simavr) or up */
    for (size_t i = 0; i < 2; ++i) {
        bus_log log = {0};
        fake_ls f;
        spi_bus bus;
        fake_init(&f, &bus, 1, &log);
        f.miso_stuck = floating[i];
        assert_int_equal(ls7366r_init(&bus, LS7366R_MDR0_ROVER, LS7366R_MDR1_ROVER),
                         DRV_ERR_DEVICE);
    }
}

static void test_read_pair_latches_both_then_reads_both_otrs_msb_first(void **state) {
    (void)state;
    bus_log log = {0};
    fake_ls f1, f2;
    spi_bus b1, b2;
    fake_init(&f1, &b1, 1, &log);
    fake_init(&f2, &b2, 2, &log);
    assert_int_equal(ls7366r_init(&b1, LS7366R_MDR0_ROVER, LS7366R_MDR1_ROVER), DRV_OK);
    assert_int_equal(ls7366r_init(&b2, LS7366R_MDR0_ROVER, LS7366R_MDR1_ROVER), DRV_OK);
    f1.cntr = 0x12345678u;
    f2.cntr = 0xFEDCBA98u;
    f1.otr = f2.otr = 0xDEADBEEFu; /* a stale snapshot: must be replaced by the LOAD */
    log.n = 0;
    int32_t c[2];
    ls7366r_read_pair(&b1, &b2, c);
    static const uint32_t golden[] = {
        SEL(1), MOSI(1, 0xE8), DES(1), /* LOAD OTR, encoder 1 */
        SEL(2), MOSI(2, 0xE8), DES(2), /* LOAD OTR, encoder 2 */
        SEL(1), MOSI(1, 0x68), MOSI(1, 0), MOSI(1, 0), MOSI(1, 0), MOSI(1, 0), DES(1), /* RD OTR */
        SEL(2), MOSI(2, 0x68), MOSI(2, 0), MOSI(2, 0), MOSI(2, 0), MOSI(2, 0), DES(2),
    };
    assert_log(&log, golden, sizeof golden / sizeof golden[0]);
    assert_int_equal(c[0], 0x12345678);
    assert_int_equal(c[1], -(int32_t)(0x100000000ull - 0xFEDCBA98ull)); /* two's complement */
}

static void test_clear_status_and_clear_status_flags_are_one_instruction_each(void **state) {
    (void)state;
    bus_log log = {0};
    fake_ls f;
    spi_bus bus;
    fake_init(&f, &bus, 1, &log);
    assert_int_equal(ls7366r_init(&bus, LS7366R_MDR0_ROVER, LS7366R_MDR1_ROVER), DRV_OK);
    f.cntr = 77u;
    f.str |= LS7366R_STR_CY | LS7366R_STR_UD;
    log.n = 0;
    assert_int_equal(ls7366r_status(&bus), LS7366R_STR_CY | LS7366R_STR_CEN | LS7366R_STR_UD);
    ls7366r_clear_status(&bus);
    ls7366r_clear(&bus);
    static const uint32_t golden[] = {
        SEL(1), MOSI(1, 0x70), MOSI(1, 0x00), DES(1), /* RD STR */
        SEL(1), MOSI(1, 0x30), DES(1),                /* CLR STR */
        SEL(1), MOSI(1, 0x20), DES(1),                /* CLR CNTR */
    };
    assert_log(&log, golden, sizeof golden / sizeof golden[0]);
    assert_int_equal(f.cntr, 0u);
    assert_int_equal(f.str & LS7366R_STR_CY, 0);
}

static void test_four_big_endian_bytes_are_the_count_modulo_2_32(void **state) {
    (void)state;
    static const struct {
        uint8_t b[4];
        int64_t v;
    } cases[] = {
        {{0x00, 0x00, 0x00, 0x00}, 0},           {{0x00, 0x00, 0x07, 0xD0}, 2000},
        {{0x7F, 0xFF, 0xFF, 0xFF}, 2147483647},  {{0x80, 0x00, 0x00, 0x00}, -2147483648LL},
        {{0xFF, 0xFF, 0xFF, 0xFF}, -1},          {{0xFF, 0xFF, 0xF8, 0x30}, -2000},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; ++i) {
        assert_int_equal(ls7366r_count_from_bytes(cases[i].b), cases[i].v);
    }
}

/* ---- counting a shaft ------------------------------------------------------------------- */

/* The twin's encoder model as the firmware holds it: floor(angle / 2 pi * 2000) mod 2^32. */
static int32_t model_counts(double motor_rad) {
    const int64_t c = (int64_t)floor(motor_rad / (2.0 * TEST_PI) * COUNTS);
    return (int32_t)(uint32_t)(uint64_t)c;
}

static int64_t shaft_counts(double motor_rad) {
    return (int64_t)floor(motor_rad / (2.0 * TEST_PI) * COUNTS);
}

typedef struct {
    fake_ls f[2];
    spi_bus b[2];
    bus_log log;
    double fwd, lat; /* joint angles, rad */
    double t;
    quad_state pcint[2]; /* the pin-change decoder on the same lines, for comparison */
    double pcint_free;   /* time the PCINT handler is free again, s */
    int pcint_pending;
    int64_t prev_shaft[2];
} shaft_rig;

static void shaft_rig_init(shaft_rig *r) {
    memset(r, 0, sizeof *r);
    for (int e = 0; e < 2; ++e) {
        fake_init(&r->f[e], &r->b[e], e + 1, &r->log);
        fake_start_at(&r->f[e], 0);
        assert_int_equal(ls7366r_init(&r->b[e], LS7366R_MDR0_ROVER, LS7366R_MDR1_ROVER), DRV_OK);
        quad_init(&r->pcint[e], 0, 0); /* gray(0): A low, B low */
    }
}

static double motor_angle(const shaft_rig *r, int e) {
    return GEAR * (e == 0 ? r->fwd + r->lat : r->fwd - r->lat); /* eq. 2.1-2.2, rover.xml */
}

#define PCINT_HANDLER_S (194.0 / 16e6) /* docs/drivers.md: longest path of PCINT2_vect */

/* One simulation step: the joints move at (v / R, lateral rate) for STEP_S; both chips see
 * the edges; the PCINT model samples both encoders' lines when its handler is free and an edge
 * is pending (one flag for both, as PCIF2). */
static void shaft_rig_step(shaft_rig *r, double v_mps, double lat_rate) {
    const double t0 = r->t;
    r->fwd += v_mps / SHELL_R * STEP_S;
    r->lat += lat_rate * STEP_S;
    r->t += STEP_S;
    for (int e = 0; e < 2; ++e) {
        const int64_t p = shaft_counts(motor_angle(r, e));
        if (p != r->prev_shaft[e]) r->pcint_pending = 1;
        r->prev_shaft[e] = p;
        fake_shaft_to(&r->f[e], p, t0, r->t);
    }
    if (r->pcint_pending && r->t >= r->pcint_free) {
        for (int e = 0; e < 2; ++e) {
            const uint8_t g = gray(r->prev_shaft[e]);
            quad_step(&r->pcint[e], g == 1u || g == 2u, g == 2u || g == 3u);
        }
        r->pcint_free = r->t + PCINT_HANDLER_S;
        r->pcint_pending = 0;
    }
}

/* Drive for `seconds` at a speed ramping linearly from v0 to v1 (m/s) with a lateral weave;
 * read both chips every tick and compare with the model; returns the mismatching
 * readings (the PCINT decoder's, more than one count off, in *pcint_bad). */
static int drive(shaft_rig *r, double seconds, double v0, double v1, int *pcint_bad) {
    const long steps_per_tick = (long)(TICK_S / STEP_S + 0.5);
    const long ticks = (long)(seconds / TICK_S + 0.5);
    int bad = 0;
    for (long k = 0; k < ticks; ++k) {
        for (long s = 0; s < steps_per_tick; ++s) {
            const double a = ((double)(k * steps_per_tick + s) + 0.5) / (double)(ticks * steps_per_tick);
            shaft_rig_step(r, v0 + (v1 - v0) * a, 0.3 * cos(2.0 * TEST_PI * 0.7 * r->t));
        }
        int32_t c[2];
        r->log.n = 0;
        ls7366r_read_pair(&r->b[0], &r->b[1], c);
        for (int e = 0; e < 2; ++e) {
            if (c[e] != model_counts(motor_angle(r, e))) bad++;
            /* the PCINT count may lag by the one edge its busy handler has not taken yet */
            const int32_t lag = (int32_t)((uint32_t)model_counts(motor_angle(r, e)) -
                                          (uint32_t)quad_count(&r->pcint[e]));
            if (pcint_bad && (lag > 1 || lag < -1)) (*pcint_bad)++;
        }
    }
    return bad;
}

static void test_a_shaft_at_top_speed_and_beyond_is_counted_exactly_every_tick(void **state) {
    (void)state;
    shaft_rig r;
    shaft_rig_init(&r);
    int pcint_bad = 0;
    /* 0 -> 2.5 m/s (MANUAL_CONTROL's full scale), held, on to 5 m/s, back through 0 to
     * -2.5 m/s: 258 000 counts/s per encoder at 2.5 m/s */
    assert_int_equal(drive(&r, 0.3, 0.0, 2.5, &pcint_bad), 0);
    assert_int_equal(drive(&r, 0.3, 2.5, 2.5, &pcint_bad), 0);
    assert_int_equal(drive(&r, 0.2, 2.5, 5.0, &pcint_bad), 0);
    assert_int_equal(drive(&r, 0.4, 5.0, -2.5, &pcint_bad), 0);
    for (int e = 0; e < 2; ++e) {
        assert_int_equal(r.f[e].lost, 0u);
        assert_int_equal(r.f[e].errors, 0u);
    }
    /* a good distance was covered: 2.5 m/s for 0.3 s alone is 0.75 m, ~190 000 counts */
    assert_true(r.fwd * SHELL_R > 1.0);
    /* the pin-change decoder on the very same lines falls behind (the point of the change) */
    assert_true(pcint_bad > 0);
    assert_true(r.pcint[0].errors > 0 || r.pcint[1].errors > 0);
}

static void test_slow_driving_is_exact_for_both_decoders(void **state) {
    (void)state;
    shaft_rig r;
    shaft_rig_init(&r);
    int pcint_bad = 0;
    /* 0.2 m/s: 41 000 edges/s for both encoders, half of what the PCINT handler can take */
    assert_int_equal(drive(&r, 0.5, 0.0, 0.2, &pcint_bad), 0);
    assert_int_equal(drive(&r, 0.5, 0.2, -0.2, &pcint_bad), 0);
    assert_int_equal(pcint_bad, 0);
    assert_int_equal(r.pcint[0].errors, 0);
    assert_int_equal(r.pcint[1].errors, 0);
}

static void test_the_fakes_input_filter_does_lose_counts_far_beyond_the_rover(void **state) {
    (void)state;
    /* edges 4 filter clocks apart at 10 MHz: 2.5 M counts/s per encoder, about 24 m/s; at
     * 30 m/s the fake chip misses edges, so the exactness above is not by construction */
    shaft_rig r;
    shaft_rig_init(&r);
    const int bad = drive(&r, 0.05, 30.0, 30.0, 0);
    assert_true(bad > 0);
    assert_true(r.f[0].lost > 0 && r.f[1].lost > 0);
}

static void test_counts_wrap_through_int32_and_2_32_and_tick_differences_stay_right(
    void **state) {
    (void)state;
    static const uint32_t starts[] = {0x7FFFFF00u, 0xFFFFFF00u};
    for (size_t i = 0; i < 2; ++i) {
        bus_log log = {0};
        fake_ls f;
        spi_bus bus;
        fake_init(&f, &bus, 1, &log);
        assert_int_equal(ls7366r_init(&bus, LS7366R_MDR0_ROVER, LS7366R_MDR1_ROVER), DRV_OK);
        f.cntr = starts[i]; /* as after that many counts of driving */
        fake_start_at(&f, 0);
        ls7366r_latch(&bus);
        int32_t prev = ls7366r_read_otr(&bus);
        int64_t moved = 0;
        for (int k = 0; k < 10; ++k) { /* 51 counts a tick forward: across the wrap */
            fake_shaft_to(&f, f.shaft + 51, (double)k * TICK_S, (double)(k + 1) * TICK_S);
            moved += 51;
            ls7366r_latch(&bus);
            const int32_t now = ls7366r_read_otr(&bus);
            assert_int_equal((int32_t)((uint32_t)now - (uint32_t)prev), 51); /* wrap_diff */
            prev = now;
        }
        assert_int_equal((uint32_t)prev, (uint32_t)(starts[i] + (uint32_t)moved));
        const uint8_t st = ls7366r_status(&bus);
        /* carry only where the 32-bit counter itself wrapped (0xFFFFFFFF -> 0) */
        assert_int_equal(st & LS7366R_STR_CY, i == 1 ? LS7366R_STR_CY : 0);
        for (int k = 0; k < 10; ++k) { /* and back */
            fake_shaft_to(&f, f.shaft - 51, 0.1 + (double)k * TICK_S, 0.1 + (double)(k + 1) * TICK_S);
            ls7366r_latch(&bus);
            const int32_t now = ls7366r_read_otr(&bus);
            assert_int_equal((int32_t)((uint32_t)now - (uint32_t)prev), -51);
            prev = now;
        }
        assert_int_equal((uint32_t)prev, starts[i]);
        assert_int_equal(ls7366r_status(&bus) & LS7366R_STR_BW, i == 1 ? LS7366R_STR_BW : 0);
    }
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_init_writes_x4_free_running_4_byte_mode_reads_it_back_and_clears),
        cmocka_unit_test(test_init_refuses_a_select_with_no_chip_behind_it),
        cmocka_unit_test(test_read_pair_latches_both_then_reads_both_otrs_msb_first),
        cmocka_unit_test(test_clear_status_and_clear_status_flags_are_one_instruction_each),
        cmocka_unit_test(test_four_big_endian_bytes_are_the_count_modulo_2_32),
        cmocka_unit_test(test_a_shaft_at_top_speed_and_beyond_is_counted_exactly_every_tick),
        cmocka_unit_test(test_slow_driving_is_exact_for_both_decoders),
        cmocka_unit_test(test_the_fakes_input_filter_does_lose_counts_far_beyond_the_rover),
        cmocka_unit_test(test_counts_wrap_through_int32_and_2_32_and_tick_differences_stay_right),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
