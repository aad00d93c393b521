/* The signing store on the ATmega2560 EEPROM (datasheet 2549Q 8.6.3 EECR: EEPM1:0 = 00, erase
 * and write in one 3.4 ms operation; EEMPE then EEPE within four cycles). */
#ifdef __AVR__

#include "drv_sign_store_avr.h"

#include <avr/io.h>
#include <util/atomic.h>

static uint8_t ee_read(void *ctx, uint16_t addr) {
    (void)ctx;
    while (EECR & _BV(EEPE)) {} /* boot only: a write left running by a reset */
    EEAR = addr;
    EECR |= _BV(EERE);
    return EEDR;
}

void sign_store_avr_boot(sign_store *s, uint8_t key[SIGN_STORE_KEY_LEN], uint32_t now_us) {
    sign_store_boot(s, ee_read, 0, key, now_us);
}

void sign_store_avr_step(sign_store *s) {
    uint16_t addr;
    uint8_t value;
    if ((EECR & _BV(EEPE)) || !sign_store_next_write(s, &addr, &value)) return;
    EEAR = addr;
    EECR |= _BV(EERE);
    if (EEDR != value) {
        EEDR = value;
        /* the EEMPE -> EEPE window is 4 cycles: no interrupt between them */
        ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
            EECR = _BV(EEMPE); /* EEPM1:0 = 00: erase + write */
            EECR |= _BV(EEPE);
        }
    }
    sign_store_written(s);
}

#else
typedef int drv_sign_store_avr_host_unit; /* ISO C: a translation unit must declare something */
#endif /* __AVR__ */
