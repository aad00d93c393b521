/*
 * Every driver wired into a flight loop: the reference for avr/main.c's integration, built as
 * its own program (build/avr/drivers_example.elf, `make -C firmware avr-drivers`, also run by
 * `make avr`) so its flash, RAM and stack are reported and it cannot rot. Compiled only with
 * -DDRV_EXAMPLE_MAIN; in every other build this file is empty.
 *
 * Boot: ESCONs first (enables low), buses, encoders, ADC, tick, interrupts on, 100 ms for the
 * IMUs' and the radio's power-on, then the IMUs and the radio. An IMU that fails its init
 * keeps the motors disabled for good (the core would fly on zeros); a radio that fails leaves
 * the rover on the ground-link failsafe (no commands ever arrive).
 *
 * Each 10 ms tick: the sample time from the tick count, both IMU bursts (~0.4 ms each at
 * 400 kHz), both encoder counts, the ADC codes of the set started a tick earlier, rc_tick, the
 * ESCON set values and enables, the telemetry frames due into the transmit buffer, the tick's
 * overrun book. Between ticks: the radio (TX results, ACK payloads to rc_link_rx, the
 * transmit buffer out in payloads of at most 32 bytes while the TX FIFO has room).
 */
#ifdef DRV_EXAMPLE_MAIN

#include <avr/interrupt.h>
#include <avr/io.h>
#include <string.h>
#include <util/delay.h>

#include "drv_adc_avr.h"
#include "drv_escon_avr.h"
#include "drv_mpu6050.h"
#include "drv_nrf24.h"
#include "drv_quad_avr.h"
#include "drv_spi_avr.h"
#include "drv_tick.h"
#include "drv_tick_avr.h"
#include "drv_twi_avr.h"
#include "rover_core.h"
#include "rover_link.h"

#define IMU_PEND MPU6050_ADDR_AD0_LOW
#define IMU_DIFF MPU6050_ADDR_AD0_HIGH
#define TX_BUF 192u

static rc_ctx core;
static rc_link link;
static rc_inputs in;
static rc_outputs out;
static i2c_bus i2c;
static spi_bus spi;
static nrf24 radio;
static tick_account book;
static uint8_t tx_buf[TX_BUF]; /* rc_link_tx's frames, sent from tx_next on */
static uint16_t tx_len, tx_next;
static uint16_t imu_errors;

static void imu_into(const mpu6050_sample *s, int16_t gyro[3], int16_t accel[3]) {
    memcpy(gyro, s->gyro, sizeof s->gyro);
    memcpy(accel, s->accel, sizeof s->accel);
}

static void sensors_read(void) {
    mpu6050_sample s;
    if (mpu6050_read(&i2c, IMU_PEND, &s) == DRV_OK) {
        imu_into(&s, in.gyro_pend, in.accel_pend);
    } else {
        ++imu_errors; /* the last good sample stays in `in` */
    }
    if (mpu6050_read(&i2c, IMU_DIFF, &s) == DRV_OK) {
        imu_into(&s, in.gyro_diff, in.accel_diff);
    } else {
        ++imu_errors;
    }
    quad_avr_read(in.encoder);
    in.adc_fresh = adc_avr_take(&in.adc_pack_v, &in.adc_pack_i);
    adc_avr_start(); /* converted by the next tick */
}

static void radio_service(uint8_t radio_ok) {
    if (!radio_ok) return;
    nrf24_poll(&radio);
    uint8_t buf[NRF24_MAX_PAYLOAD];
    uint8_t n;
    while ((n = nrf24_receive(&radio, buf)) != 0u) rc_link_rx(&link, &core, buf, n, in.t_us);
    while (tx_next < tx_len) {
        const uint16_t left = (uint16_t)(tx_len - tx_next);
        const uint8_t chunk = (uint8_t)(left < NRF24_MAX_PAYLOAD ? left : NRF24_MAX_PAYLOAD);
        if (nrf24_send(&radio, &tx_buf[tx_next], chunk) != DRV_OK) break; /* FIFO full */
        tx_next = (uint16_t)(tx_next + chunk);
    }
}

/* The core from the default table, which lives on this function's stack only (noinline: not
 * in main's frame for the life of the loop, as in main.c). */
static __attribute__((noinline)) void core_boot(void) {
    rc_params p;
    rc_params_default(&p);
    escon_avr_init(p.current_limit_a); /* motors disabled before anything else */
    if (rc_init(&core, &p) != 0) {
        for (;;) {}
    }
}

int main(void) {
    core_boot();
    rc_link_init(&link, 1u, MAV_COMP_ID_AUTOPILOT1);
    twi_avr_init(&i2c);
    spi_avr_init(&spi);
    quad_avr_init();
    adc_avr_init();
    tick_avr_init();
    sei();
    _delay_ms(100); /* MPU-6050 start-up, nRF24L01+ Tpor */

    const uint8_t imu_ok =
        mpu6050_init(&i2c, IMU_PEND) == DRV_OK && mpu6050_init(&i2c, IMU_DIFF) == DRV_OK;
    nrf24_config rc;
    nrf24_config_default(&rc);
    const uint8_t radio_ok = nrf24_init(&radio, &spi, &rc) == DRV_OK;

    tick_account_init(&book, tick_avr_counter());
    adc_avr_start();
    for (;;) {
        while (!tick_due(&book, tick_avr_counter())) radio_service(radio_ok);
        tick_account_begin(&book, tick_avr_counter());
        in.t_us = tick_time_us(&book, TICK_AVR_PERIOD_US);
        sensors_read();
        rc_tick(&core, &in, &out);
        escon_avr_write(out.current_a, imu_ok ? out.mode : (uint8_t)RC_MODE_DISARMED);
        if (tx_next >= tx_len) { /* the last tick's frames are out: room for this tick's */
            tx_len = rc_link_tx(&link, &core, &in, &out, tx_buf, TX_BUF, in.t_us);
            tx_next = 0;
        }
        tick_account_end(&book, tick_avr_counter());
    }
}

#else
typedef int drv_example_unused; /* ISO C: a translation unit must declare something */
#endif /* DRV_EXAMPLE_MAIN */
