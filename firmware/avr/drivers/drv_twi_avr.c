/* ATmega2560 TWI master (datasheet 2549Q section 24): the i2c_bus primitives. */
#ifdef __AVR__

#include "drv_twi_avr.h"

#include <avr/io.h>
#include <util/delay.h>
#include <util/twi.h>

#define TWI_SCL_HZ 400000UL
/* SCL = F_CPU / (16 + 2 TWBR 4^TWPS), TWPS 0 (section 24.5.2): 12 at 16 MHz */
#define TWI_TWBR ((F_CPU / TWI_SCL_HZ - 16UL) / 2UL)
/* One byte at 400 kHz is 9 SCL periods (22.5 us, 360 cycles); a poll loop iteration is a few
 * cycles: 2000 iterations are ten bytes' worth, long enough for clock stretching. */
#define TWI_POLL_MAX 2000u

static uint16_t faults;

static int twi_wait(void) {
    for (uint16_t k = 0; k < TWI_POLL_MAX; ++k) {
        if (TWCR & _BV(TWINT)) return DRV_OK;
    }
    ++faults;
    TWCR = _BV(TWEN) | _BV(TWSTO); /* give the bus up */
    return DRV_ERR_BUS;
}

static int twi_start(void *ctx, uint8_t addr7, uint8_t rw) {
    (void)ctx;
    TWCR = _BV(TWINT) | _BV(TWSTA) | _BV(TWEN);
    if (twi_wait() != DRV_OK) return DRV_ERR_BUS;
    const uint8_t st = TW_STATUS;
    if (st != TW_START && st != TW_REP_START) {
        ++faults;
        return DRV_ERR_BUS;
    }
    TWDR = (uint8_t)((addr7 << 1) | (rw & 1u));
    TWCR = _BV(TWINT) | _BV(TWEN);
    if (twi_wait() != DRV_OK) return DRV_ERR_BUS;
    const uint8_t a = TW_STATUS;
    if (a == TW_MT_SLA_ACK || a == TW_MR_SLA_ACK) return DRV_OK;
    if (a == TW_MT_SLA_NACK || a == TW_MR_SLA_NACK) return DRV_ERR_NACK;
    ++faults;
    return DRV_ERR_BUS;
}

static int twi_write(void *ctx, uint8_t byte) {
    (void)ctx;
    TWDR = byte;
    TWCR = _BV(TWINT) | _BV(TWEN);
    if (twi_wait() != DRV_OK) return DRV_ERR_BUS;
    const uint8_t st = TW_STATUS;
    if (st == TW_MT_DATA_ACK) return DRV_OK;
    if (st == TW_MT_DATA_NACK) return DRV_ERR_NACK;
    ++faults;
    return DRV_ERR_BUS;
}

static int twi_read(void *ctx, uint8_t ack) {
    (void)ctx;
    TWCR = (uint8_t)(_BV(TWINT) | _BV(TWEN) | (ack ? _BV(TWEA) : 0u));
    if (twi_wait() != DRV_OK) return DRV_ERR_BUS;
    const uint8_t st = TW_STATUS;
    if (st != (ack ? TW_MR_DATA_ACK : TW_MR_DATA_NACK)) {
        ++faults;
        return DRV_ERR_BUS;
    }
    return TWDR;
}

static void twi_stop(void *ctx) {
    (void)ctx;
    TWCR = _BV(TWINT) | _BV(TWEN) | _BV(TWSTO);
    for (uint16_t k = 0; k < TWI_POLL_MAX && (TWCR & _BV(TWSTO)); ++k) {}
}

static void twi_delay_ms(void *ctx, uint16_t ms) {
    (void)ctx;
    while (ms--) _delay_ms(1);
}

void twi_avr_init(i2c_bus *bus) {
    TWSR = 0;                 /* prescaler 1 */
    TWBR = (uint8_t)TWI_TWBR;
    TWCR = _BV(TWEN);
    bus->ctx = 0;
    bus->start = twi_start;
    bus->write = twi_write;
    bus->read = twi_read;
    bus->stop = twi_stop;
    bus->delay_ms = twi_delay_ms;
}

uint16_t twi_avr_faults(void) { return faults; }

#else
typedef int drv_twi_avr_host_unit; /* ISO C: a translation unit must declare something */
#endif /* __AVR__ */
