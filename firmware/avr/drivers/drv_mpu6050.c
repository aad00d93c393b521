/* MPU-6050 driver, pure part: register sequences and burst decoding over an i2c_bus. */
#include "drv_mpu6050.h"

static const mpu6050_write CONFIG[] = {
    {MPU6050_PWR_MGMT_1, MPU6050_PWR_RESET, MPU6050_RESET_MS},
    {MPU6050_PWR_MGMT_1, MPU6050_PWR_CLK_PLL_X, 0u},
    {MPU6050_SMPLRT_DIV, MPU6050_SMPLRT_1KHZ, 0u},
    {MPU6050_CONFIG, MPU6050_DLPF_44HZ, 0u},
    {MPU6050_GYRO_CONFIG, MPU6050_FS_SEL_1, 0u},
    {MPU6050_ACCEL_CONFIG, MPU6050_AFS_SEL_1, 0u},
};

const mpu6050_write *mpu6050_config(uint8_t *n_out) {
    *n_out = (uint8_t)(sizeof CONFIG / sizeof CONFIG[0]);
    return CONFIG;
}

static int16_t be16(const uint8_t *p) {
    /* through uint16_t: the conversion to int16_t of values >= 0x8000 is the two's complement
     * one on every compiler this builds with (gcc, avr-gcc) */
    return (int16_t)(uint16_t)(((uint16_t)p[0] << 8) | p[1]);
}

void mpu6050_parse_burst(const uint8_t raw[MPU6050_BURST_LEN], mpu6050_sample *s) {
    for (uint8_t k = 0; k < 3u; ++k) {
        s->accel[k] = be16(&raw[2u * k]);
        s->gyro[k] = be16(&raw[8u + 2u * k]);
    }
    s->temp = be16(&raw[6]);
}

int mpu6050_write_reg(const i2c_bus *bus, uint8_t addr7, uint8_t reg, uint8_t value) {
    int rc = bus->start(bus->ctx, addr7, I2C_WRITE);
    if (rc == DRV_OK) rc = bus->write(bus->ctx, reg);
    if (rc == DRV_OK) rc = bus->write(bus->ctx, value);
    bus->stop(bus->ctx);
    return rc;
}

int mpu6050_read_regs(const i2c_bus *bus, uint8_t addr7, uint8_t reg, uint8_t *out, uint8_t n) {
    int rc = bus->start(bus->ctx, addr7, I2C_WRITE);
    if (rc == DRV_OK) rc = bus->write(bus->ctx, reg);
    if (rc == DRV_OK) rc = bus->start(bus->ctx, addr7, I2C_READ); /* repeated START */
    for (uint8_t k = 0; rc == DRV_OK && k < n; ++k) {
        const int b = bus->read(bus->ctx, (uint8_t)(k + 1u < n)); /* NACK the last byte */
        if (b < 0) {
            rc = b;
        } else {
            out[k] = (uint8_t)b;
        }
    }
    bus->stop(bus->ctx);
    return rc;
}

int mpu6050_init(const i2c_bus *bus, uint8_t addr7) {
    uint8_t who = 0;
    int rc = mpu6050_read_regs(bus, addr7, MPU6050_WHO_AM_I, &who, 1u);
    if (rc != DRV_OK) return rc;
    if (who != MPU6050_WHO_AM_I_VALUE) return DRV_ERR_DEVICE;
    uint8_t n;
    const mpu6050_write *w = mpu6050_config(&n);
    for (uint8_t k = 0; k < n; ++k) {
        rc = mpu6050_write_reg(bus, addr7, w[k].reg, w[k].value);
        if (rc != DRV_OK) return rc;
        if (w[k].delay_ms) bus->delay_ms(bus->ctx, w[k].delay_ms);
    }
    return DRV_OK;
}

int mpu6050_read(const i2c_bus *bus, uint8_t addr7, mpu6050_sample *s) {
    uint8_t raw[MPU6050_BURST_LEN];
    const int rc = mpu6050_read_regs(bus, addr7, MPU6050_ACCEL_XOUT_H, raw, MPU6050_BURST_LEN);
    if (rc == DRV_OK) mpu6050_parse_burst(raw, s);
    return rc;
}
