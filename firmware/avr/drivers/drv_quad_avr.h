/*
 * The two HEDL 5540 encoders on pin-change interrupts (PCINT2 group, port K):
 *   encoder 1 (motor 1): A = A8 (PK0, PCINT16), B = A9 (PK1, PCINT17)
 *   encoder 2 (motor 2): A = A10 (PK2, PCINT18), B = A11 (PK3, PCINT19)
 * One handler (PCINT2_vect) reads PINK once and steps both decoders (drv_quad.h). The HEDL's
 * line driver outputs go through an AM26C32-class receiver to 5 V logic (docs/drivers.md).
 * Speed limit (docs/drivers.md): the handler takes ~194 cycles, at most ~82 000 edges/s for both
 * encoders together: all of the CPU at 0.4 m/s of shell speed; missed edges count as errors.
 */
#ifndef DRV_QUAD_AVR_H
#define DRV_QUAD_AVR_H

#include <stdint.h>

/* Inputs, decoders at 0, pin-change interrupts on PK0..PK3 (interrupts still globally off). */
void quad_avr_init(void);

/* Both counts, read atomically (interrupts held off for the copy): rc_inputs.encoder. */
void quad_avr_read(int32_t counts[2]);

/* Missed-edge errors of each encoder since boot (saturating). */
void quad_avr_errors(uint16_t errors[2]);

#endif /* DRV_QUAD_AVR_H */
