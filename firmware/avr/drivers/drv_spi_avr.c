/* ATmega2560 SPI master (datasheet 2549Q section 21), polled. */
#ifdef __AVR__

#include "drv_spi_avr.h"

#include <avr/io.h>
#include <util/delay.h>

static void spi_select(void *ctx, uint8_t active) {
    (void)ctx;
    if (active) {
        PORTB &= (uint8_t)~_BV(PB0);
    } else {
        PORTB |= _BV(PB0);
    }
}

static uint8_t spi_transfer(void *ctx, uint8_t out) {
    (void)ctx;
    SPDR = out;
    while (!(SPSR & _BV(SPIF))) {} /* 16 cycles at 8 MHz: bounded by the hardware */
    return SPDR;
}

static void spi_ce(void *ctx, uint8_t high) {
    (void)ctx;
    if (high) {
        PORTL |= _BV(PL0);
    } else {
        PORTL &= (uint8_t)~_BV(PL0);
    }
}

static void spi_delay_us(void *ctx, uint16_t us) {
    (void)ctx;
    while (us--) _delay_us(1);
}

void spi_avr_init(spi_bus *bus) {
    PORTB |= _BV(PB0);                        /* CSN high (idle) before it is an output */
    DDRB |= _BV(PB0) | _BV(PB1) | _BV(PB2);   /* SS/CSN, SCK, MOSI out; MISO in */
    PORTL &= (uint8_t)~_BV(PL0);
    DDRL |= _BV(PL0);                         /* CE */
    SPCR = _BV(SPE) | _BV(MSTR);              /* master, mode 0, MSB first */
    SPSR = _BV(SPI2X);                        /* F_CPU / 2 */
    bus->ctx = 0;
    bus->select = spi_select;
    bus->transfer = spi_transfer;
    bus->ce = spi_ce;
    bus->delay_us = spi_delay_us;
}

#else
typedef int drv_spi_avr_host_unit; /* ISO C: a translation unit must declare something */
#endif /* __AVR__ */
