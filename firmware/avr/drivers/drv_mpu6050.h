/*
 * MPU-6050 driver (InvenSense PS-MPU-6000A rev 3.4 and RM-MPU-6000A rev 4.2, the register
 * map): configuration, 14-byte burst read, and the raw counts rover_core expects.
 *
 * Two parts on one I2C bus (TWI, pins 20 SDA / 21 SCL, 400 kHz): the pendulum IMU with AD0 low
 * (address 0x68) and the differential-box IMU with AD0 high (0x69). The driver hands rc_inputs
 * the raw two's-complement counts unchanged (sensor frame x, y, z), at the full scales the core
 * scales by (rc_params: gyro_lsb_per_dps 65.5 = FS_SEL 1, +-500 deg/s; accel_lsb_per_g 8192 =
 * AFS_SEL 1, +-4 g), which is also what the twin's sensor model (sim/sensors.py) produces.
 *
 * Pure: the configuration is a table of register writes (mpu6050_config), the burst is parsed
 * by mpu6050_parse_burst; the bus transactions go through an i2c_bus (drv_bus.h).
 */
#ifndef DRV_MPU6050_H
#define DRV_MPU6050_H

#include <stdint.h>

#include "drv_bus.h"

/* I2C addresses (datasheet 9.2: 0b110100x, x = AD0 pin). */
#define MPU6050_ADDR_AD0_LOW 0x68u  /* pendulum IMU */
#define MPU6050_ADDR_AD0_HIGH 0x69u /* differential-box IMU */

/* Registers used (register map rev 4.2). */
#define MPU6050_SMPLRT_DIV 0x19u   /* sample rate = gyro output rate / (1 + SMPLRT_DIV) */
#define MPU6050_CONFIG 0x1Au       /* EXT_SYNC_SET [5:3], DLPF_CFG [2:0] */
#define MPU6050_GYRO_CONFIG 0x1Bu  /* FS_SEL [4:3] */
#define MPU6050_ACCEL_CONFIG 0x1Cu /* AFS_SEL [4:3] */
#define MPU6050_ACCEL_XOUT_H 0x3Bu /* first of 14: accel x,y,z, temp, gyro x,y,z (big endian) */
#define MPU6050_PWR_MGMT_1 0x6Bu   /* DEVICE_RESET [7], SLEEP [6], CLKSEL [2:0] */
#define MPU6050_WHO_AM_I 0x75u     /* 0x68 whatever AD0 is */

#define MPU6050_WHO_AM_I_VALUE 0x68u
#define MPU6050_BURST_LEN 14u

/* The chosen settings (value written, and why). */
#define MPU6050_PWR_RESET 0x80u   /* DEVICE_RESET: all registers to their defaults */
#define MPU6050_RESET_MS 100u     /* wait after DEVICE_RESET (register map 4.28: 100 ms) */
#define MPU6050_PWR_CLK_PLL_X 0x01u /* wake (SLEEP 0), CLKSEL 1: PLL on the X gyro (more
                                      stable than the 8 MHz oscillator, section 4.28) */
#define MPU6050_DLPF_44HZ 0x03u   /* DLPF_CFG 3: accel 44 Hz, gyro 42 Hz bandwidth: below the
                                     50 Hz Nyquist rate of the 100 Hz control tick */
#define MPU6050_SMPLRT_1KHZ 0x00u /* 1 kHz output (DLPF on): a sample at most 1 ms old at every
                                     tick, whatever the phase of the tick to the IMU clock */
#define MPU6050_FS_SEL_1 0x08u    /* FS_SEL 1: +-500 deg/s, 65.5 LSB/(deg/s) */
#define MPU6050_AFS_SEL_1 0x08u   /* AFS_SEL 1: +-4 g, 8192 LSB/g */

/* One step of the configuration: write value to reg, then wait delay_ms. */
typedef struct {
    uint8_t reg;
    uint8_t value;
    uint8_t delay_ms;
} mpu6050_write;

/* The configuration writes, in order (n_out: how many). */
const mpu6050_write *mpu6050_config(uint8_t *n_out);

/* One sample: raw counts exactly as the part delivers them. temp: raw count, deg C =
 * temp / 340 + 36.53 (register map 4.18). */
typedef struct {
    int16_t accel[3]; /* LSB, +8192 per g at AFS_SEL 1 */
    int16_t temp;     /* LSB */
    int16_t gyro[3];  /* LSB, 65.5 per deg/s at FS_SEL 1 */
} mpu6050_sample;

/* Decode the 14-byte burst read from ACCEL_XOUT_H (high byte first, two's complement). */
void mpu6050_parse_burst(const uint8_t raw[MPU6050_BURST_LEN], mpu6050_sample *s);

/* Single-register write (S AD+W RA DATA P, datasheet 9.3). Returns DRV_OK or DRV_ERR_*. */
int mpu6050_write_reg(const i2c_bus *bus, uint8_t addr7, uint8_t reg, uint8_t value);

/* Burst read of n bytes from reg (S AD+W RA S AD+R DATA.. NACK P, datasheet 9.3). */
int mpu6050_read_regs(const i2c_bus *bus, uint8_t addr7, uint8_t reg, uint8_t *out, uint8_t n);

/* Check WHO_AM_I, then write mpu6050_config() with its delays. Returns DRV_OK;
 * DRV_ERR_NACK when nothing answers at addr7 (wiring, AD0 level); DRV_ERR_DEVICE when the
 * part answers but WHO_AM_I is not 0x68 (not an MPU-6050/6000); DRV_ERR_BUS on a bus fault. */
int mpu6050_init(const i2c_bus *bus, uint8_t addr7);

/* One burst read into s. On failure s is left as it was and a DRV_ERR_* is returned. */
int mpu6050_read(const i2c_bus *bus, uint8_t addr7, mpu6050_sample *s);

#endif /* DRV_MPU6050_H */
