/* LS7366R counters on the ATmega2560 SPI (datasheet 2549Q section 21), polled. */
#if defined(__AVR__) && defined(__AVR_ATmega2560__)

#include "drv_ls7366r_avr.h"

#include <avr/io.h>

#include "drv_ls7366r.h"
#include "drv_spi_avr.h"

#define CS_ENC1 _BV(PL3) /* pin 46 */
#define CS_ENC2 _BV(PL4) /* pin 45 */

#if LS7366R_AVR_SPI_HZ == F_CPU / 8
#define SPCR_RATE _BV(SPR0)
#define SPSR_RATE _BV(SPI2X)
#elif LS7366R_AVR_SPI_HZ == F_CPU / 4
#define SPCR_RATE 0
#define SPSR_RATE 0
#elif LS7366R_AVR_SPI_HZ == F_CPU / 2
#define SPCR_RATE 0
#define SPSR_RATE _BV(SPI2X)
#else
#error "LS7366R_AVR_SPI_HZ: F_CPU / 8, / 4 or / 2"
#endif

static const uint8_t cs_pin[2] = {CS_ENC1, CS_ENC2};
static spi_bus enc[2];
static uint8_t present; /* bit 0 encoder 1, bit 1 encoder 2 */
static uint8_t saved_spcr, saved_spsr;

static void cs_select(void *ctx, uint8_t active) {
    const uint8_t pin = *(const uint8_t *)ctx;
    if (active) {
        PORTL &= (uint8_t)~pin;
    } else {
        PORTL |= pin;
    }
}

static void no_ce(void *ctx, uint8_t high) {
    (void)ctx;
    (void)high;
}

/* The counters' SCK for the next access, and back to the NRF24's afterwards (SPR1:0 and SPI2X
 * only: the mode bits are the same, 0, for all three chips). */
static void spi_counters(void) {
    saved_spcr = SPCR;
    saved_spsr = SPSR;
    SPCR = (uint8_t)((saved_spcr & (uint8_t)~(_BV(SPR1) | _BV(SPR0))) | SPCR_RATE);
    SPSR = SPSR_RATE;
}

static void spi_restore(void) {
    SPCR = saved_spcr;
    SPSR = (uint8_t)(saved_spsr & _BV(SPI2X));
}

uint8_t ls7366r_avr_init(void) {
    PORTL |= CS_ENC1 | CS_ENC2; /* SS/ high (idle) before the pins drive */
    DDRL |= CS_ENC1 | CS_ENC2;
    spi_bus base;
    spi_avr_init(&base); /* pins, master, mode 0; its transfer() is the one we use */
    present = 0;
    spi_counters();
    for (uint8_t i = 0; i < 2u; ++i) {
        enc[i].ctx = (void *)&cs_pin[i];
        enc[i].select = cs_select;
        enc[i].transfer = base.transfer;
        enc[i].ce = no_ce;
        enc[i].delay_us = base.delay_us;
        if (ls7366r_init(&enc[i], LS7366R_MDR0_ROVER, LS7366R_MDR1_ROVER) == DRV_OK) {
            present |= (uint8_t)(1u << i);
        }
    }
    spi_restore();
    return present;
}

void ls7366r_avr_read(int32_t counts[2]) {
    spi_counters();
    if (present == 3u) {
        ls7366r_read_pair(&enc[0], &enc[1], counts);
    } else {
        for (uint8_t i = 0; i < 2u; ++i) {
            if (present & (1u << i)) {
                ls7366r_latch(&enc[i]);
                counts[i] = ls7366r_read_otr(&enc[i]);
            } else {
                counts[i] = 0;
            }
        }
    }
    spi_restore();
}

void ls7366r_avr_status(uint8_t status[2]) {
    spi_counters();
    for (uint8_t i = 0; i < 2u; ++i) status[i] = (present & (1u << i)) ? ls7366r_status(&enc[i]) : 0u;
    spi_restore();
}

#else
typedef int drv_ls7366r_avr_host_unit; /* ISO C: a translation unit must declare something */
#endif /* __AVR__ && __AVR_ATmega2560__ */
