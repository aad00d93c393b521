/*
 * The control tick from Timer4 in CTC mode (mode 4, TOP = OCR4A): 16 MHz / 64 / 2500 =
 * 100 Hz, the core's tick_s 0.01 s. TIMER4_COMPA_vect advances a 16-bit counter; the main
 * loop reads it with tick_avr_counter() and keeps its books with drv_tick.h. No pins.
 */
#ifndef DRV_TICK_AVR_H
#define DRV_TICK_AVR_H

#include <stdint.h>

#define TICK_AVR_PRESCALE 64u
#define TICK_AVR_PERIOD_US 10000u
/* OCR4A = F_CPU / 64 * 10 ms - 1 = 2499 */
#define TICK_AVR_OCR ((uint16_t)(F_CPU / TICK_AVR_PRESCALE / (1000000UL / TICK_AVR_PERIOD_US) - 1u))

/* Timer4 CTC at TICK_AVR_PERIOD_US, its compare interrupt enabled (interrupts still off). */
void tick_avr_init(void);

/* Periods since init (modulo 2^16), read atomically. */
uint16_t tick_avr_counter(void);

#endif /* DRV_TICK_AVR_H */
