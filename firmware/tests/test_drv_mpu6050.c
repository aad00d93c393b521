/* MPU-6050 driver (avr/drivers/drv_mpu6050): the exact I2C traffic of configuration and burst
 * read against golden sequences written from the datasheet (PS-MPU-6000A rev 3.4 section 9.3,
 * "I2C communications protocol"; register map RM-MPU-6000A rev 4.2), a fake bus that models
 * the part's register file, and the scaling against the core's parameters.
 *
 * The fake logs every bus event as a token; the golden sequences below are written by hand
 * from the datasheet: a single-byte write is S AD+W RA DATA P, a burst read is
 * S AD+W RA S AD+R DATA(ACK) ... DATA(NACK) P. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "drv_mpu6050.h"
#include "rc_test_util.h"

/* bus event tokens */
#define EV_S(addr, rw) (0x10000u | ((uint32_t)(addr) << 1) | (rw)) /* START + address byte */
#define EV_W(b) (0x20000u | (uint32_t)(b))                          /* byte written */
#define EV_R(ack) (0x30000u | (uint32_t)(ack))                       /* byte read, ACK/NACK */
#define EV_P 0x40000u                                                /* STOP */
#define EV_D(ms) (0x50000u | (uint32_t)(ms))                         /* delay */
#define ACK 1u
#define NACK 0u

/* register map reset values (rev 4.2 section 3): 0x00 except PWR_MGMT_1 (0x40: SLEEP) and
 * WHO_AM_I (0x68) */
typedef struct {
    uint8_t present;
    uint8_t addr;
    uint8_t regs[128];
    uint8_t ptr;
    uint8_t resets;
} fake_mpu;

typedef struct {
    fake_mpu dev[2];
    uint32_t log[256];
    size_t n;
    fake_mpu *active; /* addressed device, NULL after a NACK */
    uint8_t rw;
    uint8_t expect_reg; /* the next written byte is the register address */
    int fail_read_at;   /* read number that reports a bus fault (-1: never) */
    int reads;
} fake_i2c;

static void fake_mpu_reset(fake_mpu *d) {
    memset(d->regs, 0, sizeof d->regs);
    d->regs[MPU6050_PWR_MGMT_1] = 0x40u;
    d->regs[MPU6050_WHO_AM_I] = 0x68u;
}

static void log_ev(fake_i2c *f, uint32_t ev) {
    assert_true(f->n < sizeof f->log / sizeof f->log[0]);
    f->log[f->n++] = ev;
}

static int f_start(void *ctx, uint8_t addr7, uint8_t rw) {
    fake_i2c *f = ctx;
    log_ev(f, EV_S(addr7, rw));
    f->active = NULL;
    for (int k = 0; k < 2; ++k) {
        if (f->dev[k].present && f->dev[k].addr == addr7) f->active = &f->dev[k];
    }
    f->rw = rw;
    f->expect_reg = (uint8_t)(rw == I2C_WRITE);
    return f->active ? DRV_OK : DRV_ERR_NACK;
}

static int f_write(void *ctx, uint8_t b) {
    fake_i2c *f = ctx;
    log_ev(f, EV_W(b));
    if (!f->active || f->rw != I2C_WRITE) return DRV_ERR_NACK;
    fake_mpu *d = f->active;
    if (f->expect_reg) {
        d->ptr = b;
        f->expect_reg = 0;
    } else if (d->ptr == MPU6050_PWR_MGMT_1 && (b & 0x80u)) {
        fake_mpu_reset(d); /* DEVICE_RESET: defaults, the bit clears itself */
        d->resets++;
        d->ptr++;
    } else {
        d->regs[d->ptr++ & 0x7Fu] = b;
    }
    return DRV_OK;
}

static int f_read(void *ctx, uint8_t ack) {
    fake_i2c *f = ctx;
    log_ev(f, EV_R(ack));
    if (f->reads++ == f->fail_read_at) return DRV_ERR_BUS;
    fake_mpu *d = f->active;
    return d ? d->regs[d->ptr++ & 0x7Fu] : 0xFF;
}

static void f_stop(void *ctx) { log_ev(ctx, EV_P); }

static void f_delay(void *ctx, uint16_t ms) { log_ev(ctx, EV_D(ms)); }

static void fake_init(fake_i2c *f, i2c_bus *bus) {
    memset(f, 0, sizeof *f);
    f->dev[0].addr = MPU6050_ADDR_AD0_LOW;
    f->dev[1].addr = MPU6050_ADDR_AD0_HIGH;
    f->dev[0].present = f->dev[1].present = 1;
    fake_mpu_reset(&f->dev[0]);
    fake_mpu_reset(&f->dev[1]);
    f->fail_read_at = -1;
    bus->ctx = f;
    bus->start = f_start;
    bus->write = f_write;
    bus->read = f_read;
    bus->stop = f_stop;
    bus->delay_ms = f_delay;
}

static void assert_log(const fake_i2c *f, const uint32_t *golden, size_t n) {
    for (size_t k = 0; k < n && k < f->n; ++k) {
        if (f->log[k] != golden[k]) {
            fail_msg("bus event %zu: 0x%05x, golden 0x%05x", k, (unsigned)f->log[k],
                     (unsigned)golden[k]);
        }
    }
    assert_int_equal(f->n, n);
}

/* single-byte write, datasheet 9.3 */
#define WRITE(a, reg, val) EV_S(a, 0), EV_W(reg), EV_W(val), EV_P

static void test_init_bus_traffic_is_the_datasheet_sequence(void **state) {
    (void)state;
    const uint8_t a = 0x68u;
    const uint32_t golden[] = {
        /* WHO_AM_I (0x75): S AD+W RA S AD+R DATA NACK P */
        EV_S(a, 0), EV_W(0x75), EV_S(a, 1), EV_R(NACK), EV_P,
        WRITE(a, 0x6B, 0x80), EV_D(100), /* PWR_MGMT_1: DEVICE_RESET, then 100 ms */
        WRITE(a, 0x6B, 0x01),            /* PWR_MGMT_1: SLEEP 0, CLKSEL 1 (PLL, X gyro) */
        WRITE(a, 0x19, 0x00),            /* SMPLRT_DIV 0: 1 kHz with the DLPF on */
        WRITE(a, 0x1A, 0x03),            /* CONFIG: DLPF_CFG 3 (44 / 42 Hz) */
        WRITE(a, 0x1B, 0x08),            /* GYRO_CONFIG: FS_SEL 1 in bits 4:3 */
        WRITE(a, 0x1C, 0x08),            /* ACCEL_CONFIG: AFS_SEL 1 in bits 4:3 */
    };
    fake_i2c f;
    i2c_bus bus;
    fake_init(&f, &bus);
    assert_int_equal(mpu6050_init(&bus, a), DRV_OK);
    assert_log(&f, golden, sizeof golden / sizeof golden[0]);
    assert_int_equal(f.dev[0].resets, 1);
}

/* The configured full scales are the ones the core divides by: register map 4.4 / 4.5 give
 * 131 / 2^FS_SEL LSB/(deg/s) and 16384 / 2^AFS_SEL LSB/g. */
static void test_configured_full_scales_match_the_cores_scaling(void **state) {
    (void)state;
    fake_i2c f;
    i2c_bus bus;
    fake_init(&f, &bus);
    assert_int_equal(mpu6050_init(&bus, MPU6050_ADDR_AD0_HIGH), DRV_OK);
    const uint8_t *r = f.dev[1].regs;
    assert_int_equal(r[MPU6050_PWR_MGMT_1] & 0x40u, 0); /* awake */
    assert_int_equal(r[MPU6050_PWR_MGMT_1] & 0x07u, 1); /* CLKSEL 1 */
    const unsigned fs_sel = (r[MPU6050_GYRO_CONFIG] >> 3) & 3u;
    const unsigned afs_sel = (r[MPU6050_ACCEL_CONFIG] >> 3) & 3u;
    rc_params p;
    rc_params_default(&p);
    assert_near(131.0 / (1u << fs_sel), p.gyro_lsb_per_dps, 0.05);
    assert_near(16384.0 / (1u << afs_sel), p.accel_lsb_per_g, 1e-9);
    /* the DLPF bandwidth is below the tick's Nyquist rate */
    const double dlpf_gyro_hz[] = {256, 188, 98, 42, 20, 10, 5};
    assert_true(dlpf_gyro_hz[r[MPU6050_CONFIG] & 7u] < 0.5 / p.tick_s);
    /* the IMU at AD0 low was not touched */
    assert_int_equal(f.dev[0].regs[MPU6050_PWR_MGMT_1], 0x40);
    assert_int_equal(f.dev[0].resets, 0);
}

static void test_burst_read_traffic_and_big_endian_decoding(void **state) {
    (void)state;
    const uint8_t a = 0x69u;
    fake_i2c f;
    i2c_bus bus;
    fake_init(&f, &bus);
    /* ACCEL_XOUT_H (0x3B) .. GYRO_ZOUT_L (0x48), high byte first */
    const uint8_t raw[14] = {
        0x00, 0x00, 0xFF, 0xFF, 0x20, 0x00, /* accel 0, -1, +8192 (1 g at AFS_SEL 1) */
        0xFA, 0x10,                         /* temp -1520: 36.53 - 1520/340 = 32.06 C */
        0x7F, 0xFF, 0x80, 0x00, 0xFF, 0x7D, /* gyro 32767, -32768, -131 */
    };
    memcpy(&f.dev[1].regs[0x3B], raw, sizeof raw);
    mpu6050_sample s;
    memset(&s, 0x55, sizeof s);
    assert_int_equal(mpu6050_read(&bus, a, &s), DRV_OK);
    const uint32_t golden[] = {
        EV_S(a, 0), EV_W(0x3B), EV_S(a, 1), /* from ACCEL_XOUT_H, repeated START */
        EV_R(ACK), EV_R(ACK), EV_R(ACK), EV_R(ACK), EV_R(ACK), EV_R(ACK), EV_R(ACK),
        EV_R(ACK), EV_R(ACK), EV_R(ACK), EV_R(ACK), EV_R(ACK), EV_R(ACK),
        EV_R(NACK), EV_P, /* the 14th byte NACKed, then STOP */
    };
    assert_log(&f, golden, sizeof golden / sizeof golden[0]);
    assert_int_equal(s.accel[0], 0);
    assert_int_equal(s.accel[1], -1);
    assert_int_equal(s.accel[2], 8192);
    assert_int_equal(s.temp, -1520);
    assert_int_equal(s.gyro[0], 32767);
    assert_int_equal(s.gyro[1], -32768);
    assert_int_equal(s.gyro[2], -131);
}

/* A physical rate and force, encoded by the datasheet's sensitivities at the configured full
 * scales, come out of the driver as counts the core turns back into the same rate and force. */
static void test_raw_counts_scale_back_to_the_physical_values_in_the_core(void **state) {
    (void)state;
    const double rate_dps = -123.4, force_g = 0.7071;
    const int16_t gyro = (int16_t)lround(rate_dps * 65.5);
    const int16_t acc = (int16_t)lround(force_g * 8192.0);
    uint8_t raw[14] = {0};
    raw[2] = (uint8_t)((uint16_t)acc >> 8);
    raw[3] = (uint8_t)acc;
    raw[10] = (uint8_t)((uint16_t)gyro >> 8);
    raw[11] = (uint8_t)gyro;
    mpu6050_sample s;
    mpu6050_parse_burst(raw, &s);
    rc_params p;
    rc_params_default(&p);
    assert_near(s.gyro[1] / p.gyro_lsb_per_dps, rate_dps, 0.5 / 65.5);
    assert_near(s.accel[1] / p.accel_lsb_per_g, force_g, 0.5 / 8192.0);
}

static void test_missing_imu_is_reported_and_nothing_is_written(void **state) {
    (void)state;
    fake_i2c f;
    i2c_bus bus;
    fake_init(&f, &bus);
    f.dev[0].present = 0;
    assert_int_equal(mpu6050_init(&bus, MPU6050_ADDR_AD0_LOW), DRV_ERR_NACK);
    const uint32_t golden[] = {EV_S(0x68, 0), EV_P}; /* address NACKed: STOP, give up */
    assert_log(&f, golden, 2);
    mpu6050_sample s = {{1, 2, 3}, 4, {5, 6, 7}};
    assert_int_equal(mpu6050_read(&bus, MPU6050_ADDR_AD0_LOW, &s), DRV_ERR_NACK);
    assert_int_equal(s.gyro[2], 7); /* the last sample stays */
}

static void test_other_part_on_the_address_is_refused_before_configuration(void **state) {
    (void)state;
    fake_i2c f;
    i2c_bus bus;
    fake_init(&f, &bus);
    f.dev[0].regs[MPU6050_WHO_AM_I] = 0x70u; /* an MPU-6500 */
    assert_int_equal(mpu6050_init(&bus, MPU6050_ADDR_AD0_LOW), DRV_ERR_DEVICE);
    assert_int_equal(f.n, 5); /* the WHO_AM_I read only */
    assert_int_equal(f.dev[0].resets, 0);
}

static void test_bus_fault_mid_burst_keeps_the_last_sample_and_releases_the_bus(void **state) {
    (void)state;
    fake_i2c f;
    i2c_bus bus;
    fake_init(&f, &bus);
    f.fail_read_at = 6;
    mpu6050_sample s = {{1, 2, 3}, 4, {5, 6, 7}};
    assert_int_equal(mpu6050_read(&bus, MPU6050_ADDR_AD0_LOW, &s), DRV_ERR_BUS);
    assert_int_equal(s.accel[0], 1);
    assert_int_equal(s.gyro[2], 7);
    assert_int_equal(f.log[f.n - 1], EV_P);
    assert_int_equal(f.n, 3 + 7 + 1); /* S W S, reads up to the failing one, STOP */
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_init_bus_traffic_is_the_datasheet_sequence),
        cmocka_unit_test(test_configured_full_scales_match_the_cores_scaling),
        cmocka_unit_test(test_burst_read_traffic_and_big_endian_decoding),
        cmocka_unit_test(test_raw_counts_scale_back_to_the_physical_values_in_the_core),
        cmocka_unit_test(test_missing_imu_is_reported_and_nothing_is_written),
        cmocka_unit_test(test_other_part_on_the_address_is_refused_before_configuration),
        cmocka_unit_test(test_bus_fault_mid_burst_keeps_the_last_sample_and_releases_the_bus),
    };
    return cmocka_run_group_tests_name("drv_mpu6050", tests, NULL, NULL);
}
