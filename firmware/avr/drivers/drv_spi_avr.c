/* ATmega2560 / ATmega328P SPI master (datasheets 2549Q section 21, DS40002061 section 19),
 * polled. The SPI block is the same on both; only the pins differ (the table below). */
#ifdef __AVR__

#include "drv_spi_avr.h"

#include <avr/io.h>
#include <util/delay.h>

#if defined(__AVR_ATmega2560__)
#define SPI_CSN PB0 /* the hardware SS, pin 53 */
#define SPI_SCK PB1
#define SPI_MOSI PB2
#define SPI_CE_PORT PORTL
#define SPI_CE_DDR DDRL
#define SPI_CE PL0 /* pin 49 */
#elif defined(__AVR_ATmega328P__)
#define SPI_CSN PB2 /* the hardware SS, D10 */
#define SPI_SCK PB5
#define SPI_MOSI PB3
#define SPI_CE_PORT PORTB
#define SPI_CE_DDR DDRB
#define SPI_CE PB1 /* D9 */
#else
#error "drv_spi_avr: no pin table for this MCU; add its SS, SCK, MOSI and CE pins"
#endif

static void spi_select(void *ctx, uint8_t active) {
    (void)ctx;
    if (active) {
        PORTB &= (uint8_t)~_BV(SPI_CSN);
    } else {
        PORTB |= _BV(SPI_CSN);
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
        SPI_CE_PORT |= _BV(SPI_CE);
    } else {
        SPI_CE_PORT &= (uint8_t)~_BV(SPI_CE);
    }
}

static void spi_delay_us(void *ctx, uint16_t us) {
    (void)ctx;
    while (us--) _delay_us(1);
}

void spi_avr_init(spi_bus *bus) {
    PORTB |= _BV(SPI_CSN);                    /* CSN high (idle) before it is an output */
    DDRB |= _BV(SPI_CSN) | _BV(SPI_SCK) | _BV(SPI_MOSI); /* SS/CSN, SCK, MOSI out; MISO in */
    SPI_CE_PORT &= (uint8_t)~_BV(SPI_CE);
    SPI_CE_DDR |= _BV(SPI_CE);                /* CE */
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
