/*
 * Bus interfaces of the Arduino Mega drivers: the seam between a driver's pure part (register
 * sequences, decoding; compiled on the host and on the AVR) and its thin hardware part.
 *
 * A driver never touches a peripheral register itself: it calls the functions of one of these
 * structs. On the AVR they are the TWI (drv_twi_avr.c) and SPI (drv_spi_avr.c) implementations;
 * in the host tests a recording fake that logs every bus event and answers like the chip's
 * datasheet says, so the exact bus traffic of each driver can be compared with a golden
 * sequence.
 */
#ifndef DRV_BUS_H
#define DRV_BUS_H

#include <stdint.h>

/* Result of a bus primitive: 0 = acknowledged / done, negative = failure. */
#define DRV_OK 0
#define DRV_ERR_NACK (-1)    /* I2C: no acknowledge (device absent, wrong address) */
#define DRV_ERR_BUS (-2)     /* bus fault: arbitration lost, timeout, stuck line */
#define DRV_ERR_DEVICE (-3)  /* the device answered, but not as the datasheet says */
#define DRV_ERR_BUSY (-4)    /* the device cannot take this now (a FIFO is full) */

/* An I2C master, at the level of the bus conditions (UM10204: START, byte, ACK, STOP).
 * start() sends a START (or a repeated START when the bus is already held) and the address
 * byte addr7 << 1 | rw (rw 1 = read); write() sends one byte; both return DRV_OK when the
 * slave acknowledged. read() clocks in one byte and answers ACK (ack = 1: more bytes wanted)
 * or NACK (ack = 0: the last byte); it returns the byte, or a negative DRV_ERR_* on a bus
 * fault. stop() releases the bus. delay_ms() waits (for power-up and reset times). */
typedef struct {
    void *ctx;
    int (*start)(void *ctx, uint8_t addr7, uint8_t rw);
    int (*write)(void *ctx, uint8_t byte);
    int (*read)(void *ctx, uint8_t ack);
    void (*stop)(void *ctx);
    void (*delay_ms)(void *ctx, uint16_t ms);
} i2c_bus;

#define I2C_WRITE 0u
#define I2C_READ 1u

/* An SPI master (mode 0, MSB first) with one chip select and one extra control line.
 * select(1) pulls the chip select low (active) and select(0) releases it; transfer() shifts
 * one byte out on MOSI and returns the byte shifted in on MISO at the same time; ce() drives
 * the device's enable line (the NRF24's CE: 1 = high); delay_us() waits. */
typedef struct {
    void *ctx;
    void (*select)(void *ctx, uint8_t active);
    uint8_t (*transfer)(void *ctx, uint8_t out);
    void (*ce)(void *ctx, uint8_t high);
    void (*delay_us)(void *ctx, uint16_t us);
} spi_bus;

#endif /* DRV_BUS_H */
