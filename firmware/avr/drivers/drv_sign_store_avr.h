/*
 * The signing store (drv_sign_store.h) on the ATmega2560's 4 KB EEPROM, through its registers
 * (datasheet 2549Q section 8.6: EEAR, EEDR, EECR). Reads only while no write is in progress;
 * a write is started only when EEPE is clear, and never waited for (~3.4 ms a byte).
 */
#ifndef DRV_SIGN_STORE_AVR_H
#define DRV_SIGN_STORE_AVR_H

#include <stdint.h>

#include "drv_sign_store.h"

/* Boot (no EEPROM write in progress; waits for one if there is): s from the EEPROM, the key into
 * key when s->key_state is SIGN_KEY_OK. now_us: the tick clock. */
void sign_store_avr_boot(sign_store *s, uint8_t key[SIGN_STORE_KEY_LEN], uint32_t now_us);

/* Once a tick: when the EEPROM is idle and a record is being saved, its next byte (read first:
 * a byte that already holds the value is not rewritten). Never waits. */
void sign_store_avr_step(sign_store *s);

#endif /* DRV_SIGN_STORE_AVR_H */
