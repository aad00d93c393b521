/*
 * The two ESCON 50/5 set values on Timer3 fast PWM (TOP = ICR3 = 1023, clk/8: 1953 Hz, inside
 * the drive's 10 Hz..5 kHz PWM input range), and their enable lines:
 *   motor 1: set value OC3A = pin 5 (PE3) -> ESCON DigIN1; enable pin 22 (PA0) -> DigIN2
 *   motor 2: set value OC3B = pin 2 (PE4) -> ESCON DigIN1; enable pin 23 (PA1) -> DigIN2
 * From escon_avr_init until the first escon_avr_write: disabled, 50 % duty (0 A).
 */
#ifndef DRV_ESCON_AVR_H
#define DRV_ESCON_AVR_H

#include <stdint.h>

#define ESCON_AVR_PWM_TOP 1023u

/* Pins, Timer3, enable lines low. full_scale_a: the drives' configured I_full, A. */
void escon_avr_init(float full_scale_a);

/* Both setpoints (A) and the enable lines for this rc_mode (escon_enabled). */
void escon_avr_write(const float current_a[2], uint8_t mode);

#endif /* DRV_ESCON_AVR_H */
